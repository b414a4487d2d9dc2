"""Shade points on a triangle mesh: where the visibility core is asked to integrate.

Pure numpy (no ``bpy``), so pytest exercises it alone.  Data flows one way:

    bpy layer (foreach_get, world space) -> SurfaceMesh -> texels.py / vertex_samples.py
        -> ShadePoints -> core.Scene.integrate(points.position, points.normal)
        -> per-point results -> texels.texel_image / vertex_samples.corners_to_vertices

A shade point lies on a loop triangle at barycentric coordinates ``barycentric`` (the weights of
the triangle's corners 0, 1, 2, Blender's order).  Its ``position`` stays on the surface, nudged
into the triangle's interior (see :func:`nudge_distance`): the core decides which side of its face
it is integrated from, and whether it rests on another surface (the contact rule,
native/src/surface_point.h).  Moving it off the surface here instead would push a point that rests
on a floor through the floor, where it sees the open space behind it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Nudge rule constants, see nudge_distance().
COORDINATE_NUDGE = 2.0**-40
EDGE_NUDGE = 2.0**-20
# The nudge toward the triangle centroid, in units of nudge_distance().
INTERIOR_NUDGE = 4.0


def _as_float_array(name: str, value, shape_tail: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (n, {', '.join(map(str, shape_tail))}), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return array


def _as_index_array(name: str, value, shape_tail: tuple[int, ...], bound: int) -> np.ndarray:
    array = np.asarray(value)
    if array.size == 0:
        array = array.astype(np.int64)
    if not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"{name} must hold integers, got dtype {array.dtype}")
    if array.ndim != 1 + len(shape_tail) or array.shape[1:] != shape_tail:
        tail = "".join(f", {s}" for s in shape_tail)
        raise ValueError(f"{name} must have shape (n{tail}), got {array.shape}")
    array = array.astype(np.int64, copy=False)
    if array.size and (array.min() < 0 or array.max() >= bound):
        raise ValueError(f"{name} has indices outside [0, {bound})")
    return array


@dataclass(frozen=True)
class SurfaceMesh:
    """One mesh object as the bake sees it, in world space.

    The arrays are what a bpy layer reads with ``foreach_get`` from an evaluated mesh, after
    ``mesh.calc_loop_triangles()`` (corner normals already hold flat, smooth and custom split
    normals), transformed to world space (see :meth:`from_object_space`):

    - ``positions`` (N, 3) float64: vertex positions.
    - ``triangle_vertices`` (T, 3) int64: ``loop_triangles[...].vertices``.
    - ``triangle_loops`` (T, 3) int64: ``loop_triangles[...].loops`` (corner indices).
    - ``loop_normals`` (L, 3) float64: corner (shading) normals, any length > 0.
      Where every corner of a vertex has the same normal and no UVs are read (a sculpt as a
      selected-to-active source, ``export.checked_surface_mesh(corners=False)``) the corners may
      be the vertices: ``loop_normals`` (N, 3) per vertex and ``triangle_loops`` the same array as
      ``triangle_vertices``.
    - ``loop_uvs`` (L, 2) float64 or None: the UV map the bake rasterises.
    - ``triangle_polygons`` (T,) int64 or None: ``loop_triangles[...].polygon_index``.
    - ``triangle_flat`` (T,) bool or None: triangles shaded with their own geometric normal
      instead of interpolated ``loop_normals`` (see :func:`cycles_shading_normals`).
    - ``mirrored``: the object matrix has a negative determinant, so the world-space winding is
      reversed relative to the normals (Blender's normals stay on the physical side).
    - ``terminator_offset``: the object's *Shadow Terminator > Geometry Offset*
      (``Object.shadow_terminator_geometry_offset``, 0.1 by default). Where it is > 0, shade points
      of smooth-shaded triangles are lifted onto the smooth surface the normals describe, as Cycles
      lifts its shadow rays (see :func:`terminator_lift`).
    - ``triangle_usable`` (T,) bool or None: triangles that hold shade points (None: all).  The
      others could not be used (``addon/mesh_checks.py``: non-finite or far-flung corners, no
      area); texels, corners and rays leave them out.
    """

    positions: np.ndarray
    triangle_vertices: np.ndarray
    triangle_loops: np.ndarray
    loop_normals: np.ndarray
    loop_uvs: np.ndarray | None = None
    triangle_polygons: np.ndarray | None = None
    triangle_flat: np.ndarray | None = None
    mirrored: bool = False
    terminator_offset: float = 0.0
    triangle_usable: np.ndarray | None = None

    def __post_init__(self):
        positions = _as_float_array("positions", self.positions, (3,))
        loop_normals = _as_float_array("loop_normals", self.loop_normals, (3,))
        n_vertices, n_loops = len(positions), len(loop_normals)
        triangle_vertices = _as_index_array("triangle_vertices", self.triangle_vertices, (3,), n_vertices)
        if self.triangle_loops is self.triangle_vertices and n_loops == n_vertices:   # corners that are vertices
            triangle_loops = triangle_vertices
        else:
            triangle_loops = _as_index_array("triangle_loops", self.triangle_loops, (3,), n_loops)
        if len(triangle_loops) != len(triangle_vertices):
            raise ValueError(
                f"triangle_loops has {len(triangle_loops)} rows but triangle_vertices has {len(triangle_vertices)}")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "loop_normals", loop_normals)
        object.__setattr__(self, "triangle_vertices", triangle_vertices)
        object.__setattr__(self, "triangle_loops", triangle_loops)
        if self.loop_uvs is not None:
            loop_uvs = _as_float_array("loop_uvs", self.loop_uvs, (2,))
            if len(loop_uvs) != n_loops:
                raise ValueError(f"loop_uvs has {len(loop_uvs)} rows but loop_normals has {n_loops}")
            object.__setattr__(self, "loop_uvs", loop_uvs)
        if self.triangle_polygons is not None:
            polygons = np.asarray(self.triangle_polygons)
            if polygons.shape != (len(triangle_vertices),) or not np.issubdtype(polygons.dtype, np.integer):
                raise ValueError(f"triangle_polygons must be integers of shape ({len(triangle_vertices)},)")
            object.__setattr__(self, "triangle_polygons", polygons.astype(np.int64, copy=False))
        if self.triangle_flat is not None:
            flat = np.asarray(self.triangle_flat)
            if flat.shape != (len(triangle_vertices),) or flat.dtype != bool:
                raise ValueError(f"triangle_flat must be booleans of shape ({len(triangle_vertices)},)")
            object.__setattr__(self, "triangle_flat", flat)
        if self.triangle_usable is not None:
            usable = np.asarray(self.triangle_usable)
            if usable.shape != (len(triangle_vertices),) or usable.dtype != bool:
                raise ValueError(f"triangle_usable must be booleans of shape ({len(triangle_vertices)},)")
            object.__setattr__(self, "triangle_usable", None if usable.all() else usable)
        object.__setattr__(self, "mirrored", bool(self.mirrored))
        offset = float(self.terminator_offset)
        if not (np.isfinite(offset) and offset >= 0.0):
            raise ValueError(f"terminator_offset must be finite and >= 0, got {self.terminator_offset!r}")
        object.__setattr__(self, "terminator_offset", offset)

    @classmethod
    def from_object_space(cls, positions, triangle_vertices, triangle_loops, loop_normals, matrix_world,
                          loop_uvs=None, triangle_polygons=None, triangle_flat=None,
                          terminator_offset: float = 0.0, triangle_usable=None) -> SurfaceMesh:
        """Build from object-space arrays and the 4x4 ``object.matrix_world``.

        Positions get the affine map; normals the inverse transpose (then unit length), which keeps
        them on the same physical side under non-uniform and negative scale.  A matrix with zero
        scale on some axis has no inverse: its normals turn towards the flattened axis, as Cycles
        turns them (:func:`normal_matrix`).
        """
        matrix = np.asarray(matrix_world, dtype=np.float64)
        if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
            raise ValueError(f"matrix_world must be a finite 4x4 matrix, got shape {matrix.shape}")
        linear = matrix[:3, :3]
        determinant = np.linalg.det(linear)
        world_positions = _as_float_array("positions", positions, (3,)) @ linear.T + matrix[:3, 3]
        # n_world = inverse(linear)^T n, written for row vectors.
        world_normals = _as_float_array("loop_normals", loop_normals, (3,)) @ normal_matrix(linear)
        return cls(world_positions, triangle_vertices, triangle_loops, world_normals, loop_uvs,
                   triangle_polygons, triangle_flat, mirrored=determinant < 0.0,
                   terminator_offset=terminator_offset, triangle_usable=triangle_usable)

    @property
    def triangle_count(self) -> int:
        return len(self.triangle_vertices)

    @property
    def loop_count(self) -> int:
        return len(self.loop_normals)

    def triangle_positions(self) -> np.ndarray:
        """(T, 3, 3) float64: the world positions of each loop triangle's corners."""
        return self.positions[self.triangle_vertices]

    def usable_subset(self, triangles=None) -> np.ndarray | None:
        """The loop triangles of ``triangles`` (indices; None: all) that hold shade points, as
        indices (None when that is all of them)."""
        if self.triangle_usable is None:
            return triangles
        chosen = np.arange(self.triangle_count) if triangles is None else np.asarray(triangles, dtype=np.int64)
        return chosen[self.triangle_usable[chosen]]

    def triangle_uvs(self) -> np.ndarray:
        """(T, 3, 2) float64: the UVs of each loop triangle's corners."""
        if self.loop_uvs is None:
            raise ValueError("loop_uvs is None: this mesh has no UV map to bake into")
        return self.loop_uvs[self.triangle_loops]


# What Cycles adds to the diagonal of a transform it cannot invert (util/transform.cpp,
# projection_inverse: "matrix is degenerate (e.g. 0 scale on some axis) ... try to invert it anyway").
SINGULAR_NUDGE = 1e-8


def normal_matrix(linear: np.ndarray) -> np.ndarray:
    """inverse(linear), the map of normals written for row vectors (n_world = n @ inverse).  A
    singular ``linear`` (zero scale on an axis) is inverted as Cycles does it, with 1e-8 added to its
    diagonal: normals then point along the flattened axis, the limit of an ever thinner scale."""
    linear = np.asarray(linear, dtype=np.float64)
    if np.linalg.det(linear) != 0.0:
        try:
            return np.linalg.inv(linear)
        except np.linalg.LinAlgError:
            pass
    return np.linalg.inv(linear + SINGULAR_NUDGE * np.eye(3))


def cycles_normal_domain(custom_normal_domain: str | None = None, sharp_faces=None, sharp_edges=None) -> str:
    """Which normals Cycles shades a mesh with: 'POINT', 'FACE' or 'CORNER'.

    Blender's ``Mesh::normals_domain(support_sharp_face=true)``, which Cycles (Blender 5.0) calls:
    a ``custom_normal`` attribute decides by its domain; all faces or all edges sharp give FACE;
    no sharp edge gives POINT even with some sharp faces (Cycles shades those flat itself);
    anything else CORNER.  Note that ``bpy``'s ``Mesh.normals_domain`` answers without sharp-face
    support, so it says CORNER for a mix of flat and smooth faces where Cycles uses POINT
    (verified: Cycles' NORMAL bake then interpolates vertex normals, not corner normals).
    ``sharp_faces`` (F,) and ``sharp_edges`` (E,) are the boolean attributes (None = all False).
    """
    if custom_normal_domain in ("POINT", "FACE", "CORNER"):
        return custom_normal_domain
    faces = np.zeros(0, bool) if sharp_faces is None else np.asarray(sharp_faces, dtype=bool)
    edges = np.zeros(0, bool) if sharp_edges is None else np.asarray(sharp_edges, dtype=bool)
    if (faces.size and faces.all()) or (edges.size and edges.all()):
        return "FACE"
    if not edges.any():
        return "POINT"
    return "CORNER"


def cycles_shading_normals(domain: str, loop_vertices, vertex_normals, corner_normals,
                           triangle_polygons, sharp_faces=None) -> tuple[np.ndarray, np.ndarray | None]:
    """``(loop_normals, triangle_flat)`` for :class:`SurfaceMesh` so that shading normals are the
    ones Cycles renders and bakes with (each case verified with a Cycles NORMAL bake):

    - POINT: vertex normals, interpolated; triangles of sharp faces shade with their triangle's
      geometric normal.
    - FACE: every triangle shades with its own geometric normal (not the polygon's normal, which
      differs on a non-planar quad).
    - CORNER: corner normals (``Mesh.corner_normals``), interpolated; a flat face's corners hold
      its polygon normal.

    ``loop_vertices`` (L,), ``vertex_normals`` (N, 3) (``Mesh.vertex_normals``), ``corner_normals``
    (L, 3), ``triangle_polygons`` (T,), ``sharp_faces`` (F,) bool or None.  With ``loop_vertices``
    None in the POINT domain the normals are returned per vertex (N, 3), for a SurfaceMesh whose
    corners are its vertices (a sculpt as a selected-to-active source: the same normals at every
    corner of a vertex, without an array of its millions of corners).
    """
    triangle_polygons = np.asarray(triangle_polygons, dtype=np.int64)
    if domain == "CORNER":
        return np.asarray(corner_normals, dtype=np.float64), None
    if domain == "FACE":
        return np.asarray(corner_normals, dtype=np.float64), np.ones(len(triangle_polygons), bool)
    if domain == "POINT":
        # Gathered as read (float32) and then widened: the same floats as widening first, half the traffic.
        gathered = np.asarray(vertex_normals)
        if loop_vertices is not None:   # None: per vertex (see above)
            gathered = gathered[np.asarray(loop_vertices, dtype=np.int64)]
        loop_normals = np.asarray(gathered, dtype=np.float64)
        if sharp_faces is None:
            return loop_normals, None
        return loop_normals, np.asarray(sharp_faces, dtype=bool)[triangle_polygons]
    raise ValueError(f"domain must be 'POINT', 'FACE' or 'CORNER', got {domain!r}")


@dataclass(frozen=True)
class ShadePoints:
    """Q points to integrate at, with what is needed to write results back.

    - ``position`` (Q, 3) float64: on the surface (nudged into the triangle, and lifted onto the
      smooth surface where the terminator offset applies); pass as ``points`` to the core.
    - ``normal`` (Q, 3) float64: unit shading normal (interpolated corner normals); pass as
      ``normals``.
    - ``surface_position`` (Q, 3) float64: the point on its triangle, before the terminator lift.
    - ``geometric_normal`` (Q, 3) float64: unit face normal of the loop triangle by its winding
      (mirrored objects accounted for); zero for a zero-area triangle.
    - ``triangle`` (Q,) int64: loop-triangle index.
    - ``barycentric`` (Q, 3) float64: weights of the triangle's corners 0, 1, 2 (sum 1).
    - ``target`` (Q,) int64: where the result goes: a flat pixel index ``j * width + i`` (texels)
      or a loop index (colour attributes).
    """

    position: np.ndarray
    normal: np.ndarray
    surface_position: np.ndarray
    geometric_normal: np.ndarray
    triangle: np.ndarray
    barycentric: np.ndarray
    target: np.ndarray

    def __len__(self) -> int:
        return len(self.triangle)


def face_normals(triangle_positions: np.ndarray, mirrored: bool = False) -> np.ndarray:
    """(T, 3) unit normals of (T, 3, 3) triangles by winding (zero rows for zero area)."""
    p = np.asarray(triangle_positions, dtype=np.float64)
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0.0)
    return -normal if mirrored else normal


