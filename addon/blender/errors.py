"""What a bake reports when it cannot go on: :class:`BakeError` and the one-line message of any error."""
from __future__ import annotations

from .. import core

Cancelled = core.Cancelled


class BakeError(RuntimeError):
    """A problem the user can fix; the message says what it is and what to do."""


def describe_error(error: BaseException) -> str:
    """A one-line message for the user for any exception a bake can raise."""
    if isinstance(error, (BakeError, NotImplementedError)):
        return str(error)
    if isinstance(error, core.CoreLibraryError):
        return f"the Silhouette Bake core library is not built or cannot be loaded: {error}"
    if isinstance(error, MemoryError):
        return f"out of memory: {error}. Use a smaller image size or fewer outputs"
    if isinstance(error, Cancelled):
        return "Silhouette Bake cancelled; nothing was written"
    return f"{type(error).__name__}: {error}"
