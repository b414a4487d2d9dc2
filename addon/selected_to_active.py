"""Selected to active: each sample of the target mapped onto the source objects, as Cycles does.

Pure numpy (no ``bpy``).  A high-poly *source* is baked into a low-poly *target*'s UV layout (or
colour attributes): every sample point of the target sends one ray to the sources, and the point
it hits, with the source's own interpolated shading normal, is where the core integrates.

What Cycles does, read from Blender's ``bake.cc`` (``RE_bake_pixels_populate_from_objects``,
``calc_point_from_barycentric_extrusion``, ``calc_point_from_barycentric_cage``,
``cast_ray_highpoly``) and ``object_bake_api.cc``, and measured with the pip ``bpy`` 5.0.1
(tests/test_selected_to_active.py repeats each measurement):

- **Extrusion** (no cage object): the sample's point on the target, in *object* space, is pushed
  out by ``cage_extrusion`` along the interpolated normals of the mesh split at its sharp edges and
  flat faces (the corner normals Blender computes from the geometry; with custom normals, which do
  not count, the vertex normals ``Mesh.vertex_normals``) on smooth faces and along the polygon's
  normal on flat ones; with *Cage* on but no cage object, along the vertex normals everywhere.
  (Measured: a 16-sided low poly with sharp rims, tilted in a 64-sided high poly, bakes AO RMSE
  0.11 from Cycles along its vertex normals and 0.031, Cycles' noise, along the split ones, as it
  does with an Edge Split applied.)  The object's matrix then
  maps the point to world space (so the extrusion scales with the object), and the ray points back
  inward: minus that normal, mapped by the inverse transpose.
- **Cage object** (same faces as the target): the ray starts at the point with the same
  barycentrics on the cage's triangle (world space) and aims at the target's point; Extrusion is
  not used.
- **The ray** hits the closest source triangle, front or back, at or after its start, within
  ``max_ray_distance`` of it in world units (0: unlimited).  A source surface outside the
  extruded point (beyond the cage) is not found.
- **A miss** is not baked: the texel (or corner) holds what an uncovered one holds (nothing; alpha
  0 in new images), and the margin fills it from baked neighbours like any uncovered texel.
- **What occludes** (measured: an AO bake under each configuration): everything that renders,
  except the target and the cage object, which the bake hides; the sources occlude even when they
  are hidden from render (the bake shows them).  Objects that are neither keep their visibility.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .shade_points import ShadePointBuilder, ShadePoints, SurfaceMesh, normal_matrix


@dataclass(frozen=True)
class CageMesh:
    """What a target (or cage) contributes to the rays, in object space, and its matrix.

    - ``positions`` (N, 3): vertex positions (``Mesh.vertices.co``).
    - ``vertex_normals`` (N, 3): ``Mesh.vertex_normals`` (unit length).
    - ``triangle_vertices`` (T, 3): ``loop_triangles[...].vertices``.
    - ``triangle_polygons`` (T,): ``loop_triangles[...].polygon_index``.
    - ``polygon_normals`` (F, 3): ``Mesh.polygon_normals``.
    - ``polygon_smooth`` (F,) bool: ``polygons[...].use_smooth``.
    - ``matrix_world`` (4, 4).
    - ``corner_normals`` (L, 3) and ``triangle_loops`` (T, 3), or None: the normals of the mesh split
      at its sharp edges and flat faces, per corner, which smooth faces extrude along (else the
      vertex normals).
    """

    positions: np.ndarray
    vertex_normals: np.ndarray
    triangle_vertices: np.ndarray
    triangle_polygons: np.ndarray
    polygon_normals: np.ndarray
    polygon_smooth: np.ndarray
    matrix_world: np.ndarray
    corner_normals: np.ndarray | None = None
    triangle_loops: np.ndarray | None = None

    def __post_init__(self):
        for name in ("positions", "vertex_normals", "polygon_normals", "matrix_world"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        if self.corner_normals is not None:
            object.__setattr__(self, "corner_normals", np.asarray(self.corner_normals, dtype=np.float64))
            object.__setattr__(self, "triangle_loops", np.asarray(self.triangle_loops, dtype=np.int64))
        object.__setattr__(self, "triangle_vertices", np.asarray(self.triangle_vertices, dtype=np.int64))
        object.__setattr__(self, "triangle_polygons", np.asarray(self.triangle_polygons, dtype=np.int64))
        object.__setattr__(self, "polygon_smooth", np.asarray(self.polygon_smooth, dtype=bool))
        if self.matrix_world.shape != (4, 4):
            raise ValueError(f"matrix_world must be 4 x 4, got {self.matrix_world.shape}")
        if self.vertex_normals.shape != self.positions.shape:
            raise ValueError("vertex_normals and positions differ in shape")

    @property
    def triangle_count(self) -> int:
        return len(self.triangle_vertices)

    def points(self, triangle: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
        """(Q, 3) object-space points at (triangle, barycentric)."""
        corners = self.positions[self.triangle_vertices[triangle]]
        return np.einsum("qk,qkj->qj", barycentric, corners)

    def to_world(self, points: np.ndarray) -> np.ndarray:
        return points @ self.matrix_world[:3, :3].T + self.matrix_world[:3, 3]


def inverse_2x2(m: np.ndarray) -> np.ndarray:
    """``np.linalg.inv`` of (K, 2, 2) matrices, the same bits, in a few whole-array operations.

    LAPACK's LU with partial pivoting written out for 2 x 2 (the larger of the first column's
    magnitudes pivots, the first on a tie; the pivots are applied as reciprocals, as the bundled
    OpenBLAS does).  numpy calls LAPACK once per matrix, and OpenBLAS's threads make each call cost
    20-130 us on a busy 2-core machine: over a second for a 512^2 map's texels.  Matrices that are
    singular or whose entries are not normal floats go to ``np.linalg.inv`` (so it raises as before).
    """
    a00, a01, a10, a11 = m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1]
    swap = np.abs(a10) > np.abs(a00)
    pivot, right = np.where(swap, a10, a00), np.where(swap, a11, a01)
    below, corner = np.where(swap, a00, a10), np.where(swap, a01, a11)
    with np.errstate(all="ignore"):
        inv_pivot = 1.0 / pivot
        factor = below * inv_pivot
        inv_last = 1.0 / (corner - factor * right)
        # Rows of P I after forward substitution with L: (1, 0) and (-factor, 1) in pivoted order.
        x1_a, x1_b = (0.0 - factor) * inv_last, inv_last
        x0_a, x0_b = (1.0 - right * x1_a) * inv_pivot, (0.0 - right * x1_b) * inv_pivot
    out = np.empty_like(m)
    out[:, 0, 0], out[:, 0, 1] = np.where(swap, x0_b, x0_a), np.where(swap, x0_a, x0_b)
    out[:, 1, 0], out[:, 1, 1] = np.where(swap, x1_b, x1_a), np.where(swap, x1_a, x1_b)
    tiny = np.finfo(np.float64).tiny
    plain = (np.abs(pivot) >= tiny) & np.isfinite(inv_last) & (np.abs(inv_last) > 0) & np.isfinite(out).all(axis=(1, 2))
    if not plain.all():
        out[~plain] = np.linalg.inv(m[~plain])
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def extrusion_rays(mesh: CageMesh, triangle, barycentric, extrusion: float, smooth_everywhere: bool = False):
    """(origins, directions) in world space for samples (triangle (Q,), barycentric (Q, 3)) of the
    target ``mesh`` pushed out by ``extrusion`` (object-space units): Cycles' rays without a cage
    object.  ``smooth_everywhere`` (Cage on, no cage object) uses vertex normals on flat faces too."""
    triangle = np.asarray(triangle, dtype=np.int64)
    barycentric = np.asarray(barycentric, dtype=np.float64)
    if not (np.isfinite(extrusion) and extrusion >= 0.0):
        raise ValueError(f"extrusion must be finite and >= 0, got {extrusion!r}")
    point = mesh.points(triangle, barycentric)
    smooth = (np.full(len(triangle), True) if smooth_everywhere
              else mesh.polygon_smooth[mesh.triangle_polygons[triangle]])
    if mesh.corner_normals is not None and not smooth_everywhere:
        corner = mesh.corner_normals[mesh.triangle_loops[triangle]]
    else:
        corner = mesh.vertex_normals[mesh.triangle_vertices[triangle]]
    normal = _unit(np.einsum("qk,qkj->qj", barycentric, corner))
    # Where the smooth normals cancel (a fold a decimation left: zero vertex normals), and on flat
    # faces, the face's normal; where the face has none either, the triangle's.
    flat = ~smooth | ~np.any(normal != 0.0, axis=1)
    normal[flat] = mesh.polygon_normals[mesh.triangle_polygons[triangle[flat]]]
    none = ~np.any(normal != 0.0, axis=1)
    if none.any():
        corners = mesh.positions[mesh.triangle_vertices[triangle[none]]]
        normal[none] = _unit(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]))
    origins = mesh.to_world(point + extrusion * normal)
    # Directions map with the inverse transpose of the linear part (written for row vectors).
    directions = _unit(-normal @ normal_matrix(mesh.matrix_world[:3, :3]))
    return origins, directions


def cage_rays(target: CageMesh, cage: CageMesh, triangle, barycentric):
    """(origins, directions) in world space: from the cage's point with the same barycentrics on
    the same triangle toward the target's point (Cycles' rays with a cage object).  Raises
    ValueError if the two do not have the same triangles."""
    if cage.triangle_count != target.triangle_count:
        raise ValueError(f"the cage has {cage.triangle_count} triangles and the target {target.triangle_count}")
    triangle = np.asarray(triangle, dtype=np.int64)
    barycentric = np.asarray(barycentric, dtype=np.float64)
    on_target = target.to_world(target.points(triangle, barycentric))
    on_cage = cage.to_world(cage.points(triangle, barycentric))
    directions = on_target - on_cage
    # A cage point on the target itself gives no direction; fall back to the target's normal
    # (the ray then starts on the target and looks inward).
    degenerate = ~np.any(directions != 0.0, axis=1)
    if np.any(degenerate):
        _, inward = extrusion_rays(target, triangle[degenerate], barycentric[degenerate], 0.0)
        directions[degenerate] = inward
    return on_cage, _unit(directions)


@dataclass(frozen=True)
class SourceHits:
    """Where rays met the sources: per ray, the source (index into the list given, -1: a miss),
    its loop triangle and the barycentrics there, and the distance from the ray's start."""

    source: np.ndarray       # (R,) int64
    triangle: np.ndarray     # (R,) int64, -1 for a miss
    barycentric: np.ndarray  # (R, 3)
    distance: np.ndarray     # (R,)

    @property
    def hit(self) -> np.ndarray:
        return self.source >= 0

    @property
    def misses(self) -> int:
        return int(np.count_nonzero(~self.hit))


