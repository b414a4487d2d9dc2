"""Which shade points each shard of a bake integrates (numpy only).

A bake makes its shade points tile by tile (``addon/tiles.py``: windows of texels, runs of
corners), so a shard is one run of the bake's tiles: it makes only the points of its own tiles.
Cutting neighbours apart costs speed, never results (a point's result does not depend on the
company it is integrated in, nor on the tile it was made in).  The tiles lie along a curve of
their expected points (:func:`tile_bounds`); a sample of short runs of points spread over the
bake is measured along it, and the cuts are placed there and moved to the nearest tile edge.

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


def balanced_bounds(total: int, runs: np.ndarray, costs: np.ndarray, shards: int, align: int = ALIGN) -> np.ndarray:
    """(shards + 1,) cut positions along the curve that split the expected cost evenly.

    ``runs`` are the sample's curve positions, (R, L) for R runs of L points, ``costs`` their
    points' costs; the cost density between two runs' centres is interpolated linearly.  Cuts are rounded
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


def tile_bounds(expected: np.ndarray, positions: np.ndarray, costs: np.ndarray, shards: int) -> np.ndarray:
    """(shards + 1,) tile indices: shard i takes tiles [bounds[i], bounds[i + 1]).

    ``expected`` (T,) is each tile's expected points, laid end to end along a curve; ``positions``
    (R,) the curve positions of the sample's runs (increasing) and ``costs`` (R,) the mean cost of
    a point in each.  The cuts of :func:`balanced_bounds` along the curve go to the nearest tile
    edge; a shard is empty only where there are fewer tiles than shards."""
    edges = np.concatenate([[0], np.cumsum(np.asarray(expected, np.int64))])
    tiles = len(expected)
    if shards >= tiles:
        return np.concatenate([np.arange(tiles + 1), np.full(shards - tiles, tiles)]).astype(np.int64)
    total = int(edges[-1])
    if len(positions) == 0 or total == 0:
        cuts = np.linspace(0, total, shards + 1)
    else:
        cuts = balanced_bounds(total, np.asarray(positions, np.float64)[:, None], costs, shards, align=1)
    bounds = np.searchsorted(edges, cuts)
    # The nearer of the two tile edges around each cut.
    below = np.clip(bounds - 1, 0, tiles)
    bounds = np.where(np.abs(edges[below] - cuts) <= np.abs(edges[np.minimum(bounds, tiles)] - cuts), below,
                      np.minimum(bounds, tiles))
    bounds[0], bounds[-1] = 0, tiles
    for i in range(1, shards):  # strictly increasing (there are more tiles than shards)
        bounds[i] = min(max(bounds[i], bounds[i - 1] + 1), tiles - (shards - i))
    return bounds.astype(np.int64)


def tile_shares(expected: np.ndarray, positions: np.ndarray, costs: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Each shard's fraction of the expected cost (the cost density interpolated between the runs)."""
    expected = np.asarray(expected, np.float64)
    centres = np.cumsum(expected) - expected / 2
    density = np.interp(centres, positions, costs) if len(positions) else np.ones(len(expected))
    per_tile = density * expected
    per_shard = np.array([per_tile[a:b].sum() for a, b in zip(bounds[:-1], bounds[1:])])
    return per_shard / max(per_shard.sum(), 1e-300)
