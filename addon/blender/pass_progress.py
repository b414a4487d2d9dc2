"""One progress bar over a bake's core passes (``bake.PreparedBake.compute``)."""
from __future__ import annotations

from .. import planning


class PassProgress:
    """One progress bar over the core's passes: the one-point pass counted against what the plan
    expects in all (adaptive anti-aliasing adds a share), each later pass after the points before it."""

    def __init__(self, progress, first_points: int, adaptive: bool):
        self.progress = progress
        self.expected = first_points + (int(first_points * planning.ADAPTIVE_EXTRA_SHARE) if adaptive else 0)
        self.done = 0
        self.passes = 0

    def next(self, points: int):
        """The callback of the next pass, which integrates ``points`` shade points (its callback's
        (done, total) may count the core's calls over several passes of the surface integration)."""
        if self.progress is None:
            return None
        offset = self.done
        first = self.passes == 0
        self.passes += 1

        def report(done, total):
            self.done = offset + (points * done // total if total else points)
            expected = self.expected if first else max(self.expected, offset + points)
            return self.progress(self.done, expected)
        return report
