"""Vertex and corner shade points for baking into colour attributes, and the reductions back.

Pure numpy (no ``bpy``).  What Cycles does, read from Blender's source and verified against a
real bake with the pip ``bpy`` 5.0.1 module (POSITION pass into a colour attribute, see
tests/test_shade_points.py):

- ``object_bake_api.cc`` (bake_targets_populate_pixels_color_attributes) makes one bake "pixel"
  per corner (loop), on the first loop triangle that uses the corner, at the corner's own vertex
  (barycentrics (1, 0, 0), (0, 1, 0) or (0, 0, 1)).
- Cycles' ``integrator/init_from_bake.h`` (bake_offset_towards_center) sees a sample exactly at a
  vertex and moves it toward the triangle's centroid by min(|c - P|, 1e-4 * max(|P|_inf, 1)), P in
  world space, then clamps the weights of corners 1 and 2 to [1e-5, 1 - 1e-5], and that of
  corner 0 (1 minus the others) likewise.
- For a point-domain attribute, Blender averages the per-corner results over each vertex's
  corners (bake_targets_output_vertex_colors); for a corner-domain attribute each corner keeps
  its own result.
"""
from __future__ import annotations

import numpy as np

from .shade_points import ShadePoints, SurfaceMesh, build_shade_points

CYCLES_NUDGE = 1e-4
CYCLES_BARYCENTRIC_FLOOR = 1e-5


def corner_triangles(mesh: SurfaceMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each corner that some usable loop triangle uses: (loop, triangle, corner slot 0..2).

    The triangle is the first (lowest index) that uses the loop, as in Blender; triangles the mesh
    cannot use are skipped (``SurfaceMesh.triangle_usable``), so a corner that only they use has
    no sample.  Arrays of equal length, ascending in loop index.
    """
    usable = mesh.usable_subset()
    rows = np.arange(mesh.triangle_count) if usable is None else usable
    flat = mesh.triangle_loops[rows].ravel()
    loops, first = np.unique(flat, return_index=True)
    return loops, rows[first // 3], first % 3


def cycles_vertex_barycentrics(triangle_positions: np.ndarray, corner: np.ndarray) -> np.ndarray:
    """(Q, 3) barycentrics of Cycles' nudged sample for ``corner`` (Q,) of (Q, 3, 3) triangles."""
    p = np.asarray(triangle_positions, dtype=np.float64)
    rows = np.arange(len(p))
    vertex = p[rows, corner]
    gap = np.linalg.norm(p.mean(axis=1) - vertex, axis=1)
    reach = CYCLES_NUDGE * np.maximum(np.abs(vertex).max(axis=1), 1.0)
    alpha = np.minimum(np.divide(reach, gap, out=np.zeros_like(gap), where=gap > 0.0), 1.0)
    b = np.zeros((len(p), 3))
    b[rows, corner] = 1.0
    b += alpha[:, None] * (1.0 / 3.0 - b)
    low, high = CYCLES_BARYCENTRIC_FLOOR, 1.0 - CYCLES_BARYCENTRIC_FLOOR
    w1 = np.clip(b[:, 1], low, high)
    w2 = np.clip(b[:, 2], low, high)
    w0 = np.clip(1.0 - w1 - w2, low, high)
    return np.stack([w0, w1, 1.0 - w0 - w1], axis=1)


def corner_shade_points(mesh: SurfaceMesh, *, nudge: str = "cycles") -> ShadePoints:
    """One shade point per corner (loop); ``target`` is the loop index.

    ``nudge="cycles"`` places each sample as Cycles does (see the module notes), so the result
    matches a Cycles bake into a colour attribute; ``nudge="relative"`` instead moves it only
    ``INTERIOR_NUDGE`` nudge distances toward the centroid (a nudge relative to the triangle, not
    at least 1e-4 scene units, which matters in millimetre-sized scenes).  Either way the point
    stays on the surface, as for texels.  Reduce the per-point results with
    :func:`samples_to_corners` and, for a point-domain attribute, :func:`corners_to_vertices`.
    """
    loops, triangle, corner = corner_triangles(mesh)
    if nudge == "cycles":
        tri_positions = mesh.positions[mesh.triangle_vertices[triangle]]
        barycentric = cycles_vertex_barycentrics(tri_positions, corner)
        return build_shade_points(mesh, triangle, barycentric, loops, interior_nudge=False)
    if nudge == "relative":
        barycentric = np.zeros((len(loops), 3))
        barycentric[np.arange(len(loops)), corner] = 1.0
        return build_shade_points(mesh, triangle, barycentric, loops, interior_nudge=True)
    raise ValueError(f"nudge must be 'cycles' or 'relative', got {nudge!r}")


def loop_vertices(mesh: SurfaceMesh) -> np.ndarray:
    """(L,) int64 vertex index of each loop, from the loop triangles (-1 where none uses it)."""
    result = np.full(mesh.loop_count, -1, dtype=np.int64)
    result[mesh.triangle_loops.ravel()] = mesh.triangle_vertices.ravel()
    return result


def samples_to_corners(values, points: ShadePoints, loop_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-point results (Q,) or (Q, C) -> (L, C) float64 per corner, and (L,) bool "has a sample".

    Corners without a sample stay 0 (Cycles leaves them 0 as well).
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or len(values) != len(points):
        raise ValueError(f"values must have shape ({len(points)},) or ({len(points)}, C), got {values.shape}")
    corners = np.zeros((loop_count, values.shape[1]))
    present = np.zeros(loop_count, dtype=bool)
    corners[points.target] = values
    present[points.target] = True
    return corners, present


def corners_to_vertices(corner_values, loop_vertex, vertex_count: int, present=None) -> tuple[np.ndarray, np.ndarray]:
    """Average corner values (L,) or (L, C) over each vertex's corners, as Blender does for a
    point-domain colour attribute.

    ``loop_vertex`` (L,) is each loop's vertex (``mesh.loops.foreach_get("vertex_index")`` or
    :func:`loop_vertices`); ``present`` (L,) bool limits the mean to corners that were baked.
    Returns ((V, C) float64 means, 0 for vertices without corners, and the (V,) int64 counts).
    """
    values = np.asarray(corner_values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    loop_vertex = np.asarray(loop_vertex, dtype=np.int64)
    if values.ndim != 2 or loop_vertex.shape != (len(values),):
        raise ValueError(f"loop_vertex must have shape ({len(values)},), got {loop_vertex.shape}")
    use = loop_vertex >= 0
    if present is not None:
        use &= np.asarray(present, dtype=bool)
    if np.any(loop_vertex[use] >= vertex_count):
        raise ValueError(f"loop_vertex has indices outside [0, {vertex_count})")
    vertex = loop_vertex[use]
    count = np.bincount(vertex, minlength=vertex_count)
    sums = np.stack([np.bincount(vertex, weights=values[use, c], minlength=vertex_count)
                     for c in range(values.shape[1])], axis=1)
    means = np.divide(sums, count[:, None], out=np.zeros_like(sums), where=count[:, None] > 0)
    return means, count.astype(np.int64)
