"""The final gather at a sparse set of shade points, interpolated over the smooth indirect field
(pure numpy): bounced light changes slowly over a surface, so a bake of many shade points per
cache patch gathers at one point per cell of a grid and spreads the result to its neighbours.

- **Representatives**: the shade points are binned into cubes of side ``h`` and by the axis and
  sign their normal leans along most (so a floor and the wall beside it, or a thin wall's two sides,
  keep apart); in each bin the member nearest its mean position gathers (lowest index on ties:
  deterministic).
- **Interpolation**: every shade point takes the representatives within R = 2 h of it (in the
  5 x 5 x 5 cubes around its own), weighted (1 - (d/R)^2)^2 (a kernel that falls continuously to 0 at R,
  so no representative enters or leaves with a jump) times max(0, n . n_r)^4 (surfaces facing
  other ways do not mix), made the weights of a weighted least-squares plane (:func:`linear_weights`:
  a linear field is reproduced exactly, so a wall's foot or a surface's edge is not biased); a
  point with no such neighbour gathers itself.

The weights are continuous in position and normal, so the interpolated field is as smooth as the
gathered one: no steps, no noise.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The normal's weight is (n . n_r) to this power.
NORMAL_POWER = 16
#: A point takes the representatives within REACH cubes of it (the kernel's radius: REACH x h).
REACH = 2
#: The linear fit's ridge on the gradient terms (in units of the kernel's total weight, gradients per h).
RIDGE = 1e-3
#: Points interpolated per chunk (bounds the candidates' memory: 27 cubes x bins each).
CHUNK = 1 << 15


@dataclass(frozen=True)
class Interpolation:
    """``gather`` (G,) the shade points that gather; ``neighbours`` (Q, K) indices into them (-1:
    none) and ``weights`` (Q, K) that sum to 1 per point."""

    gather: np.ndarray
    neighbours: np.ndarray
    weights: np.ndarray

    def spread(self, values: np.ndarray) -> np.ndarray:
        """(Q, ...) the shade points' values from the gathering points' ``values`` (G, ...)."""
        padded = np.concatenate([values, np.zeros((1,) + values.shape[1:])])
        picked = padded[self.neighbours]                               # (Q, K, ...)
        shape = self.weights.shape + (1,) * (values.ndim - 1)
        return (picked * self.weights.reshape(shape)).sum(axis=1)


def _bins(positions: np.ndarray, normals: np.ndarray, h: float, origin: np.ndarray):
    cells = np.floor((positions - origin) / h).astype(np.int64)
    axis = np.argmax(np.abs(normals), axis=1)
    lean = axis * 2 + (normals[np.arange(len(normals)), axis] < 0)
    return cells, lean


def _cell_keys(cells: np.ndarray, span: np.ndarray) -> np.ndarray:
    return (cells[..., 0] * span[1] + cells[..., 1]) * span[2] + cells[..., 2]


def linear_weights(positions, normals, rep_positions, neighbours, weights, h: float) -> np.ndarray:
    """The kernel ``weights`` (Q, K) turned into those of a weighted least-squares plane through
    the neighbours (value + gradient along the point's tangent plane), read at the point: exact
    for a field linear along the surface, so no bias where the neighbours lie to one side (a
    surface's edge, a wall's foot) and no flat spots between them.  A small ridge on the gradient
    keeps the fit steady where the neighbours line up."""
    tangent, bitangent = tangent_frames(normals)
    safe = np.where(neighbours >= 0, neighbours, 0)
    offset = rep_positions[safe] - positions[:, None, :]                   # (Q, K, 3)
    basis = np.stack([np.ones(neighbours.shape), np.einsum("qkj,qj->qk", offset, tangent) / h,
                      np.einsum("qkj,qj->qk", offset, bitangent) / h], axis=-1)   # (Q, K, 3)
    moments = np.einsum("qk,qka,qkb->qab", weights, basis, basis)
    moments[:, 1, 1] += RIDGE * weights.sum(axis=1)
    moments[:, 2, 2] += RIDGE * weights.sum(axis=1)
    moments[:, 0, 0] += (weights.sum(axis=1) <= 0)                        # no neighbour: left alone
    first = np.zeros((len(positions), 3, 1))
    first[:, 0, 0] = 1.0
    coefficients = np.linalg.solve(moments, first)[..., 0]               # (Q, 3)
    return weights * np.einsum("qka,qa->qk", basis, coefficients)


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents per unit normal, continuous in the normal (Duff et al. 2017's branchless
    basis; the same normal always gives the same frame)."""
    x, y, z = normals[:, 0], normals[:, 1], normals[:, 2]
    sign = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    t = np.column_stack([1.0 + sign * x * x * a, sign * b, -sign * x])
    s = np.column_stack([b, sign + y * y * a, -y])
    return t, s


def interpolation(positions: np.ndarray, normals: np.ndarray, h: float) -> Interpolation:
    """Where to gather and how to spread it (``normals`` unit length)."""
    count = len(positions)
    if count == 0 or not h > 0:
        return Interpolation(np.arange(count), np.arange(count)[:, None], np.ones((count, 1)))
    origin = positions.min(axis=0) - (REACH + 1) * h
    cells, lean = _bins(positions, normals, h, origin)
    span = cells.max(axis=0) + 2 * REACH + 2
    cell_key = _cell_keys(cells, span)
    key = cell_key * 6 + lean
    order = np.lexsort((np.arange(count), key))
    sorted_key = key[order]
    starts = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
    members = np.diff(np.r_[starts, count])
    group = np.repeat(np.arange(len(starts)), members)
    mean = np.zeros((len(starts), 3))
    np.add.at(mean, group, positions[order])
    mean /= members[:, None]
    distance = np.linalg.norm(positions[order] - mean[group], axis=1)
    # the member nearest the mean (the lowest index among equals: order is by index within a bin)
    by_distance = np.lexsort((order, distance, group))
    first_of_group = by_distance[np.r_[True, group[by_distance][1:] != group[by_distance][:-1]]]
    reps = order[first_of_group]                       # in the bins' key order
    rep_cell = cell_key[reps]
    rep_order = np.argsort(rep_cell, kind="stable")
    reps, rep_cell = reps[rep_order], rep_cell[rep_order]
    most = int(np.max(np.bincount(np.searchsorted(np.unique(rep_cell), rep_cell)))) if len(reps) else 1
    near = range(-REACH, REACH + 1)
    offsets = np.array([(a, b, c) for a in near for b in near for c in near])
    radius = REACH * h
    slots = len(offsets) * most
    neighbours = np.full((count, slots), -1, np.int64)
    weights = np.zeros((count, slots))
    for lo in range(0, count, CHUNK):
        hi = min(count, lo + CHUNK)
        for k, offset in enumerate(offsets):
            wanted = _cell_keys(cells[lo:hi] + offset, span)
            first = np.searchsorted(rep_cell, wanted, side="left")
            last = np.searchsorted(rep_cell, wanted, side="right")
            for m in range(most):
                at = first + m
                valid = at < last
                candidate = np.where(valid, at, 0)
                rep = reps[candidate]
                d2 = np.einsum("qj,qj->q", positions[lo:hi] - positions[rep], positions[lo:hi] - positions[rep])
                facing = np.einsum("qj,qj->q", normals[lo:hi], normals[rep])
                w = np.maximum(1.0 - d2 / (radius * radius), 0.0) ** 2 * np.maximum(facing, 0.0) ** NORMAL_POWER
                w = np.where(valid, w, 0.0)
                slot = k * most + m
                neighbours[lo:hi, slot] = np.where(w > 0, candidate, -1)
                weights[lo:hi, slot] = w
    weights = linear_weights(positions, normals, positions[reps], neighbours, weights, h)
    total = weights.sum(axis=1)
    alone = np.flatnonzero(np.abs(total) <= 1e-12)     # gathers itself
    gather = np.concatenate([reps, alone])
    if len(alone):
        neighbours[alone] = -1
        weights[alone] = 0.0
        neighbours[alone, 0] = len(reps) + np.arange(len(alone))
        weights[alone, 0] = 1.0
        total[alone] = 1.0
    weights /= total[:, None]
    keep = np.flatnonzero(np.any(weights != 0, axis=0))
    return Interpolation(gather, neighbours[:, keep], weights[:, keep])


# --------------------------------------------------------------- a bake's gather, tile by tile
#
# A bake streams its shade points in tiles (addon/streaming.py), and a farm's shard makes only its
# own: so which points gather must not depend on the points of a call.  The representatives are
# chosen once per bake from a texel lattice of every tile (the bins and the kernel of
# :func:`interpolation`, on a grid fixed by the bake's box), gathered once, and every shade point
# of any tile is then interpolated from them alone: its value depends on itself and the bake, not
# on its tile.  The work follows the field's resolution (about one gather per cube of the cache's
# spacing and normal lean), the memory a tile's points and the representatives.

#: The candidates' texel lattice keeps about this many shade points (every s-th texel in x and y,
#: s a power of two up to MAX_STRIDE): enough for several candidates in every cube where texels
#: are finer than the cubes, and a bounded pass over the tiles.
CANDIDATE_POINTS = 1 << 20
MAX_STRIDE = 16
#: Points spread per chunk (bounds the candidates' (chunk, K) arrays).
SPREAD_CHUNK = 1 << 13
#: A point whose representatives' kernel weights sum to less than this (one representative at the
#: point itself) mixes in its own gather, by the share missing: where the representatives thin out
#: (their reach near other surfaces, a surface's end) the result goes over continuously to the
#: point's own gather, with no step.
OWN_WEIGHT = 1.0
#: Levels of representatives: each of cubes half the side of the one before, its representatives
#: kept only where the coarser levels' kernels sum to less than OWN_WEIGHT (near other surfaces,
#: where their reach is short): the gathers follow the field's own scale there.
LEVELS = 4


def candidate_stride(expected_points: int) -> int:
    """The texel lattice's stride for a bake of ``expected_points`` shade points."""
    stride = 1
    while stride < MAX_STRIDE and expected_points / (2 * stride) ** 2 >= CANDIDATE_POINTS:
        stride *= 2
    return stride


def lattice_selector(stride: int):
    """``only(samples) -> samples`` (``TargetPoints.make``'s) keeping the texels of every
    ``stride``-th column and row (all of them at 1)."""
    from .texels import select_samples

    def only(samples):
        if stride <= 1:
            return samples
        x, y = samples.pixel % samples.width, samples.pixel // samples.width
        middle = stride // 2
        return select_samples(samples, np.flatnonzero((x % stride == middle) & (y % stride == middle)))
    return only


@dataclass(frozen=True)
class Grid:
    """The bins' cubes over a bake's box: ``origin``, side ``h`` and ``span`` cubes along each axis."""

    origin: np.ndarray
    h: float
    span: np.ndarray

    def cells(self, positions: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((positions - self.origin) / self.h).astype(np.int64), 0, self.span - 1)

    def keys(self, cells: np.ndarray) -> np.ndarray:
        return _cell_keys(cells, self.span)


def grid_around(low, high, h: float) -> Grid | None:
    """The grid of cubes of side ``h`` over the box (``low``, ``high``), with REACH cubes to spare
    on every side; None where its keys would not fit 62 bits (a box of over a million cubes a side)."""
    low, high = np.asarray(low, np.float64), np.asarray(high, np.float64)
    if not h > 0 or not np.all(np.isfinite(low)) or not np.all(np.isfinite(high)):
        return None
    origin = low - (REACH + 1) * h
    span = np.floor((high - origin) / h).astype(np.int64) + REACH + 2
    if float(np.prod(span.astype(np.float64))) * 6 >= 2.0 ** 62:
        return None
    return Grid(origin, float(h), span)


class Representatives:
    """The gathering points of a bake, chosen from candidates given tile by tile (:meth:`add`): in
    each bin (cube and normal lean) the candidate nearest the cube's centre, the first given on
    ties, so the choice depends on the candidates and their order, not on how they were split."""

    def __init__(self, grid: Grid):
        self.grid = grid
        self.given = 0
        self.key = np.zeros(0, np.int64)
        self.distance = np.zeros(0)
        self.order = np.zeros(0, np.int64)
        self.positions = np.zeros((0, 3))
        self.normals = np.zeros((0, 3))
        self.faces = np.zeros((0, 3))

    def add(self, positions: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> None:
        """Candidates: surface positions, unit shading normals and face normals (Q, 3) each."""
        count = len(positions)
        if not count:
            return
        cells, lean = _bins(positions, normals, self.grid.h, self.grid.origin)
        cells = np.clip(cells, 0, self.grid.span - 1)
        centre = self.grid.origin + (cells + 0.5) * self.grid.h
        key = np.concatenate([self.key, self.grid.keys(cells) * 6 + lean])
        distance = np.concatenate([self.distance, np.linalg.norm(positions - centre, axis=1)])
        order = np.concatenate([self.order, self.given + np.arange(count)])
        self.given += count
        pick = np.lexsort((order, distance, key))
        pick = pick[np.r_[True, key[pick][1:] != key[pick][:-1]]]
        self.key, self.distance, self.order = key[pick], distance[pick], order[pick]
        self.positions = np.concatenate([self.positions, positions])[pick]
        self.normals = np.concatenate([self.normals, normals])[pick]
        self.faces = np.concatenate([self.faces, faces])[pick]

    def __len__(self) -> int:
        return len(self.key)


@dataclass
class Spread:
    """The representatives' gathered ``values`` ({output: (G, ...)}), where they lie (sorted by
    cube) and how far each reaches (``reach`` (G,): its kernel's radius is the least of that and
    REACH x h): :meth:`at` interpolates them at any shade point, as :func:`interpolation` does."""

    grid: Grid
    positions: np.ndarray
    normals: np.ndarray
    values: dict
    reach: np.ndarray | None = None

    def __post_init__(self):
        self.cell = self.grid.keys(self.grid.cells(self.positions))
        radius = np.full(len(self.positions), REACH * self.grid.h)
        self.radius = radius if self.reach is None else np.minimum(radius, np.asarray(self.reach, np.float64))
        if np.any(self.cell[1:] < self.cell[:-1]):
            raise ValueError("representatives must be sorted by their cube")

    def at(self, positions: np.ndarray, normals: np.ndarray) -> tuple[dict, np.ndarray]:
        """({output: (Q, ...)} interpolated at the points (unit ``normals``), (Q,) the sum of the
        representatives' kernel weights there (0 where none reaches a point: its values are 0))."""
        count = len(positions)
        out = {name: np.zeros((count,) + v.shape[1:]) for name, v in self.values.items()}
        own = np.zeros(count)
        padded = {name: np.concatenate([v, np.zeros((1,) + v.shape[1:])]) for name, v in self.values.items()}
        for lo in range(0, count, SPREAD_CHUNK):
            hi = min(count, lo + SPREAD_CHUNK)
            neighbours, weights, own[lo:hi] = self._weights(positions[lo:hi], normals[lo:hi])
            for name, v in padded.items():
                picked = v[neighbours]                                     # (q, K, ...)
                shape = weights.shape[:1] + (1,) * (v.ndim - 1)
                total = np.zeros(picked.shape[:1] + picked.shape[2:])
                for k in range(weights.shape[1]):                          # in order: the same bits at any K
                    total += picked[:, k] * weights[:, k].reshape(shape)
                out[name][lo:hi] = total
        return out, own

    def _candidates(self, cells: np.ndarray) -> np.ndarray:
        """(U, K) the representatives in the 5 x 5 x 5 cubes around each of the ``cells`` (-1 pads),
        in an order fixed by the cube alone."""
        near = range(-REACH, REACH + 1)
        offsets = np.array([(a, b, c) for a in near for b in near for c in near])
        wanted = self.grid.keys(cells[:, None, :] + offsets[None, :, :])           # (U, 125)
        first = np.searchsorted(self.cell, wanted, side="left")
        counts = np.searchsorted(self.cell, wanted, side="right") - first
        per_cell = counts.sum(axis=1)
        width = max(int(per_cell.max(initial=0)), 1)
        table = np.full((len(cells), width), -1, np.int64)
        flat_counts = counts.ravel()
        total = int(flat_counts.sum())
        if total:
            run_start = np.cumsum(flat_counts) - flat_counts
            index = np.repeat(first.ravel() - run_start, flat_counts) + np.arange(total)
            row = np.repeat(np.repeat(np.arange(len(cells)), counts.shape[1]), flat_counts)
            column = np.arange(total) - np.repeat((np.cumsum(per_cell) - per_cell), per_cell)
            table[row, column] = index
        # Only those whose kernel reaches into the cube (the same for every point in it), packed
        # to the left in their order.
        low = self.grid.origin + cells * self.grid.h
        safe = np.where(table >= 0, table, 0)
        outside = np.maximum(np.maximum(low[:, None, :] - self.positions[safe],
                                        self.positions[safe] - (low[:, None, :] + self.grid.h)), 0.0)
        reaches = (table >= 0) & (sum(outside[..., j] * outside[..., j] for j in range(3))
                                  < self.radius[safe] * self.radius[safe])
        order = np.argsort(~reaches, axis=1, kind="stable")
        packed = np.where(np.take_along_axis(reaches, order, axis=1), np.take_along_axis(table, order, axis=1), -1)
        return packed[:, :max(int(reaches.sum(axis=1).max(initial=0)), 1)]

    def _weights(self, positions, normals):
        cells = self.grid.cells(positions)
        keys = self.grid.keys(cells)
        unique, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        candidate = self._candidates(cells[first])[inverse.ravel()]                  # (q, K)
        valid = candidate >= 0
        rep = np.where(valid, candidate, 0)
        offset = self.positions[rep] - positions[:, None, :]
        d2 = sum(offset[..., j] * offset[..., j] for j in range(3))
        facing = sum(self.normals[rep][..., j] * normals[:, None, j] for j in range(3))
        radius = self.radius[rep]
        with np.errstate(divide="ignore", invalid="ignore"):
            near = np.where(radius > 0, np.maximum(1.0 - d2 / (radius * radius), 0.0), 0.0)
        w = near ** 2 * np.maximum(facing, 0.0) ** NORMAL_POWER
        w = np.where(valid, w, 0.0)
        neighbours = np.where(w > 0, candidate, -1)
        kernel = np.zeros(len(positions))
        for k in range(w.shape[1]):
            kernel += w[:, k]
        weights = _plane_weights(normals, offset, w, self.grid.h)
        total = np.zeros(len(positions))
        for k in range(weights.shape[1]):
            total += weights[:, k]
        alone = np.abs(total) <= 1e-12
        weights = np.where(alone[:, None], 0.0, weights / np.where(alone, 1.0, total)[:, None])
        neighbours = np.where(weights != 0, neighbours, len(self.positions))
        return neighbours, weights, np.where(alone, 0.0, kernel)


def combine(levels: list, positions: np.ndarray, normals: np.ndarray) -> tuple[dict, np.ndarray]:
    """The levels' :meth:`Spread.at` together, each weighted by its kernel sum there: ({output:
    (Q, ...)}, (Q,) the share in [0, 1] of each point's own gather to mix in, ``(1 - share) x
    these + share x own``: 1 where no representative reaches it, 0 where their kernels sum to
    OWN_WEIGHT or more)."""
    total, kernel = None, np.zeros(len(positions))
    for spread in levels:
        values, weight = spread.at(positions, normals)
        kernel += weight
        if total is None:
            total = {name: np.zeros_like(v) for name, v in values.items()}
        for name, v in values.items():
            total[name] += v * weight.reshape((-1,) + (1,) * (v.ndim - 1))
    safe = np.where(kernel > 0, kernel, 1.0)
    values = {name: v / safe.reshape((-1,) + (1,) * (v.ndim - 1)) for name, v in (total or {}).items()}
    return values, np.clip(1.0 - kernel / OWN_WEIGHT, 0.0, 1.0)


def _plane_weights(normals, offset, weights, h: float) -> np.ndarray:
    """:func:`linear_weights` with every sum over the neighbours taken in their order (the same bits
    whatever the padding of the candidates' table)."""
    tangent, bitangent = tangent_frames(normals)
    along = [sum(offset[..., j] * axis[:, None, j] for j in range(3)) / h for axis in (tangent, bitangent)]
    basis = np.stack([np.ones(weights.shape), *along], axis=-1)              # (Q, K, 3)
    moments = np.zeros((len(normals), 3, 3))
    total = np.zeros(len(normals))
    for k in range(weights.shape[1]):
        b = basis[:, k]
        moments += weights[:, k, None, None] * b[:, :, None] * b[:, None, :]
        total += weights[:, k]
    moments[:, 1, 1] += RIDGE * total
    moments[:, 2, 2] += RIDGE * total
    moments[total <= 0] += np.eye(3)                                    # no neighbour: left alone
    first = np.zeros((len(normals), 3, 1))
    first[:, 0, 0] = 1.0
    coefficients = np.linalg.solve(moments, first)[..., 0]
    return weights * (basis[..., 0] * coefficients[:, None, 0] + basis[..., 1] * coefficients[:, None, 1]
                      + basis[..., 2] * coefficients[:, None, 2])