def nudge_distance(triangle_positions: np.ndarray) -> np.ndarray:
    """(T,) length unit of the interior nudge for each of the (T, 3, 3) triangles.

    delta = max(2^-40 * max|vertex coordinate|, 2^-20 * longest edge).

    A point nudged INTERIOR_NUDGE deltas into its triangle must be in the triangle's interior for
    the core, i.e. farther inside every edge than the core's touch tolerance (32 rounding units
    of the coordinates, native/src/surface_point.cpp), so that the core sees it on its own face
    only and not also on the neighbour across the edge:
    - The coordinate term covers the rounding of the position and of the core's normalisation, a
      few ulps of the largest coordinate: 2^-40 is about 128 times the tolerance (2^-52 * 32 * 2),
      and still moves a point 1e4 units from the origin by only 9e-9.
    - The edge term covers the error of the neighbour's plane: a normal computed from edge vectors
      is off by about eps * (l^2 / area), which grows on slivers; 1e-6 of the longest edge is far
      above that (unless the triangle is a sliver with aspect ratio beyond 1e9), and far below
      anything visible.
    """
    p = np.asarray(triangle_positions, dtype=np.float64)
    magnitude = np.abs(p).max(axis=(1, 2))
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)
    longest = np.linalg.norm(edges, axis=2).max(axis=1)
    return np.maximum(COORDINATE_NUDGE * magnitude, EDGE_NUDGE * longest)


