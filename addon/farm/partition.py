"""Which shade points each shard of a bake integrates (numpy only).

The core visits points along a Morton curve and shares one contour search among neighbours on it
(``addon/core.py`` ``coherent_order``, ``native/src/integrator.cpp``), so a shard is one run of
neighbouring points along that curve: cutting neighbours apart costs speed, never results (a
point's result does not depend on the company it is integrated in).

The cuts are placed by expected cost, not by count: a point costs what it sees (its contour
edges and their isoline crossings), which on the demo scene varies tenfold between blocks of
points.  The cost is read off a sample of short runs spread evenly along the curve, integrated by
the core with its per-point work counters.  Every shard computes the partition itself, from its
own copy of the request, so the sample must give the same numbers on every machine: it uses the
counters that do not depend on the points integrated together or on the thread count
(``crossings`` and ``edges_projected``; ``contour_edges`` and ``nodes_visited`` are the shared
search's and do), never a clock.  A merge checks that the shards' ranges tile the curve exactly.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Points in each run of the sample, and the fewest runs (more for many shards: four per shard).
SAMPLE_RUN = 32
SAMPLE_RUNS = 128
#: Cuts fall on multiples of this many points along the curve (the core's cluster size).
ALIGN = 256
#: Cost of a point in units of one isoline crossing: a fixed part per isoline (K of them) and a
#: part per contour edge projected.  Least-squares fits to the time of blocks of 2,048 points of
#: the demo scene (AO and irradiance, 2 threads) gave 0.5 to 1.1 K per point and 1 to 7.5 per
#: projected edge for K = 32, 64 and 256; with these weights a block's time is predicted within
#: 7 to 19 % (rms), where counting points alone is off by 23 to 77 % (fitted before main's faster
#: core; with it the shards of docs/farm.md's table are balanced within 1.00 to 1.19).
COST_PER_ISOLINE = 1.0
COST_PER_PROJECTED_EDGE = 2.0


def point_cost(stats: dict, resolution: int) -> np.ndarray:
    """Expected cost of each point from the core's per-point counters (``return_stats``) at
    resolution K."""
    return (COST_PER_ISOLINE * resolution + np.asarray(stats["crossings"], np.float64)
            + COST_PER_PROJECTED_EDGE * np.asarray(stats["edges_projected"], np.float64))


def sample_runs(total: int, shards: int) -> np.ndarray:
    """Curve positions of the sample: runs of SAMPLE_RUN points spread evenly over [0, total),
    as a (runs, SAMPLE_RUN) array (fewer, shorter runs when there are few points)."""
    runs = max(SAMPLE_RUNS, 4 * shards)
    length = min(SAMPLE_RUN, max(1, total // runs))
    runs = min(runs, max(1, total // length))
    starts = np.linspace(0, total - length, runs).round().astype(np.int64) if total else np.zeros(0, np.int64)
    return starts[:, None] + np.arange(length)[None, :]


@dataclass
class Partition:
    """The curve order of all points and where each shard's run of it begins and ends."""

    order: np.ndarray        # (Q,) point indices along the curve
    bounds: np.ndarray       # (N + 1,) curve positions: shard i is order[bounds[i]:bounds[i + 1]]
    shares: np.ndarray       # (N,) each shard's fraction of the expected cost
    sample_points: int

    @property
    def count(self) -> int:
        return len(self.bounds) - 1

    def points(self, index: int) -> np.ndarray:
        """The indices of shard ``index``'s points, along the curve."""
        return self.order[self.bounds[index]:self.bounds[index + 1]]


def balanced_bounds(total: int, runs: np.ndarray, costs: np.ndarray, shards: int, align: int = ALIGN) -> np.ndarray:
    """(shards + 1,) cut positions along the curve that split the expected cost evenly.

    ``runs`` are the sample's curve positions (as :func:`sample_runs`), ``costs`` their points'
    costs; the cost density between two runs' centres is interpolated linearly.  Cuts are rounded
    to multiples of ``align`` (where there are enough points), never repeat, and the first and
    last are 0 and ``total``; a shard may be empty only when there are fewer points than shards."""
    if shards < 1:
        raise ValueError(f"shards must be >= 1, got {shards}")
    if total == 0 or shards == 1 or len(runs) == 0:
        return np.linspace(0, total, shards + 1).round().astype(np.int64)
    centres = runs.mean(axis=1)
    density = np.asarray(costs, np.float64).reshape(runs.shape).mean(axis=1)
    # Piecewise-linear density over [0, total], constant beyond the first and last centres.
    knots = np.concatenate([[0.0], centres, [float(total)]])
    values = np.concatenate([[density[0]], density, [density[-1]]])
    cumulative = np.concatenate([[0.0], np.cumsum(np.diff(knots) * (values[1:] + values[:-1]) / 2)])
    targets = cumulative[-1] * np.arange(1, shards) / shards
    cuts = np.interp(targets, cumulative, knots)
    step = align if total >= align * shards else 1
    cuts = (np.round(cuts / step) * step).astype(np.int64)
    bounds = np.concatenate([[0], np.clip(cuts, 0, total), [total]])
    # Strictly increasing where possible (a rounding may merge two cuts).
    for i in range(1, shards):
        bounds[i] = max(bounds[i], min(bounds[i - 1] + step, total))
    for i in range(shards - 1, 0, -1):
        bounds[i] = min(bounds[i], bounds[i + 1] - step) if bounds[i + 1] - step >= bounds[i - 1] else bounds[i]
    return bounds


def partition(order: np.ndarray, shards: int, measure: Callable[[np.ndarray], np.ndarray]) -> Partition:
    """The partition of the points ``order`` (their curve order) into ``shards`` runs of
    balanced cost; ``measure(point_indices)`` returns the sample points' costs (deterministic)."""
    total = len(order)
    runs = sample_runs(total, shards) if shards > 1 else np.zeros((0, 1), np.int64)
    costs = measure(order[runs.ravel()]) if runs.size else np.zeros(0)
    bounds = balanced_bounds(total, runs, costs, shards)
    if runs.size:
        centres = runs.mean(axis=1)
        density = np.asarray(costs, np.float64).reshape(runs.shape).mean(axis=1)
        expected = np.interp(np.arange(total) + 0.5, centres, density)  # per curve position
        cumulative = np.concatenate([[0.0], np.cumsum(expected)])
        per_shard = cumulative[bounds[1:]] - cumulative[bounds[:-1]]
        shares = per_shard / max(per_shard.sum(), 1e-300)
    else:
        shares = np.ones(shards) / shards
    return Partition(np.asarray(order), bounds, shares, int(runs.size))
