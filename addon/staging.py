"""Output sets that appear whole or not at all (pure Python, standard library only).

A run writes every file of its output set into its own staging folder inside the output folder,
and :meth:`Staging.commit` renames them into place at the end::

    DIR/.silhouette-bake-<pid>-<token>.tmp/    one run's staging folder
        lock           locked while the run lives (filelock: flock() on POSIX, LockFileEx on
                       Windows; the system frees a killed run's lock)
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
- SIGKILL during the commit, or a rename that fails half-way (Windows refuses to replace a file
  that another program holds open): the journal exists and every staged file was complete, so
  :func:`recover` finishes the renames (rolls forward) and the set is whole again; a failed
  commit leaves its folder for that (:meth:`Staging.discard` keeps it).

Renames are atomic per file (``os.replace`` within one file system), so no reader ever sees half
a file; :func:`replace` waits a moment for a file that another program has open on Windows.  The
caller keeps SIGINT and SIGTERM from interrupting ``commit`` and ``discard`` (they take
milliseconds); ``addon/batch.py`` blocks them there.
"""
from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import time
from pathlib import Path

from .dependencies import require

filelock = require("filelock")

PREFIX = ".silhouette-bake-"
SUFFIX = ".tmp"
LOCK = "lock"
JOURNAL = "journal.json"
EXTERNAL = "external.json"
#: A staging folder without a lock file is another run's only if it is younger than this.
UNLOCKED_GRACE_SECONDS = 60.0
#: How long :func:`replace` waits for another program to let go of a destination on Windows (a
#: virus scanner or an indexer holds a new file for a moment; a viewer holds it until closed).
REPLACE_PATIENCE_SECONDS = 2.0


def _try_lock(path: Path):
    """The lock of ``path``, held, or None if another process (or handle) holds it.  Never a
    soft lock: a killed run's lock must be free again, which only the system's locks are."""
    lock = filelock.FileLock(path, thread_local=False)
    try:
        lock.acquire(blocking=False)
    except filelock.Timeout:
        return None
    if not isinstance(lock, (filelock.UnixFileLock, filelock.WindowsFileLock)):  # its soft fallback: no locks here
        lock.release()
        raise OSError(f"the file system of {path.parent} cannot lock files (filelock fell back to a soft lock)")
    return lock


def replace(source: str | os.PathLike, destination: str | os.PathLike) -> None:
    """``os.replace``, which on Windows fails while another program has ``destination`` open:
    retried there for up to REPLACE_PATIENCE_SECONDS, then an error that says so."""
    deadline = time.monotonic() + REPLACE_PATIENCE_SECONDS
    delay = 0.01
    while True:
        try:
            os.replace(source, destination)
            return
        except PermissionError as error:
            if os.name != "nt":
                raise
            if time.monotonic() >= deadline:
                raise PermissionError(error.errno, f"{error.strerror} (another program has it open: close it "
                                      "and run again)", str(destination)) from None
        time.sleep(delay)
        delay = min(2 * delay, 0.25)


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
        replace(tmp, path)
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
        self._committing = False  # the journal is written: the folder is recover()'s if this fails
        try:
            self._lock = _try_lock(self.folder / LOCK)
            if self._lock is None:  # a folder of our own making: nobody else can hold it
                raise OSError(f"{self.folder / LOCK} is locked by another process")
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
        self._committing = True
        _fsync_directory(self.folder)
        done = _apply(moves, removals, strict=True)
        for directory in {d.parent for _, d in moves}:
            _fsync_directory(directory)
        self._finish()
        return done

    def discard(self) -> None:
        """Remove everything staged, inside the folder and beside final paths; after a commit that
        failed half-way, keep the folder (its journal) for :func:`recover` to finish instead."""
        if self._committing:
            self._close_lock()
            return
        for path in self._externals:
            for member in _external_family(path):
                _remove(member)
        self._finish()

    def _finish(self) -> None:
        # The journal goes first, so no recover() can replay a finished commit; the lock is let go
        # before the folder is removed (Windows removes no file that is open).
        _remove(self.folder / JOURNAL)
        self._close_lock()
        shutil.rmtree(self.folder, ignore_errors=True)

    def _close_lock(self) -> None:
        if self._lock is not None:
            self._lock.release()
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
            replace(source, destination)
            done.append(destination)
    for path in removals:
        _remove(path)
    return done


def _abandoned(folder: Path):
    """(True, held lock or None) if no live run owns the folder, else (False, None).  The lock
    stays held until the caller releases it."""
    if not (folder / LOCK).is_file():
        try:
            young = time.time() - folder.stat().st_mtime < UNLOCKED_GRACE_SECONDS
        except OSError:
            return False, None
        return not young, None  # a young folder without a lock: a run is creating it now
    lock = _try_lock(folder / LOCK)
    return (False, None) if lock is None else (True, lock)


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
        abandoned, lock = _abandoned(folder)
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
            _remove(journal)
        finally:
            if lock is not None:
                lock.release()
        shutil.rmtree(folder, ignore_errors=True)
    return notes
