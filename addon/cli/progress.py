"""Progress of the core on stderr."""
from __future__ import annotations

import math
import sys
import time

from .errors import PROG


class Progress:
    """``progress(done, total)`` for the core: a bar on a terminal, else a line every 10 % or
    2 s.  Keeps every report, so per-object core time can be read off afterwards."""

    def __init__(self, stream=None, interactive: bool | None = None, clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.interactive = self.stream.isatty() if interactive is None else interactive
        self.clock = clock
        self.samples: list[tuple[float, int]] = []
        self._last_print = -math.inf
        self._last_decile = -1
        self._drawn = False

    def __call__(self, done: int, total: int) -> bool:
        now = self.clock()
        self.samples.append((now, done))
        elapsed = now - self.samples[0][0]
        fraction = done / total if total else 1.0
        if self.interactive:
            if done == total or now - self._last_print >= 0.1:
                self._bar(done, total, fraction, elapsed)
                self._last_print = now
            return True
        decile = int(fraction * 10 + 1e-9)
        if not self.samples[:-1]:
            self._line(f"integrating {total:,} shade points")
            self._last_print, self._last_decile = now, 0
        elif decile > self._last_decile or now - self._last_print >= 2.0 or done == total:
            self._line(f"{100 * fraction:3.0f} % ({done:,}/{total:,} shade points, {elapsed:.1f} s)")
            self._last_print, self._last_decile = now, decile
        return True

    def _bar(self, done, total, fraction, elapsed) -> None:
        width = 30
        filled = int(round(width * fraction))
        left = f", ~{elapsed / fraction - elapsed:.0f} s left" if 0 < fraction < 1 and elapsed > 0.5 else ""
        self.stream.write(f"\r{PROG}: [{'#' * filled}{'.' * (width - filled)}] {100 * fraction:3.0f} % "
                          f"{done:,}/{total:,} shade points {elapsed:.1f} s{left}\033[K")
        self.stream.flush()
        self._drawn = True

    def _line(self, text: str) -> None:
        print(f"{PROG}: {text}", file=self.stream, flush=True)

    def finish(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def seconds_between(self, start: int, stop: int) -> float:
        """Core seconds spent on shade points [start, stop), interpolated within reports."""
        if len(self.samples) < 2 or stop <= start:
            return 0.0
        times = [t for t, _ in self.samples]
        counts = [d for _, d in self.samples]

        def at(count: int) -> float:
            for i in range(1, len(counts)):
                if counts[i] >= count:
                    span = counts[i] - counts[i - 1]
                    share = (count - counts[i - 1]) / span if span else 1.0
                    return times[i - 1] + share * (times[i] - times[i - 1])
            return times[-1]
        return max(0.0, at(stop) - at(start))