def source_soup(sources: list[SurfaceMesh]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, triangles, first triangle of each source): the sources' world-space loop
    triangles as one soup for ``core.Scene``, in the order given."""
    vertices, triangles, offsets = [], [], [0]
    base = 0
    for mesh in sources:
        vertices.append(mesh.positions)
        corners = mesh.triangle_vertices.copy()
        if mesh.triangle_usable is not None:  # no ray may hit them: collapsed, the core drops them
            corners[~mesh.triangle_usable, 1:] = corners[~mesh.triangle_usable, :1]
        triangles.append(corners + base)
        base += len(mesh.positions)
        offsets.append(offsets[-1] + mesh.triangle_count)
    if not vertices:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(1, np.int64)
    return np.concatenate(vertices), np.concatenate(triangles), np.asarray(offsets, np.int64)


def cast(scene, first_triangle: np.ndarray, origins, directions, max_ray_distance: float = 0.0,
         threads=None) -> SourceHits:
    """Cast the rays into ``scene`` (a ``core.Scene`` of :func:`source_soup`) and say which source
    triangle each one hit; ``max_ray_distance`` 0 is unlimited, as in Cycles.  A ray that has no
    direction or starts nowhere (a sample with no normal, on a degenerate face of the cage, at a
    non-finite corner) misses, as in Cycles."""
    if not (np.isfinite(max_ray_distance) and max_ray_distance >= 0.0):
        raise ValueError(f"max_ray_distance must be finite and >= 0, got {max_ray_distance!r}")
    origins = np.asarray(origins, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    valid = (np.all(np.isfinite(origins), axis=1) & np.all(np.isfinite(directions), axis=1)
             & np.any(directions != 0.0, axis=1))
    found = {"triangle": np.full(len(origins), -1, np.int64), "distance": np.zeros(len(origins)),
             "barycentric": np.zeros((len(origins), 3))}
    if valid.any():
        cast_ones = scene.closest_hits(origins[valid], directions[valid], max_distance=max_ray_distance or None,
                                       threads=threads)
        for key, values in cast_ones.items():
            found[key][valid] = values
    index = found["triangle"]
    hit = index >= 0
    source = np.full(len(index), -1, np.int64)
    triangle = np.full(len(index), -1, np.int64)
    owner = np.searchsorted(first_triangle, index[hit], side="right") - 1
    source[hit] = owner
    triangle[hit] = index[hit] - first_triangle[owner]
    return SourceHits(source, triangle, found["barycentric"], found["distance"])


def source_shade_points(sources: list[SurfaceMesh], hits: SourceHits, targets: np.ndarray,
                        builders=None) -> ShadePoints:
    """Shade points on the sources where the rays hit, in ray order, misses left out; ``targets``
    (R,) is where each ray's result goes (a pixel or a loop of the target).  ``builders``: the
    sources' ``ShadePointBuilder``s, made once for the many tiles of a bake (default: made here)."""
    keep = np.flatnonzero(hits.hit)
    count = len(keep)
    targets = np.asarray(targets, dtype=np.int64)
    owners = hits.source[keep]
    if count and len(sources) > owners[0] >= 0 and np.all(owners == owners[0]):
        # Every hit on one source (a sculpt's, as a rule): its builder's points are the answer,
        # without copying each array into place.
        s = int(owners[0])
        builder = builders[s] if builders is not None else ShadePointBuilder(sources[s])
        triangle = hits.triangle[keep]
        points = builder.points(triangle, hits.barycentric[keep], targets[keep])
        return replace(points, triangle=triangle)
    out = ShadePoints(position=np.empty((count, 3)), normal=np.empty((count, 3)),
                      surface_position=np.empty((count, 3)), geometric_normal=np.empty((count, 3)),
                      triangle=hits.triangle[keep].copy(), barycentric=np.empty((count, 3)),
                      target=targets[keep].copy())
    for s, mesh in enumerate(sources):
        mine = np.flatnonzero(owners == s)
        if not len(mine):
            continue
        rays = keep[mine]
        builder = builders[s] if builders is not None else ShadePointBuilder(mesh)
        points = builder.points(hits.triangle[rays], hits.barycentric[rays], targets[rays])
        out.position[mine] = points.position
        out.normal[mine] = points.normal
        out.surface_position[mine] = points.surface_position
        out.geometric_normal[mine] = points.geometric_normal
        out.barycentric[mine] = points.barycentric
    return out


