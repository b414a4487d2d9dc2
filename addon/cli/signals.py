"""SIGINT, SIGTERM and SIGHUP during a run: they raise :class:`Interrupted`, except while files
are renamed into place or removed (then they wait until that is done).  On Windows, which has no
SIGHUP, Ctrl+Break's SIGBREAK is handled in its place (Ctrl+C is SIGINT there too)."""
from __future__ import annotations

import contextlib
import signal

from .errors import Interrupted

#: The signals a run handles, of those this platform has (SIGHUP: POSIX only; SIGBREAK: Windows only).
HANDLED_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGBREAK")
                        if hasattr(signal, name))


class Signals:
    """SIGINT/SIGTERM/SIGHUP raise :class:`Interrupted` in the main thread, except inside
    :meth:`deferred` (renames and clean-up), after which a pending one is raised.  The handler
    runs in the main thread (Python's rule), so other threads' signal masks do not matter."""

    def __init__(self):
        self.pending: int | None = None
        self._deferring = False
        self._previous = {}

    def _handle(self, signum, frame):
        if self._deferring:
            self.pending = self.pending or signum
            return
        raise Interrupted(signum)

    def install(self) -> None:
        for signum in HANDLED_SIGNALS:
            with contextlib.suppress(ValueError, OSError):  # ValueError: not the main thread
                self._previous[signum] = signal.signal(signum, self._handle)

    def restore(self) -> None:
        for signum, previous in self._previous.items():
            if previous is None:  # installed outside Python (Blender's own Ctrl-C handler)
                previous = signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL
            with contextlib.suppress(ValueError, OSError):
                signal.signal(signum, previous)
        self._previous = {}

    @contextlib.contextmanager
    def deferred(self, raise_after: bool = True):
        self._deferring = True
        try:
            yield
        finally:
            self._deferring = False
        if raise_after and self.pending:
            signum, self.pending = self.pending, None
            raise Interrupted(signum)
