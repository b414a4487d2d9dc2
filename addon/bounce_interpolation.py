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
    return (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]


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
