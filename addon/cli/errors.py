"""What a command-line run can end with: its error classes, exit statuses and one-line messages."""
from __future__ import annotations

import signal

PROG = "silhouette-bake"
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """Bad arguments, or a scene that does not have what they name (exit status 2)."""


class BatchError(Exception):
    """The bake failed (exit status 1)."""


class Interrupted(BaseException):
    """SIGINT, SIGTERM or SIGHUP arrived (a BaseException, like KeyboardInterrupt)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


def one_line(text) -> str:
    """A message on one line (Blender's and the loader's messages have newlines)."""
    text = str(text).strip()
    if text.startswith("Error: "):
        text = text[len("Error: "):]
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())