def terminator_lift(corners: np.ndarray, corner_normals: np.ndarray, barycentric: np.ndarray,
                    surface_position: np.ndarray) -> np.ndarray:
    """(Q,) height of the smooth surface above a point of a flat triangle, along its shading normal.

    A low-poly mesh with smooth normals stands for a curved surface that bulges above its flat
    triangles; a point on a triangle then sees its neighbours from below and shadows itself near the
    terminator. Cycles hides this by starting shadow rays from the curved surface instead (Hanika,
    "Hacking the Shadow Terminator", Ray Tracing Gems II, 2021): the height is the larger of
    - half a parabolic estimate, sum over corner pairs i < j of b_i b_j (n_j - n_i) . (x_j - x_i),
      which vanishes for a flat triangle and is positive where the normals spread apart, and
    - a linear envelope: for each corner, how far the triangle's other corners rise above that
      corner's tangent plane, carried to the point; the smallest of the three.
    ``corners`` (Q, 3, 3) and unit ``corner_normals`` (Q, 3, 3) per point, ``barycentric`` (Q, 3),
    ``surface_position`` (Q, 3) the point on the flat triangle.
    """
    b = barycentric
    parabolic = np.zeros(len(b))
    for i, j in ((0, 1), (0, 2), (1, 2)):
        spread = np.einsum("qk,qk->q", corner_normals[:, j] - corner_normals[:, i], corners[:, j] - corners[:, i])
        parabolic += b[:, i] * b[:, j] * spread
    envelope = np.full(len(b), np.inf)
    for i in range(3):
        rise = np.zeros(len(b))
        for j in range(3):
            if j != i:
                rise = np.maximum(rise, np.einsum("qk,qk->q", corners[:, j] - corners[:, i], corner_normals[:, i]))
        own = np.einsum("qk,qk->q", corners[:, i] - surface_position, corner_normals[:, i])
        envelope = np.minimum(envelope, np.maximum(own + rise, 0.0))
    return np.maximum(envelope, 0.5 * parabolic)


