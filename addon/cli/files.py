"""Checks of where a run writes, and the one-line messages of write failures (disk full)."""
from __future__ import annotations

import contextlib
import errno
import os
import shutil
from pathlib import Path

from .errors import BatchError, UsageError, one_line


def _free_bytes(path: Path) -> int | None:
    with contextlib.suppress(OSError):
        return shutil.disk_usage(path).free
    return None


def _disk_full(error: BaseException, folder: Path, needed: int) -> bool:
    """Whether a write failure was for lack of space (OpenImageIO does not say so itself)."""
    seen = error
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
            return True
        if "No space left" in str(seen) or "Disk quota" in str(seen):
            return True
        seen = seen.__cause__ or seen.__context__
    free = _free_bytes(folder)
    return free is not None and (free < 1 << 20 or free < needed)


def _amount(count: int) -> str:
    return f"{count / 2**20:.1f} MiB" if count >= 1 << 20 else f"{count / 1024:.0f} KiB"


def write_failure(error: BaseException, folder: Path, needed: int, what: str) -> BatchError:
    if _disk_full(error, folder, needed):
        free = _free_bytes(folder)
        return BatchError(f"disk full: no space left in {folder} while writing {what} ({_amount(free or 0)} free, "
                          f"up to {_amount(needed)} needed); free some space or choose another --out; "
                          "nothing was written")
    return BatchError(f"could not write {what} in {folder}: {one_line(error)}; nothing was written")


def writable_folder(folder: Path, what: str):
    """A Staging in ``folder`` (created if missing), or UsageError / BatchError (disk full)."""
    from ..staging import Staging

    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{what} {folder} is a file, not a folder")
    try:
        return Staging(folder)
    except OSError as error:
        if error.errno in (errno.ENOSPC, getattr(errno, "EDQUOT", errno.ENOSPC)):
            raise BatchError(f"disk full: cannot write in {folder}: {error.strerror}") from None
        raise UsageError(f"{what} {folder} is not writable: {error.strerror}") from None


def check_blend_destination(path: Path) -> None:
    if path.suffix.lower() != ".blend":
        raise UsageError(f"--save-blend {path}: the file name must end in .blend")
    if path.is_dir():
        raise UsageError(f"--save-blend {path} is a folder; give a file name ending in .blend")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = path.with_name(f".{path.name}.{os.getpid()}.probe")
        with open(probe, "w"):
            pass
        os.remove(probe)
    except OSError as error:
        raise UsageError(f"--save-blend {path}: its folder is not writable: {error.strerror}") from None


def is_compressed(blend: Path) -> bool:
    """Whether a .blend file is zstd- or gzip-compressed (its first bytes)."""
    try:
        with open(blend, "rb") as handle:
            head = handle.read(4)
    except OSError:
        return False
    return head.startswith((b"\x28\xb5\x2f\xfd", b"\x1f\x8b"))  # zstd, gzip magic


def estimated_bytes(settings) -> int:
    """Upper bound of the bytes one object's files take (uncompressed float EXR + PNG)."""
    from ..outputs import REGISTRY

    texels = settings.width * settings.height
    return sum(texels * 4 * (REGISTRY[o].channel_count(settings) + 1) + texels * 3 for o in settings.outputs)