def cycles_source_footprint(sources: list[SurfaceMesh], hits: SourceHits, directions: np.ndarray,
                            target: SurfaceMesh, centre, samples_per_axis: int, uv_origin=(0.0, 0.0)):
    """Cycles' multi-sample texel footprint in a selected-to-active bake: the jitter box lies on the
    source triangle that the texel's ray hit.

    Cycles (``cast_ray_highpoly``) carries the texel's position differentials from the target
    triangle onto the hit triangle's plane, along the ray, and then jitters within +-1/4 texel
    there, redrawing jitters that leave the hit triangle (``addon.texels.cycles_jitter``).  With
    ``centre`` the one-sample texels (``TexelSamples``), ``hits`` their rays' hits and
    ``directions`` the rays, returns (the texels' samples with Cycles' weights, misses left out;
    the SourceHits of every jittered sample, aligned with them).
    """
    from .texels import TexelSamples, cycles_jitter

    keep = np.flatnonzero(hits.hit)
    # World-space change of the target's surface point per texel step in x and y.
    tri = centre.triangle[keep]
    corners = target.positions[target.triangle_vertices[tri]]
    q = (target.loop_uvs[target.triangle_loops[tri]] - np.asarray(uv_origin, dtype=np.float64)) \
        * (centre.width, centre.height)
    e_uv = np.stack([q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]], axis=2)            # (K, 2, 2) columns
    e_3d = np.stack([corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]], axis=2)  # (K, 3, 2)
    d_position = np.einsum("kij,kjl->kil", e_3d, inverse_2x2(e_uv))            # (K, 3, 2): d/dx, d/dy
    # Onto the hit triangle's plane along the ray (orthogonally where the ray grazes it).
    source_corners = np.empty((len(keep), 3, 3))
    for s, mesh in enumerate(sources):
        mine = hits.source[keep] == s
        source_corners[mine] = np.take(mesh.positions, np.take(mesh.triangle_vertices, hits.triangle[keep][mine],
                                                               axis=0), axis=0)   # as indexing, faster
    e1, e2 = source_corners[:, 1] - source_corners[:, 0], source_corners[:, 2] - source_corners[:, 0]
    normal = _unit(np.cross(e1, e2))
    ray = directions[keep]
    facing = np.einsum("kj,kj->k", ray, normal)
    along = np.where(np.abs(facing) > 1e-6, 1.0, 0.0)
    along = np.where(along > 0, 1.0 / np.where(along > 0, facing, 1.0), 0.0)
    gradient = np.empty((len(keep), 3, 2))
    g11, g12, g22 = (np.einsum("kj,kj->k", a, b) for a, b in ((e1, e1), (e1, e2), (e2, e2)))
    det = g11 * g22 - g12 * g12
    for axis in range(2):
        step = d_position[:, :, axis]
        height = np.einsum("kj,kj->k", step, normal)
        grazing = along == 0.0
        moved = step - (along * height)[:, None] * ray
        moved[grazing] = step[grazing] - height[grazing, None] * normal[grazing]
        r1, r2 = np.einsum("kj,kj->k", moved, e1), np.einsum("kj,kj->k", moved, e2)
        b1 = np.divide(g22 * r1 - g12 * r2, det, out=np.zeros_like(det), where=det != 0)
        b2 = np.divide(g11 * r2 - g12 * r1, det, out=np.zeros_like(det), where=det != 0)
        gradient[:, 0, axis], gradient[:, 1, axis], gradient[:, 2, axis] = -(b1 + b2), b1, b2
    index, barycentric, weight, slot = cycles_jitter(hits.barycentric[keep], gradient, samples_per_axis)
    rays = keep[index]
    samples = TexelSamples(width=centre.width, height=centre.height, samples_per_axis=int(samples_per_axis),
                           pixel=centre.pixel[rays], triangle=centre.triangle[rays],
                           barycentric=centre.barycentric[rays], coverage=centre.coverage_of(centre.pixel[keep]),
                           overlapping_samples=centre.overlapping_samples, weight=weight, slot=slot,
                           window=centre.window)
    jittered = SourceHits(hits.source[rays], hits.triangle[rays], barycentric, hits.distance[rays])
    return samples, jittered