def _row_lengths(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` at unit length (zero rows stay zero)."""
    lengths = _row_lengths(v)[:, None]
    return np.divide(v, lengths, out=np.zeros_like(v), where=lengths > 0)


def _blend(barycentric: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Rows of barycentric (Q, 3) applied to corner values a, b, c (Q, k)."""
    return barycentric[:, 0:1] * a + barycentric[:, 1:2] * b + barycentric[:, 2:3] * c


def nudge_toward_centroid(barycentric: np.ndarray, point: np.ndarray, centroid: np.ndarray,
                          distance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Move points along the straight line to their triangle's centroid by ``distance``.

    ``barycentric`` (Q, 3) of ``point`` (Q, 3) in triangles with ``centroid`` (Q, 3); ``distance``
    (Q,).  A point closer to the centroid than ``distance`` lands on it.  Returns the new (Q, 3)
    barycentrics and points: p is linear in the barycentrics, so p' = p + a (c - p) and
    b' = b + a (1/3 - b) with a = min(1, distance / |c - p|).
    """
    b = np.asarray(barycentric, dtype=np.float64)
    toward = centroid - point
    gap = _row_lengths(toward)
    alpha = np.divide(distance, gap, out=np.zeros_like(gap), where=gap > 0.0)
    alpha = np.minimum(alpha, 1.0)[:, None]
    return b + alpha * (1.0 / 3.0 - b), point + alpha * toward


def build_shade_points(mesh: SurfaceMesh, triangle: np.ndarray, barycentric: np.ndarray,
                       target: np.ndarray, *, interior_nudge: bool = True) -> ShadePoints:
    """Evaluate points at (triangle, barycentric) on the surface.

    Positions and shading normals are interpolated with the barycentrics; corner normals are made
    unit length first, so their lengths do not weight the blend.  Triangles marked
    ``triangle_flat`` take their geometric normal.  With ``interior_nudge`` the
    point moves ``INTERIOR_NUDGE`` times :func:`nudge_distance` toward its centroid, so a point
    exactly on an edge or vertex (a texel centre on a shared UV edge) lies on its own triangle only,
    as Cycles' samples do: at a 90-degree edge of a box it is then strictly behind the other face
    instead of exactly in its plane.  The point is not moved off the surface: the core takes it
    from the side of its face that the shading normal points to (the hemisphere it integrates
    over), or finds it resting on another surface (native/src/surface_point.h).
    """
    return ShadePointBuilder(mesh).points(triangle, barycentric, target, interior_nudge=interior_nudge)


class ShadePointBuilder:
    """:func:`build_shade_points` for one mesh, many times: a bake makes its shade points tile by
    tile, and a high-poly source of millions of triangles gets a few of them hit per tile, so what
    a point needs of its triangle (normal, nudge length, centroid) and corners (unit normals) is
    computed for that point only, never for the whole mesh.  The points are the ones
    :func:`build_shade_points` makes, bit for bit (each point's arithmetic is its own, row by row,
    whatever else is computed beside it)."""

    def __init__(self, mesh: SurfaceMesh):
        self.mesh = mesh
        self._triangle_uvs = None

    @property
    def triangle_uvs(self) -> np.ndarray:
        """The mesh's ``triangle_uvs()``, computed once."""
        if self._triangle_uvs is None:
            self._triangle_uvs = self.mesh.triangle_uvs()
        return self._triangle_uvs

    def points(self, triangle: np.ndarray, barycentric: np.ndarray, target: np.ndarray, *,
               interior_nudge: bool = True) -> ShadePoints:
        """The shade points at (triangle, barycentric), as :func:`build_shade_points`."""
        triangle = np.asarray(triangle, dtype=np.int64)
        barycentric = np.asarray(barycentric, dtype=np.float64)
        if triangle.shape != (len(barycentric),) or barycentric.shape[1:] != (3,):
            raise ValueError(f"triangle (Q,) and barycentric (Q, 3) disagree: {triangle.shape}, {barycentric.shape}")
        count = len(triangle)
        out = ShadePoints(position=np.empty((count, 3)), normal=np.empty((count, 3)),
                          surface_position=np.empty((count, 3)), geometric_normal=np.empty((count, 3)),
                          triangle=triangle, barycentric=np.empty((count, 3)),
                          target=np.asarray(target, dtype=np.int64))
        # Chunks small enough for the temporaries to stay in cache: about 3x faster than whole arrays.
        for start in range(0, count, _POINT_CHUNK):
            part = slice(start, min(start + _POINT_CHUNK, count))
            _evaluate_points(self.mesh, triangle[part], barycentric[part], interior_nudge, out, part)
        return out


_POINT_CHUNK = 1 << 15


#: Below this share of runs among a chunk's points (a run: consecutive points on one triangle) a
#: triangle's corners, normals and nudge length are computed once per run, not once per point.
_RUN_SHARE = 0.5


def _evaluate_points(mesh: SurfaceMesh, triangle: np.ndarray, barycentric: np.ndarray, interior_nudge: bool,
                     out: ShadePoints, part: slice) -> None:
    # A texel's footprint puts its points on the triangle its ray hit, one after another: what a
    # point needs of its triangle is then computed once per run of them and repeated, row by row
    # the same arithmetic, so the same bits as point by point.
    first = np.flatnonzero(np.concatenate(([True], triangle[1:] != triangle[:-1])))
    runs = np.diff(np.append(first, len(triangle))) if len(first) < _RUN_SHARE * len(triangle) else None
    each = triangle if runs is None else triangle[first]
    # np.take: the rows indexing gives, 2-3x faster from a sculpt's millions (random gathers).
    vertices = np.take(mesh.triangle_vertices, each, axis=0)
    corners = np.take(mesh.positions, vertices, axis=0)                  # (q, 3, 3), this chunk's triangles
    geometric = face_normals(corners, mesh.mirrored)
    centroid = corners.mean(axis=1) if interior_nudge else None
    nudge = INTERIOR_NUDGE * nudge_distance(corners) if interior_nudge else None
    # A surface whose corners are its vertices (SurfaceMesh's loop_normals) gathers its rows once.
    loops = vertices if mesh.triangle_loops is mesh.triangle_vertices else np.take(mesh.triangle_loops, each, axis=0)
    unit_loop_normals = _unit_rows(np.take(mesh.loop_normals, loops.ravel(), axis=0)).reshape(len(loops), 3, 3)
    flat = None if mesh.triangle_flat is None else mesh.triangle_flat[each]
    if runs is not None:
        corners, geometric, unit_loop_normals = (np.repeat(a, runs, axis=0) for a in (corners, geometric,
                                                                                      unit_loop_normals))
        centroid, nudge, flat = (None if a is None else np.repeat(a, runs, axis=0) for a in (centroid, nudge, flat))
    surface_position = _blend(barycentric, *(corners[:, k] for k in range(3)))
    if interior_nudge:
        barycentric, surface_position = nudge_toward_centroid(barycentric, surface_position, centroid, nudge)

    normal = _blend(barycentric, *(unit_loop_normals[:, k] for k in range(3)))
    length = _row_lengths(normal)
    degenerate = length <= 1e-12
    normal = np.divide(normal, length[:, None], out=np.zeros_like(normal), where=~degenerate[:, None])
    if flat is not None:
        degenerate |= flat
    normal[degenerate] = geometric[degenerate]

    position = surface_position.copy()
    if mesh.terminator_offset > 0.0:
        # Smooth triangles whose normals lie on their front side: lift onto the smooth surface.
        smooth = ~degenerate & (np.einsum("qj,qj->q", geometric, normal) >= 0.0)
        if smooth.all():   # a sculpt, as a rule: no copies of the points' rows
            position += terminator_lift(corners, unit_loop_normals, barycentric, surface_position)[:, None] * normal
        elif np.any(smooth):
            lift = terminator_lift(corners[smooth], unit_loop_normals[smooth], barycentric[smooth],
                                   surface_position[smooth])
            position[smooth] += lift[:, None] * normal[smooth]
    out.position[part] = position
    out.normal[part] = normal
    out.surface_position[part] = surface_position
    out.geometric_normal[part] = geometric
    out.barycentric[part] = barycentric
