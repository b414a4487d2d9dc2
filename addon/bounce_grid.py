"""The barycentric patch grid of one triangle (pure numpy): level n cuts a triangle into n x n equal
sub-triangles, rows j = 0 .. n - 1 of cells (i, j) (the lower one, and the upper one where
i < n - 1 - j), indexed row by row as :func:`cell_index` says; the grid's vertices (i, j), i + j <= n,
row-major as :func:`vertex_index` says.  Grids of levels n and r n nest: every sub-triangle of level
n is r x r sub-triangles of level r n.  Barycentric weights are of the triangle's corners 0, 1, 2;
u = weight 1 and v = weight 2 run along the grid's i and j.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Cells:
    """Where points fall in grids of level ``n`` (each point its own): the cell (``i``, ``j``,
    ``upper``) and the point's offsets ``fu``, ``fv`` from the cell's vertex (i, j), in cells."""

    n: np.ndarray
    i: np.ndarray
    j: np.ndarray
    fu: np.ndarray
    fv: np.ndarray
    upper: np.ndarray

    def index(self) -> np.ndarray:
        """Each point's cell index within its triangle."""
        return cell_index(self.n, self.i, self.j, self.upper)

    def corners(self, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, 3) the grid vertices of each point's cell (``base``: its triangle's first vertex) and
        (H, 3) the point's linear weights on them (its barycentrics in the cell)."""
        i, j, fu, fv = self.i, self.j, self.fu, self.fv
        up = self.upper.astype(np.int64)
        # lower cell (i, j), (i + 1, j), (i, j + 1); upper (i + 1, j), (i, j + 1), (i + 1, j + 1)
        corners = base[:, None] + np.column_stack([vertex_index(self.n, i + up, j),
                                                   vertex_index(self.n, i + 1 - up, j + up),
                                                   vertex_index(self.n, i + up, j + 1)])
        weights = np.where(self.upper[:, None], np.column_stack([1.0 - fv, 1.0 - fu, fu + fv - 1.0]),
                           np.column_stack([1.0 - fu - fv, fu, fv]))
        weights = np.clip(weights, 0.0, 1.0)
        return corners, weights / weights.sum(axis=1, keepdims=True)


def cells(n: np.ndarray, barycentric: np.ndarray) -> Cells:
    """The cells of level ``n`` (per point) that points at ``barycentric`` (H, 3) fall in."""
    u = np.clip(barycentric[:, 1], 0.0, 1.0) * n
    v = np.clip(barycentric[:, 2], 0.0, 1.0) * n
    i = np.minimum(np.floor(u).astype(np.int64), n - 1)
    j = np.minimum(np.floor(v).astype(np.int64), n - 1)
    j = np.minimum(j, n - 1 - np.minimum(i, n - 1))
    i = np.minimum(i, n - 1 - j)
    fu, fv = u - i, v - j
    upper = (fu + fv > 1.0) & (i < n - 1 - j)
    return Cells(n, i, j, fu, fv, upper)


def cell_index(n, i, j, upper):
    """The index of cell (i, j, upper) in a grid of level n."""
    return j * (2 * n - j) + 2 * i + upper


def vertex_index(n, i, j):
    """The index of grid vertex (i, j) in a grid of level n."""
    return j * (n + 1) - (j * (j - 1)) // 2 + i


def vertex_total(n):
    """Vertices of a grid of level n."""
    return (n + 1) * (n + 2) // 2


def _cells_in_order(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(i, j, upper) of every cell of level n, in :func:`cell_index`'s order."""
    j, i = np.nonzero(np.arange(n)[:, None] + np.arange(n)[None, :] < n)     # row j, then i: lower cells
    upper = i < n - 1 - j
    i = np.concatenate([i, i[upper]])
    j = np.concatenate([j, j[upper]])
    up = np.concatenate([np.zeros(len(upper), bool), np.ones(int(upper.sum()), bool)])
    order = np.empty(n * n, np.int64)
    order[cell_index(n, i, j, up.astype(np.int64))] = np.arange(n * n)
    return i[order], j[order], up[order]


def sub_triangle_barycentrics(n: int) -> np.ndarray:
    """(n*n, 3) centroids of the sub-triangles of level n, in :func:`cell_index`'s order."""
    i, j, upper = _cells_in_order(n)
    uv = np.column_stack([np.where(upper, i + 2.0 / 3.0, i + 1.0 / 3.0),
                          np.where(upper, j + 2.0 / 3.0, j + 1.0 / 3.0)]) / n
    return np.column_stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]])


def patch_vertices(n: int) -> np.ndarray:
    """(n*n, 3) the grid vertices of each sub-triangle of level n, in :func:`cell_index`'s order."""
    i, j, upper = _cells_in_order(n)
    lower = np.column_stack([vertex_index(n, i, j), vertex_index(n, i + 1, j), vertex_index(n, i, j + 1)])
    top = np.column_stack([vertex_index(n, i + 1, j), vertex_index(n, i, j + 1), vertex_index(n, i + 1, j + 1)])
    return np.where(upper[:, None], top, lower).astype(np.int64)


def sums_at_vertices(cell_vertices: np.ndarray, vertex_count: int, values: np.ndarray | None = None,
                     keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per grid vertex and side (2 * vertex + side): the sum of ``values`` (2C, c, cell-side order
    2 * cell + side; None: sums of width 0) over the cell sides around it, and their count; only
    cell sides where ``keep`` (2C,) bool is set count (None: all).  ``cell_vertices`` (C, 3)."""
    total = np.zeros((2 * vertex_count, 0 if values is None else values.shape[1]))
    count = np.zeros(2 * vertex_count)
    for side in (0, 1):
        rows = slice(None) if keep is None else keep[side::2]
        for k in range(3):
            at = 2 * cell_vertices[rows, k] + side
            if values is not None:
                np.add.at(total, at, values[side::2][rows])
            np.add.at(count, at, 1.0)
    return total, count


def mean_of_visible(cell_vertices: np.ndarray, vertex_count: int, values: np.ndarray, hidden: np.ndarray,
                    field: np.ndarray, count: np.ndarray) -> np.ndarray:
    """``field`` (the mean of ``values`` at each vertex side, from :func:`sums_at_vertices`, whose
    ``count`` of cell sides it takes too) with, where ``hidden`` (2C,) cell sides (shut inside a
    solid) and visible ones meet, the mean of the visible ones alone: the dark sides inside a solid
    would darken the visible surface beside it."""
    shown_total, shown = sums_at_vertices(cell_vertices, vertex_count, values, ~hidden)
    mixed = (shown > 0) & (shown < count)  # some sides visible, the rest (count - shown) hidden
    field[mixed] = shown_total[mixed] / shown[mixed, None]
    return field


def meets_hidden(cell_vertices: np.ndarray, vertex_count: int, hidden: np.ndarray) -> np.ndarray:
    """(C,) bool: the cells with a vertex where ``hidden`` (2C,) and visible cell sides meet (the
    line where a surface runs into a solid)."""
    _, shut = sums_at_vertices(cell_vertices, vertex_count, keep=hidden)
    _, shown = sums_at_vertices(cell_vertices, vertex_count, keep=~hidden)
    mixed = ((shut > 0) & (shown > 0)).reshape(-1, 2).any(axis=1)
    return mixed[cell_vertices].any(axis=1)
