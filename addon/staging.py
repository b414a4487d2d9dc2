"""Output sets that appear whole or not at all (pure Python, standard library only).

A run writes every file of its output set into its own staging folder inside the output folder,
and :meth:`Staging.commit` renames them into place at the end::

    DIR/.silhouette-bake-<pid>-<token>.tmp/    one run's staging folder
        lock           flock()ed while the run lives (a killed run's lock is free again)
        external.json  temporary files the run creates *outside* the folder (a .blend saved next
                       to its final path, so that its relative paths stay right), listed before
                       they are created
        journal.json   written (and fsynced) just before the first rename: every rename and
                       removal of the commit
        ...            the staged files

- A failure, SIGINT or SIGTERM before the commit: :meth:`Staging.discard` removes the folder and
  the external files; the previous output set is untouched.
- SIGKILL (or a power cut) before the journal exists: the folder (and at most one external
  ``.<name>.silhouette-bake-<pid>-<token>.tmp<suffix>``) stays behind.  The next run into the
  same folder finds it with :func:`recover` (its lock is free) and removes it.
- SIGKILL during the commit: the journal exists and every staged file was complete, so
  :func:`recover` finishes the renames (rolls forward) and the set is whole again.

Renames are atomic per file (``os.replace`` within one file system), so no reader ever sees half
a file.  The caller keeps SIGINT and SIGTERM from interrupting ``commit`` and ``discard`` (they
take milliseconds); ``addon/batch.py`` blocks them there.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import secrets
import shutil
import time
from pathlib import Path

PREFIX = ".silhouette-bake-"
SUFFIX = ".tmp"
LOCK = "lock"
JOURNAL = "journal.json"
EXTERNAL = "external.json"
#: A staging folder without a lock file is another run's only if it is younger than this.
UNLOCKED_GRACE_SECONDS = 60.0


def _fsync_directory(directory: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_json_atomic(path: Path, data) -> None:
    """Write JSON to ``path`` through ``path.tmp`` + fsync + rename."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as handle:
            json.dump(data, handle, indent=2)
            handle.write("\n")
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def _remove(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.remove(path)


def _external_family(path: Path) -> list[Path]:
    # Blender saves a .blend as "<path>@" first and renames it to <path>.
    return [path, path.with_name(path.name + "@")]


class Staging:
    """One run's staging folder in ``directory`` (created, with its parents, if missing).

    Raises OSError when the folder cannot be created or written (read-only, not a folder, full).
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory).absolute()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.token = f"{os.getpid()}-{secrets.token_hex(4)}"
        self.folder = self.directory / f"{PREFIX}{self.token}{SUFFIX}"
        self.folder.mkdir()
        self._externals: list[Path] = []
        self._lock = None
        try:
            self._lock = open(self.folder / LOCK, "w")
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self._lock.write(f"pid {os.getpid()} started {time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n")
            self._lock.flush()
        except BaseException:
            self._close_lock()
            shutil.rmtree(self.folder, ignore_errors=True)
            raise

    def path(self, name: str) -> Path:
        """Where to stage the file that will become ``directory/name``."""
        return self.folder / name

    def external(self, final: str | os.PathLike) -> Path:
        """A temporary path beside ``final`` (outside the folder), recorded before it is used."""
        final = Path(final).absolute()
        temporary = final.with_name(f".{final.stem}.silhouette-bake-{self.token}{SUFFIX}{final.suffix}")
        self._externals.append(temporary)
        write_json_atomic(self.folder / EXTERNAL, [str(p) for p in self._externals])
        return temporary

    def commit(self, moves, removals=()) -> list[Path]:
        """Rename each staged ``(source, destination)`` into place, remove ``removals`` (outputs
        of an earlier run that this set makes stale), then the folder.  The journal makes the
        commit finishable by :func:`recover` if the process dies half-way."""
        moves = [(Path(s), Path(d)) for s, d in moves]
        removals = [Path(p) for p in removals]
        write_json_atomic(self.folder / JOURNAL, {"moves": [[str(s), str(d)] for s, d in moves],
                                                  "removals": [str(p) for p in removals]})
        _fsync_directory(self.folder)
        done = _apply(moves, removals, strict=True)
        for directory in {d.parent for _, d in moves}:
            _fsync_directory(directory)
        self._finish()
        return done

    def discard(self) -> None:
        """Remove everything staged, inside the folder and beside final paths."""
        for path in self._externals:
            for member in _external_family(path):
                _remove(member)
        self._finish()

    def _finish(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)
        self._close_lock()

    def _close_lock(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, kind, value, traceback) -> bool:
        if self.folder.exists():
            self.discard()
        return False


def _apply(moves, removals, strict: bool) -> list[Path]:
    """Renames, then removals.  ``strict=False`` (finishing a commit) skips sources already moved."""
    done = []
    for source, destination in moves:
        if strict or source.exists():
            os.replace(source, destination)
            done.append(destination)
    for path in removals:
        _remove(path)
    return done


def _abandoned(folder: Path):
    """(True, lock handle or None) if no live run owns the folder, else (False, None).  The
    handle keeps the lock until the caller closes it."""
    try:
        handle = open(folder / LOCK, "r+")
    except FileNotFoundError:
        try:
            young = time.time() - folder.stat().st_mtime < UNLOCKED_GRACE_SECONDS
        except OSError:
            return False, None
        return not young, None  # a young folder without a lock: a run is creating it now
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        handle.close()
        if error.errno in (errno.EAGAIN, errno.EACCES):
            return False, None
        raise
    return True, handle


def recover(directory: str | os.PathLike) -> list[str]:
    """Clean up after runs into ``directory`` that were killed: finish an interrupted commit
    (journal present) or remove the staging folder and its external files.  Folders of runs
    that are still alive are left alone.  Returns one line per folder handled."""
    directory = Path(directory)
    notes = []
    if not directory.is_dir():
        return notes
    for folder in sorted(directory.glob(f"{PREFIX}*{SUFFIX}")):
        if not folder.is_dir():
            continue
        abandoned, handle = _abandoned(folder)
        if not abandoned:
            continue
        try:
            journal = folder / JOURNAL
            if journal.is_file():
                data = json.loads(journal.read_text())
                done = _apply([(Path(s), Path(d)) for s, d in data["moves"]], [Path(p) for p in data["removals"]],
                              strict=False)
                notes.append(f"finished the interrupted commit of {folder.name} ({len(done)} files)")
            else:
                notes.append(f"removed {folder.name}, left by a run that was killed")
            external = folder / EXTERNAL
            if external.is_file():
                for name in json.loads(external.read_text()):
                    for member in _external_family(Path(name)):
                        _remove(member)
            shutil.rmtree(folder, ignore_errors=True)
        finally:
            if handle is not None:
                handle.close()
    return notes
