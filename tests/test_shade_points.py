"""Shade points, texel rasterisation, margins and write-back (addon/shade_points.py, texels.py,
vertex_samples.py).

Every expected value is computed independently: hand-derived counts and barycentrics, a
brute-force point-in-triangle scan in exact rational arithmetic, or a real Cycles bake through the
pip ``bpy`` module (the reference for Blender's conventions; those tests skip without ``bpy``).
"""
from __future__ import annotations

import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from addon.core import Scene  # noqa: E402
from addon.shade_points import (  # noqa: E402
    SurfaceMesh, cycles_normal_domain, cycles_shading_normals, face_normals, nudge_distance)
from addon.texels import (  # noqa: E402
    CYCLES_SAMPLE_POSITION, TEXEL_CENTRE, extend_margin, rasterize_uv, texel_image, texel_shade_points, to_rgba,
    to_top_down)
from addon.vertex_samples import (  # noqa: E402
    corner_shade_points, corner_triangles, corners_to_vertices, loop_vertices, samples_to_corners)


# --------------------------------------------------------------------------- independent references

def exact_inside(p, a, b, c) -> bool:
    """Point p inside triangle abc after an infinitesimal displacement along (1, 2), then (1, 0):
    the tie rule the rasteriser documents, evaluated exactly with rationals."""
    p, a, b, c = ([Fraction(float(v)) for v in point] for point in (p, a, b, c))

    def cross(o, d, q):
        return (d[0] - o[0]) * (q[1] - o[1]) - (d[1] - o[1]) * (q[0] - o[0])

    area = cross(a, b, c)
    if area == 0:
        return False
    for o, d in ((a, b), (b, c), (c, a)):
        value = cross(o, d, p) * (1 if area > 0 else -1)
        if value == 0:
            grad = (-(d[1] - o[1]), d[0] - o[0])  # gradient of cross(o, d, .)
            grad = [g * (1 if area > 0 else -1) for g in grad]
            value = grad[0] + 2 * grad[1]
            if value == 0:
                value = grad[0]
        if value <= 0:
            return False
    return True


def exact_barycentric(p, a, b, c):
    p, a, b, c = ([Fraction(float(v)) for v in point] for point in (p, a, b, c))
    det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])
    l1 = ((p[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (p[1] - a[1])) / det
    l2 = ((b[0] - a[0]) * (p[1] - a[1]) - (p[0] - a[0]) * (b[1] - a[1])) / det
    return [float(1 - l1 - l2), float(l1), float(l2)]


def brute_force_raster(triangle_uvs, width, height, n=1, offset=(0.5, 0.5)):
    """{(pixel, sub-sample): [covering triangles]} by testing every sample against every triangle
    whose bounding box (padded) holds it.  Sample positions in pixel units:
    (i + offset + (a + 0.5)/n - 0.5)."""
    result = {}
    scaled = np.asarray(triangle_uvs, dtype=np.float64) * (width, height)
    box_lo, box_hi = scaled.min(axis=1) - 1e-6, scaled.max(axis=1) + 1e-6
    for j in range(height):
        for i in range(width):
            for b in range(n):
                for a in range(n):
                    x = i + offset[0] + (a + 0.5) / n - 0.5
                    y = j + offset[1] + (b + 0.5) / n - 0.5
                    near = np.flatnonzero(np.all((box_lo <= (x, y)) & ((x, y) <= box_hi), axis=1))
                    hits = [int(t) for t in near if exact_inside((x, y), *scaled[t])]
                    if hits:
                        result[(j * width + i, b * n + a)] = (hits, (x, y))
    return result


def orient3d_exact(a, b, c, p) -> Fraction:
    """Exact sign carrier of (b - a) x (c - a) . (p - a), with the float64 inputs as rationals."""
    a, b, c, p = ([Fraction(float(v)) for v in point] for point in (a, b, c, p))
    u = [b[k] - a[k] for k in range(3)]
    v = [c[k] - a[k] for k in range(3)]
    w = [p[k] - a[k] for k in range(3)]
    n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    return n[0] * w[0] + n[1] * w[1] + n[2] * w[2]


def quad_grid_uvs(cells: int, lo=0.0, hi=1.0):
    """(2 cells^2, 3, 2) UV triangles of a cells x cells grid over [lo, hi]^2, each square split
    along its diagonal."""
    g = np.linspace(lo, hi, cells + 1)
    x0, y0 = np.meshgrid(g[:-1], g[:-1])
    x1, y1 = np.meshgrid(g[1:], g[1:])
    a = np.stack([x0, y0], -1).reshape(-1, 2)
    b = np.stack([x1, y0], -1).reshape(-1, 2)
    c = np.stack([x1, y1], -1).reshape(-1, 2)
    d = np.stack([x0, y1], -1).reshape(-1, 2)
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def soup_mesh(triangle_positions, triangle_uvs=None, normals=None, mirrored=False):
    """A SurfaceMesh whose triangles share no vertices (loop k = vertex k)."""
    p = np.asarray(triangle_positions, dtype=np.float64).reshape(-1, 3)
    t = np.arange(len(p)).reshape(-1, 3)
    if normals is None:
        normals = np.repeat(face_normals(p.reshape(-1, 3, 3), mirrored), 3, axis=0)
    uvs = None if triangle_uvs is None else np.asarray(triangle_uvs, dtype=np.float64).reshape(-1, 2)
    return SurfaceMesh(p, t, t, normals, uvs, mirrored=mirrored)


# --------------------------------------------------------------------------- rasterisation

@pytest.mark.parametrize("n", [1, 2])
def test_raster_matches_brute_force(n):
    rng = np.random.default_rng(7)
    uvs = rng.uniform(-0.2, 1.2, (9, 3, 2))
    uvs[3] = uvs[3][::-1]  # clockwise and counter-clockwise triangles
    uvs = np.concatenate([uvs, rng.uniform(0.3, 0.6, (3, 3, 2))])  # small ones, overlapping
    width, height = 13, 9
    samples = rasterize_uv(uvs, width, height, samples_per_axis=n, sample_position=TEXEL_CENTRE)
    reference = brute_force_raster(uvs, width, height, n)

    assert len(samples) == len(reference)
    overlaps = sum(len(hits) > 1 for hits, _ in reference.values())
    assert samples.overlapping_samples == overlaps > 0
    got = {}
    for pixel, tri, bary in zip(samples.pixel, samples.triangle, samples.barycentric):
        got.setdefault(int(pixel), []).append((int(tri), bary))
    for (pixel, _), (hits, (x, y)) in reference.items():
        assert hits[-1] in {t for t, _ in got[pixel]}  # the last (highest) triangle wins
        expected = exact_barycentric((x, y), *(uvs[hits[-1]] * (width, height)))
        assert any(np.allclose(b, expected, atol=1e-12) for t, b in got[pixel] if t == hits[-1])
    coverage = np.zeros(width * height)
    for pixel, _ in reference:
        coverage[pixel] += 1.0 / (n * n)
    np.testing.assert_allclose(samples.coverage.ravel(), coverage, atol=1e-7)


def test_slivers_and_flat_edges_match_brute_force():
    # Long thin triangles, edges flatter than one texel per row, and UVs far from the unit square
    # (seen through uv_origin), where the span estimate is least well conditioned.
    rng = np.random.default_rng(13)
    width, height = 20, 14
    start = rng.uniform(0, 1, (40, 2))
    direction = rng.normal(size=(40, 2))
    direction[::3, 1] *= 1e-3  # nearly horizontal
    direction[1::3, 0] *= 1e-3  # nearly vertical
    sliver = np.stack([start, start + direction, start + direction * 1.0001 + rng.normal(size=(40, 2)) * 0.002], 1)
    for origin in ((0.0, 0.0), (1000.0, -3.0)):
        samples = rasterize_uv(sliver + origin, width, height, uv_origin=origin)
        reference = brute_force_raster(sliver, width, height, offset=CYCLES_SAMPLE_POSITION)
        got = sorted(zip(samples.pixel.tolist(), samples.triangle.tolist()))
        assert got == sorted((pixel, hits[-1]) for (pixel, _), (hits, _) in reference.items())


def test_jittered_layout_is_watertight():
    # A jittered (fold-free) grid of triangles with arbitrary float coordinates tiles the unit
    # square: every texel centre is covered exactly once.
    rng = np.random.default_rng(17)
    cells, size = 48, 256
    g = np.linspace(0, 1, cells + 1)
    u, v = np.meshgrid(g, g)
    jitter = rng.uniform(-0.2, 0.2, (2,) + u.shape) / cells
    jitter[:, [0, -1], :] = 0
    jitter[:, :, [0, -1]] = 0
    points = np.stack([u + jitter[0], v + jitter[1]], -1)
    a, b, c, d = points[:-1, :-1], points[:-1, 1:], points[1:, 1:], points[1:, :-1]
    flip = rng.uniform(size=a.shape[:2]) < 0.5  # both diagonals, both windings
    t1 = np.where(flip[..., None, None], np.stack([a, b, c], -2), np.stack([a, d, b], -2))
    t2 = np.where(flip[..., None, None], np.stack([a, c, d], -2), np.stack([b, c, d], -2))
    uvs = np.concatenate([t1.reshape(-1, 3, 2), t2.reshape(-1, 3, 2)[::-1]])
    samples = rasterize_uv(uvs, size, size)
    assert samples.overlapping_samples == 0
    assert len(samples) == size * size
    np.testing.assert_array_equal(np.sort(samples.pixel), np.arange(size * size))
    assert len(rasterize_uv(np.zeros((0, 3, 2)), 4, 4)) == 0


def test_shared_edges_and_vertices_cover_once():
    # Grid vertices on texel centres: every diagonal and every grid line runs through centres and
    # every grid vertex is a centre, the worst case for ties.
    width = height = 16
    uvs = quad_grid_uvs(5, 0.5 / width, 15.5 / width)
    samples = rasterize_uv(uvs, width, height, sample_position=TEXEL_CENTRE)
    assert samples.overlapping_samples == 0
    counts = np.bincount(samples.pixel, minlength=width * height).reshape(height, width)
    assert counts.max() == 1
    # The hull [0.5, 15.5]^2 in texel units holds centres 0..15 on each axis; a centre on the
    # hull's boundary is covered iff the (1, 2) displacement moves it inside: rows/columns 0 are
    # in, row/column 15 are out (both coordinates grow).
    expected = np.zeros((height, width), dtype=int)
    expected[:15, :15] = 1
    np.testing.assert_array_equal(counts, expected)


def test_coverage_counts_equal_texel_area():
    width, height = 32, 16
    # Pixel-aligned rectangle [3, 11) x [2, 7) texels as two triangles: 8 * 5 texels.
    u0, u1, v0, v1 = 3 / width, 11 / width, 2 / height, 7 / height
    rect = np.array([[[u0, v0], [u1, v0], [u1, v1]], [[u0, v0], [u1, v1], [u0, v1]]])
    assert len(rasterize_uv(rect, width, height, sample_position=TEXEL_CENTRE)) == 8 * 5
    # One pixel-aligned k x k square's halves: the diagonal through k centres goes to the half the
    # (1, 2) displacement enters (the upper-left one), so k(k-1)/2 and k(k+1)/2.
    k = 8
    lower = np.array([[[0, 0], [k / width, 0], [k / width, k / height]]])
    upper = np.array([[[0, 0], [k / width, k / height], [0, k / height]]])
    assert len(rasterize_uv(lower, width, height, sample_position=TEXEL_CENTRE)) == k * (k - 1) // 2
    assert len(rasterize_uv(upper, width, height, sample_position=TEXEL_CENTRE)) == k * (k + 1) // 2
    # Half a texel column: u in [0, 0.5/W] puts the centre on the right edge (out); 2x2 sampling
    # covers the left half of each texel in the column.
    column = np.array([[[0, 0], [0.5 / width, 0], [0.5 / width, 1]], [[0, 0], [0.5 / width, 1], [0, 1]]])
    assert len(rasterize_uv(column, width, height, sample_position=TEXEL_CENTRE)) == 0
    half = rasterize_uv(column, width, height, samples_per_axis=2, sample_position=TEXEL_CENTRE)
    expected = np.zeros((height, width), np.float32)
    expected[:, 0] = 0.5
    np.testing.assert_array_equal(half.coverage, expected)


def test_supersample_positions_are_stratified():
    width, height, n = 4, 2, 3
    uvs = np.array([[[-1, -1], [3, -1], [-1, 3]]], float)  # covers the whole image
    samples = rasterize_uv(uvs, width, height, samples_per_axis=n, sample_position=TEXEL_CENTRE)
    assert len(samples) == width * height * n * n
    uv = np.einsum("si,ij->sj", samples.barycentric, uvs[0]) * (width, height)
    i, j = samples.pixel % width, samples.pixel // width
    sub = np.round((uv - np.stack([i, j], 1)) * n - 0.5).astype(int)
    np.testing.assert_allclose(uv, np.stack([i, j], 1) + (sub + 0.5) / n, atol=1e-12)
    # every (texel, a, b) exactly once
    keys = set(zip(samples.pixel.tolist(), sub[:, 0].tolist(), sub[:, 1].tolist()))
    assert len(keys) == width * height * n * n


def test_triangle_subset_and_udim_tile():
    uvs = quad_grid_uvs(2)
    width = height = 8
    full = rasterize_uv(uvs, width, height)
    subset = rasterize_uv(uvs, width, height, triangles=[5, 1])
    assert set(np.unique(subset.triangle)) == {1, 5}
    keep = np.isin(full.triangle, [1, 5])
    np.testing.assert_array_equal(np.sort(subset.pixel), np.sort(full.pixel[keep]))
    # UDIM tile 1012 (k = 1, l = 1) holds UVs in [1, 2]^2
    tile = rasterize_uv(uvs + 1.0, width, height, uv_origin=(1, 1))
    np.testing.assert_array_equal(tile.pixel, full.pixel)
    assert len(rasterize_uv(uvs + 1.0, width, height)) == 0


def test_rasterize_rejects_bad_input():
    with pytest.raises(ValueError, match="triangle_uvs"):
        rasterize_uv(np.zeros((2, 3)), 4, 4)
    with pytest.raises(ValueError, match="NaN"):
        rasterize_uv(np.full((1, 3, 2), np.nan), 4, 4)
    with pytest.raises(ValueError, match="width"):
        rasterize_uv(np.zeros((1, 3, 2)), 0, 4)
    with pytest.raises(ValueError, match="triangles"):
        rasterize_uv(np.zeros((1, 3, 2)), 4, 4, triangles=[3])


# --------------------------------------------------------------------------- shade points

def test_texel_points_hand_computed():
    # Triangle in UV (0,0), (1,0), (0,1) on a 4x4 image; world triangle (0,0,0), (2,0,0), (0,0,4)
    # facing -y; smooth corner normals that differ.
    positions = np.array([[0, 0, 0], [2, 0, 0], [0, 0, 4]], float)
    normals = np.array([[0, -1, 0], [1, -1, 0], [0, -1, 1]], float)
    mesh = SurfaceMesh(positions, [[0, 1, 2]], [[0, 1, 2]], normals, [[0, 0], [1, 0], [0, 1]])
    points, _ = texel_shade_points(mesh, 4, 4, sample_position=TEXEL_CENTRE)
    # centres (i + .5)/4 with u + v < 1, or == 1 and left out by the tie rule: 6 texels
    assert sorted(points.target.tolist()) == [0, 1, 2, 4, 5, 8]
    row = points.target.tolist().index(5)  # texel (1, 1): uv (0.375, 0.375)
    np.testing.assert_allclose(points.barycentric[row], [0.25, 0.375, 0.375], atol=1e-5)
    np.testing.assert_allclose(points.surface_position[row], [0.75, 0, 1.5], atol=2e-5)
    blend = 0.25 * normals[0] + 0.375 * normals[1] / np.sqrt(2) + 0.375 * normals[2] / np.sqrt(2)
    np.testing.assert_allclose(points.normal[row], blend / np.linalg.norm(blend), atol=1e-5)
    np.testing.assert_allclose(points.geometric_normal, np.tile([0, -1, 0], (6, 1)))
    # on the surface: the core, not the add-on, takes the point off it (native/src/surface_point.h)
    np.testing.assert_array_equal(points.position, points.surface_position)
    np.testing.assert_array_equal(points.position[:, 1], 0.0)
    np.testing.assert_array_equal(points.triangle, 0)


SCENES = [  # (scale, translation)
    (1.0, 0.0), (1e-3, 0.0), (1e4, 0.0), (1.0, 1e4), (1e-3, 1e4)]


@pytest.mark.parametrize("scale, translation", SCENES)
def test_points_lie_on_their_own_face_only(scale, translation):
    """Texel and corner points on vertices, edges and interiors stay on their triangle's plane
    (to rounding) and are nudged inside it far enough that the core finds them on that face alone
    (its statistic moved_off_face = 1: moved off one face, not touching two surfaces)."""
    rng = np.random.default_rng(3)
    base = rng.normal(size=(6, 3, 3))
    tris = base * scale + translation * np.array([1.0, -0.7, 0.4])
    # bake points on vertices, edge midpoints and interiors, via the UV layout so that the real
    # path is taken: the UV triangle covers the texel centres at its vertices/edges exactly
    width = 8
    # vertices on texel centres, the legs through centres (covered by the tie rule)
    uv = np.array([[0.5, 0.5], [6.5, 0.5], [0.5, 6.5]]) / width
    delta = nudge_distance(tris)
    longest = np.max(np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=2), axis=1)
    assert np.all(delta > 0)
    assert np.all(delta < 1e-5 * longest)  # far below anything visible

    for t in range(len(tris)):
        mesh = soup_mesh(tris[t][None], uv[None])
        points, _ = texel_shade_points(mesh, width, width, sample_position=TEXEL_CENTRE)
        i, j = points.target % width, points.target // width
        assert np.any((i == 0) & (j == 0)) and np.any((i == 3) & (j == 0))  # a vertex, an edge point
        corners = corner_shade_points(mesh)
        relative = corner_shade_points(mesh, nudge="relative")
        every = np.concatenate([points.position, corners.position, relative.position])
        normal = face_normals(tris[t][None])[0]
        area2 = float(np.linalg.norm(np.cross(tris[t][1] - tris[t][0], tris[t][2] - tris[t][0])))
        for p in every:  # distance from the plane: rounding of the coordinates only
            assert abs(float(orient3d_exact(*tris[t], p))) / area2 <= 8 * 2.0**-52 * np.abs(tris[t]).max()
        stats = Scene(tris[t], [[0, 1, 2]]).integrate(every, np.tile(normal, (len(every), 1)), resolution=8,
                                                    return_stats=True)["stats"]
        np.testing.assert_array_equal(stats["moved_off_face"], 1)
        # the nudges toward the centroid keep points inside: barycentrics strictly positive
        for b in (points.barycentric, corners.barycentric, relative.barycentric):
            assert np.all(b > 0)
        # the relative nudge stays within 4 offsets of the vertex at any scale
        gap = np.linalg.norm(relative.surface_position - tris[t], axis=1)
        assert np.all(gap <= 4 * delta[t] * (1 + 1e-3))  # rounding near 1e4 is ~1e-12


def test_offset_at_box_edges_and_concave_creases():
    # Top face of a unit box (z = 1) and its +x side face (x = 1), sharing the edge x = 1, z = 1;
    # and a floor (z = 0) with a wall (x = 1) facing -x, a 90-degree concave crease.  Texel centres
    # land exactly on the shared edges and corners.
    top = np.array([[0, 0, 1], [1, 0, 1], [1, 1, 1]], float)
    side = np.array([[1, 0, 1], [1, 0, 0], [1, 1, 0]], float)  # normal +x
    floor = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float)
    wall = np.array([[1, 0, 0], [1, 0, 1], [1, 1, 1]], float)  # normal -x
    assert face_normals(side[None])[0] @ [1, 0, 0] > 0 and face_normals(wall[None])[0] @ [-1, 0, 0] > 0
    # UV corners on texel centres; world x = 1 maps to the left leg u = 0.5 / 4, whose centres
    # (i = 0, j = 0..2) the tie rule covers
    uv = np.array([[3.5, 0.5], [0.5, 0.5], [0.5, 3.5]]) / 4
    for face, neighbour, expected in ((top, side, -1), (floor, wall, +1)):
        mesh = soup_mesh(face[None], uv[None])
        points, _ = texel_shade_points(mesh, 4, 4, sample_position=TEXEL_CENTRE)
        on_edge = points.surface_position[:, 0] > 1 - 1e-3
        assert on_edge.sum() == 3
        for p in np.concatenate([points.position, corner_shade_points(mesh).position]):
            # interior points of the top face are behind the side face; of the floor, in front of
            # the wall; points on the shared edge must agree, strictly
            assert np.sign(float(orient3d_exact(*neighbour, p))) == expected


def test_mirrored_object_keeps_normals_consistent():
    # A quad in object space facing +z, under a matrix with negative determinant.
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    tri_v = np.array([[0, 1, 2], [0, 2, 3]])
    normals = np.tile([0.0, 0.0, 1.0], (6, 1))
    matrix = np.diag([2.0, -3.0, 0.5, 1.0])
    matrix[:3, 3] = [5, 6, 7]
    mesh = SurfaceMesh.from_object_space(positions, tri_v, np.arange(6).reshape(2, 3), normals, matrix,
                                         loop_uvs=positions[[0, 1, 2, 0, 2, 3], :2])
    assert mesh.mirrored
    np.testing.assert_allclose(mesh.positions, positions * [2, -3, 0.5] + [5, 6, 7])
    np.testing.assert_allclose(mesh.loop_normals / np.linalg.norm(mesh.loop_normals, axis=1)[:, None],
                               np.tile([0, 0, 1.0], (6, 1)))
    points, _ = texel_shade_points(mesh, 4, 4)
    assert len(points) == 16
    np.testing.assert_allclose(points.geometric_normal, np.tile([0, 0, 1.0], (16, 1)))
    np.testing.assert_allclose(points.position[:, 2], 7.0, rtol=0, atol=1e-14)  # on the surface


def test_surface_mesh_validation_names_arguments():
    p = np.zeros((3, 3))
    with pytest.raises(ValueError, match="triangle_vertices"):
        SurfaceMesh(p, [[0, 1, 3]], [[0, 1, 2]], np.ones((3, 3)))
    with pytest.raises(ValueError, match="loop_normals"):
        SurfaceMesh(p, [[0, 1, 2]], [[0, 1, 2]], np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="loop_uvs"):
        SurfaceMesh(p, [[0, 1, 2]], [[0, 1, 2]], np.ones((3, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="triangle_loops"):
        SurfaceMesh(p, [[0, 1, 2]], [[0.0, 1, 2]], np.ones((3, 3)))


# --------------------------------------------------------------------------- corners and vertices

def test_corner_samples_and_vertex_averages():
    # Two quads sharing an edge, triangulated as Blender does (fan from the first corner).
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [5, 5, 5]], float)
    loops_v = np.array([0, 1, 2, 3, 1, 4, 5, 2])  # quad A loops 0..3, quad B loops 4..7; vertex 6 loose
    tri_l = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    mesh = SurfaceMesh(positions, loops_v[tri_l], tri_l, np.tile([0, 0, 1.0], (8, 1)))
    loops, tri, slot = corner_triangles(mesh)
    np.testing.assert_array_equal(loops, np.arange(8))
    np.testing.assert_array_equal(tri, [0, 0, 0, 1, 2, 2, 2, 3])  # first triangle using the loop
    np.testing.assert_array_equal(slot, [0, 1, 2, 2, 0, 1, 2, 2])
    np.testing.assert_array_equal(loop_vertices(mesh), loops_v)

    points = corner_shade_points(mesh)
    np.testing.assert_array_equal(points.target, np.arange(8))
    # each sample within the Cycles nudge (1e-4 here, |P| <= 2) of its vertex, inside its triangle
    gap = np.linalg.norm(points.surface_position - positions[loops_v], axis=1)
    assert np.all(gap > 0) and np.all(gap <= 2.5e-4)
    assert np.all(points.barycentric >= 1e-5 - 1e-15)

    values = np.arange(8, dtype=float)[:, None] * [1.0, 10.0]
    corners, present = samples_to_corners(values, points, 8)
    assert present.all()
    means, counts = corners_to_vertices(corners, loops_v, 7)
    np.testing.assert_array_equal(counts, [1, 2, 2, 1, 1, 1, 0])
    expected = np.array([0, (1 + 4) / 2, (2 + 7) / 2, 3, 5, 6, 0])
    np.testing.assert_allclose(means, np.stack([expected, 10 * expected], 1))


# --------------------------------------------------------------------------- margin and write-back

def extend_reference(image, mask, passes):
    """Plain-Python transcription of the documented EXTEND rule."""
    h, w, c = image.shape
    img, m = image.astype(float).copy(), mask.copy()
    for _ in range(passes):
        new_img, new_m = img.copy(), m.copy()
        for y in range(h):
            for x in range(w):
                if m[y, x]:
                    continue
                if not any(0 <= y + dy < h and 0 <= x + dx < w and m[y + dy, x + dx]
                           for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))):
                    continue
                acc, wsum = np.zeros(c), 0.0
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        if (dx or dy) and 0 <= y + dy < h and 0 <= x + dx < w and m[y + dy, x + dx]:
                            weight = 1.0 if dx and dy else 2.0
                            acc += weight * img[y + dy, x + dx]
                            wsum += weight
                new_img[y, x], new_m[y, x] = acc / wsum, True
        img, m = new_img, new_m
    return img, m


def test_extend_margin_matches_reference():
    rng = np.random.default_rng(5)
    image = rng.uniform(size=(11, 14, 3))
    mask = rng.uniform(size=(11, 14)) < 0.12
    for passes in (0, 1, 3, 20):
        got, got_mask = extend_margin(image, mask, passes)
        want, want_mask = extend_reference(image, mask, passes)
        np.testing.assert_array_equal(got_mask, want_mask)
        np.testing.assert_allclose(got[want_mask], want[want_mask], rtol=1e-12)


def test_texel_image_averages_samples_and_fills():
    uvs = np.array([[[0.1, 0.1], [0.9, 0.1], [0.1, 0.9]]])
    samples = rasterize_uv(uvs, 8, 8, samples_per_axis=2)
    u = np.einsum("si,ij->sj", samples.barycentric, uvs[0])
    image, coverage = texel_image(u, samples, margin=1, fill=-1.0)
    assert image.shape == (8, 8, 2) and image.dtype == np.float32
    for pixel in np.unique(samples.pixel):
        j, i = divmod(int(pixel), 8)
        np.testing.assert_allclose(image[j, i], u[samples.pixel == pixel].mean(axis=0), rtol=1e-6)
    mask = samples.mask
    _, filled = extend_margin(np.zeros((8, 8, 1)), mask, 1)
    assert np.all(image[~filled] == -1.0) and np.all(image[filled & ~mask] > -1.0)
    np.testing.assert_array_equal(coverage, samples.coverage)
    rgba = to_rgba(image[..., :1])
    assert rgba.shape == (8, 8, 4) and np.all(rgba[..., 3] == 1) and np.all(rgba[..., 1] == rgba[..., 0])


# --------------------------------------------------------------------------- Cycles as the reference

@pytest.fixture
def blender():
    bpy = pytest.importorskip("bpy")
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.render.bake.margin = 0
    yield bpy
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def make_object(bpy, verts, faces, uvs=None, smooth=False):
    me = bpy.data.meshes.new("mesh")
    me.from_pydata([tuple(map(float, v)) for v in verts], [], faces)
    if uvs is not None:
        layer = me.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", np.asarray(uvs, np.float32).ravel())
    me.polygons.foreach_set("use_smooth", [smooth] * len(me.polygons))
    me.update()
    ob = bpy.data.objects.new("object", me)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    return ob


def read_surface_mesh(bpy, ob) -> SurfaceMesh:
    """What the bpy layer does: foreach_get the evaluated mesh, choose the normals Cycles shades
    with, then go to world space."""
    from addon.blender.export import terminator_offset  # needs bpy, as this helper does

    bpy.context.view_layer.update()
    me = ob.data
    me.calc_loop_triangles()
    n_v, n_l, n_t = len(me.vertices), len(me.loops), len(me.loop_triangles)

    def read(collection, name, count, dtype):
        out = np.empty(count, dtype)
        collection.foreach_get(name, out)
        return out

    co = read(me.vertices, "co", 3 * n_v, np.float32).reshape(-1, 3)
    tri_v = read(me.loop_triangles, "vertices", 3 * n_t, np.int32).reshape(-1, 3)
    tri_l = read(me.loop_triangles, "loops", 3 * n_t, np.int32).reshape(-1, 3)
    tri_p = read(me.loop_triangles, "polygon_index", n_t, np.int32)
    loop_v = read(me.loops, "vertex_index", n_l, np.int32)
    vertex_normals = read(me.vertex_normals, "vector", 3 * n_v, np.float32).reshape(-1, 3)
    corner_normals = read(me.corner_normals, "vector", 3 * n_l, np.float32).reshape(-1, 3)
    sharp_faces = ~read(me.polygons, "use_smooth", len(me.polygons), bool)
    sharp_edges = read(me.edges, "use_edge_sharp", len(me.edges), bool)
    custom = me.attributes.get("custom_normal")
    domain = cycles_normal_domain(custom.domain if custom is not None else None, sharp_faces, sharp_edges)
    loop_normals, flat = cycles_shading_normals(domain, loop_v, vertex_normals, corner_normals, tri_p, sharp_faces)
    uvs = None
    if me.uv_layers:
        uvs = read(me.uv_layers.active.data, "uv", 2 * n_l, np.float32).reshape(-1, 2)
    return SurfaceMesh.from_object_space(co, tri_v, tri_l, loop_normals, np.array(ob.matrix_world),
                                         loop_uvs=uvs, triangle_polygons=tri_p, triangle_flat=flat,
                                         terminator_offset=terminator_offset(ob))


def bake_to_image(bpy, ob, width, height, pass_type, shader=None, **kwargs):
    img = bpy.data.images.new("bake", width, height, float_buffer=True, alpha=True)
    img.colorspace_settings.name = "Non-Color"
    mat = bpy.data.materials.new("material")
    if mat.node_tree is None:  # Blender before 5.0
        mat.use_nodes = True
    nodes = mat.node_tree.nodes
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = img
    nodes.active = tex
    if shader is not None:
        shader(mat.node_tree)
    ob.data.materials.clear()
    ob.data.materials.append(mat)
    bpy.ops.object.bake(type=pass_type, **kwargs)
    pixels = np.empty(width * height * 4, np.float32)
    img.pixels.foreach_get(pixels)
    return pixels.reshape(height, width, 4)


def emit_uv(tree):
    emission = tree.nodes.new("ShaderNodeEmission")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coords.outputs["UV"], emission.inputs["Color"])
    tree.links.new(emission.outputs[0], tree.nodes["Material Output"].inputs["Surface"])


def test_cycles_texel_sample_position(blender):
    # A plane whose UVs span the image, emitting its UV: each texel shows where Cycles sampled it.
    width, height = 8, 4
    ob = make_object(blender, [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], [(0, 1, 2, 3)],
                     uvs=[(0, 0), (1, 0), (1, 1), (0, 1)])
    pixels = bake_to_image(blender, ob, width, height, "EMIT", shader=emit_uv)
    i, j = np.meshgrid(np.arange(width), np.arange(height))  # row 0 = first row of the buffer
    np.testing.assert_allclose(pixels[..., 0], (i + CYCLES_SAMPLE_POSITION[0]) / width, atol=1e-6)
    np.testing.assert_allclose(pixels[..., 1], (j + CYCLES_SAMPLE_POSITION[1]) / height, atol=1e-6)
    # and our shade points, sampled where Cycles samples, sit where Cycles' POSITION pass says
    position = bake_to_image(blender, ob, width, height, "POSITION")
    points, samples = texel_shade_points(read_surface_mesh(blender, ob), width, height,
                                         sample_position=CYCLES_SAMPLE_POSITION)
    image, _ = texel_image(points.surface_position, samples)
    np.testing.assert_allclose(image, position[..., :3], atol=1e-5)


def test_cycles_coverage_and_overlap_rule(blender):
    # Separate triangles at heights z = k + 1 with random, overlapping UVs; Cycles' POSITION bake
    # tells which texels it covered and which triangle won.
    rng = np.random.default_rng(11)
    width, height, count = 40, 24, 24
    uvs = rng.uniform(-0.1, 1.1, (count, 3, 2))
    verts = [(u, v, k + 1.0) for k in range(count) for u, v in uvs[k]]
    ob = make_object(blender, verts, [(3 * k, 3 * k + 1, 3 * k + 2) for k in range(count)], uvs=uvs.reshape(-1, 2))
    position = bake_to_image(blender, ob, width, height, "POSITION")
    cycles_winner = np.where(position[..., 2] > 0.5, np.round(position[..., 2]) - 1, -1).astype(int)

    mesh = read_surface_mesh(blender, ob)
    exact = rasterize_uv(mesh.triangle_uvs(), width, height)  # the default is Cycles' position
    winner = np.full(width * height, -1)
    winner[exact.pixel] = exact.triangle
    np.testing.assert_array_equal(winner.reshape(height, width), cycles_winner)
    assert exact.overlapping_samples > 0

    # At true texel centres the coverage may differ only where an edge passes within the
    # (0.001, 0.002) texel shift of a centre.
    centred = rasterize_uv(mesh.triangle_uvs(), width, height, sample_position=TEXEL_CENTRE)
    differ = np.flatnonzero(np.bincount(centred.pixel, minlength=width * height)
                            != np.bincount(exact.pixel, minlength=width * height))
    for pixel in differ:
        j, i = divmod(int(pixel), width)
        centre = np.array([i + 0.5, j + 0.5])
        q = mesh.triangle_uvs() * (width, height)
        a, b = q, np.roll(q, -1, axis=1)
        d = b - a
        t = np.clip(np.einsum("tek,tek->te", centre - a, d) / np.einsum("tek,tek->te", d, d), 0, 1)
        distance = np.linalg.norm(a + t[..., None] * d - centre, axis=2).min()
        assert distance < 0.003


@pytest.mark.parametrize("normals", ["mixed flat and smooth", "sharp edges", "custom", "all flat"])
def test_cycles_shading_normals(blender, normals):
    # A bent grid (non-planar quads): Cycles' object-space NORMAL bake against our normals.
    bpy = blender
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=4, y_subdivisions=4, size=2.0)
    ob = bpy.context.active_object
    me = ob.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.3 * co[:, 0] ** 2 - 0.2 * co[:, 1] + 0.25 * co[:, 0] * co[:, 1]
    me.vertices.foreach_set("co", co.ravel())
    me.polygons.foreach_set("use_smooth", [normals != "all flat"] * len(me.polygons))
    if normals in ("mixed flat and smooth", "sharp edges"):
        me.polygons[3].use_smooth = False
    if normals == "sharp edges":
        for edge in me.edges[:8]:
            edge.use_edge_sharp = True
    if normals == "custom":
        rng = np.random.default_rng(0)
        custom = np.tile([0.0, 0.0, 1.0], (len(me.loops), 1)) + rng.normal(scale=0.3, size=(len(me.loops), 3))
        me.normals_split_custom_set((custom / np.linalg.norm(custom, axis=1)[:, None]).tolist())
    me.update()
    width = height = 16
    baked = bake_to_image(bpy, ob, width, height, "NORMAL", normal_space="OBJECT")
    points, samples = texel_shade_points(read_surface_mesh(bpy, ob), width, height,
                                         sample_position=CYCLES_SAMPLE_POSITION)
    image, coverage = texel_image(points.normal, samples)
    assert np.all(coverage > 0)
    # normal_compress writes n / 2 + 0.5 + 1e-5
    np.testing.assert_allclose(image, (baked[..., :3] - 0.5 - 1e-5) * 2, atol=2e-5)


@pytest.mark.parametrize("domain", ["CORNER", "POINT"])
def test_cycles_vertex_color_samples(blender, domain):
    # Cycles' POSITION pass into a colour attribute gives the world position it sampled per corner
    # (and their per-vertex mean for the point domain).  The object sits far from the origin and
    # is scaled down, so a nudge computed in object space would be visibly wrong.
    bpy = blender
    verts = [(0, 0, 0), (2, 0, 0), (2, 1, 0.3), (0, 1, 0), (3, 0.5, 0.2), (2.5, 2, 0.5), (1, 2.2, 0.1)]
    ob = make_object(bpy, verts, [(0, 1, 2, 3), (1, 4, 5, 2), (3, 2, 5, 6)], smooth=True)
    ob.location = (300.0, -20.0, 4.0)
    ob.scale = (0.05, 0.05, 0.05)
    attribute = ob.data.color_attributes.new("baked", "FLOAT_COLOR", domain)
    ob.data.color_attributes.active_color = attribute
    ob.data.materials.append(bpy.data.materials.new("material"))
    bpy.ops.object.bake(type="POSITION", target="VERTEX_COLORS")
    baked = np.empty(4 * len(attribute.data), np.float32)
    attribute.data.foreach_get("color", baked)
    baked = baked.reshape(-1, 4)[:, :3]

    mesh = read_surface_mesh(bpy, ob)
    points = corner_shade_points(mesh)
    corners, present = samples_to_corners(points.surface_position, points, mesh.loop_count)
    assert present.all()
    if domain == "POINT":
        corners, _ = corners_to_vertices(corners, loop_vertices(mesh), len(mesh.positions))
    # float32 rounding of coordinates near 300 is 3e-5; the nudge itself is 0.03 here
    np.testing.assert_allclose(corners, baked, atol=1e-4)
    if domain == "CORNER":
        assert np.abs(mesh.positions[loop_vertices(mesh)] - baked).max() > 1e-2


def test_cycles_extend_margin(blender):
    width, height = 24, 16
    ob = make_object(blender, [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)],
                     uvs=[(0.2, 0.15), (0.8, 0.3), (0.35, 0.85)])
    blender.context.scene.render.bake.margin_type = "EXTEND"
    inside = bake_to_image(blender, ob, width, height, "EMIT", shader=emit_uv)
    samples = rasterize_uv(read_surface_mesh(blender, ob).triangle_uvs(), width, height,
                           sample_position=CYCLES_SAMPLE_POSITION)
    for margin in (1, 3):
        blender.context.scene.render.bake.margin = margin
        extended = bake_to_image(blender, ob, width, height, "EMIT", shader=emit_uv)
        ours, filled = extend_margin(inside[..., :3], samples.mask, margin)
        assert filled.sum() > samples.mask.sum()
        np.testing.assert_allclose(ours[filled], extended[..., :3][filled], atol=1e-6)
        assert np.all(extended[..., :3][~filled] == 0)


def test_file_orientation_matches_blender(blender, tmp_path):
    oiio = pytest.importorskip("OpenImageIO")
    bpy = blender
    width, height = 5, 3
    buffer = np.zeros((height, width, 4), np.float32)
    buffer[..., 0] = np.arange(height)[:, None] + 1.0  # R = buffer row + 1
    buffer[..., 1] = np.arange(width)[None, :] + 1.0  # G = column + 1
    buffer[..., 3] = 1.0
    img = bpy.data.images.new("orientation", width, height, float_buffer=True, alpha=True)
    img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(buffer.ravel())
    settings = bpy.context.scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_depth = "32"
    path = str(tmp_path / "blender.exr")
    img.save_render(path)
    reader = oiio.ImageInput.open(path)
    saved = reader.read_image("float")
    reader.close()
    np.testing.assert_array_equal(saved[..., :4], to_top_down(buffer))
    # and a file we write top-down loads back into Blender's buffer unchanged
    ours = str(tmp_path / "ours.exr")
    writer = oiio.ImageOutput.create(ours)
    writer.open(ours, oiio.ImageSpec(width, height, 4, "float"))
    writer.write_image(to_top_down(buffer))
    writer.close()
    loaded = bpy.data.images.load(ours)
    loaded.colorspace_settings.name = "Non-Color"
    back = np.empty(width * height * 4, np.float32)
    loaded.pixels.foreach_get(back)
    np.testing.assert_array_equal(back.reshape(height, width, 4), buffer)


@pytest.mark.parametrize("mirrored", [False, True])
def test_points_in_runs_on_one_triangle_are_the_points_made_one_by_one(mirrored):
    """A footprint's points come in runs on one triangle, whose corners and normals are computed once
    per run: every point must be the bits of the same point made on its own."""
    from addon.shade_points import ShadePointBuilder
    rng = np.random.default_rng(11)
    positions = rng.normal(size=(60, 3)) * [3.0, 1.0, 0.01]
    triangles = rng.integers(0, 60, (80, 3))
    triangles[5] = (1, 1, 2)                                   # no area: no normal
    normals = rng.normal(size=(240, 3))
    normals[7] = 0.0                                           # a zero corner normal
    flat = np.zeros(80, bool)
    flat[::9] = True
    matrix = np.diag([1.0, 1.0, -1.0 if mirrored else 1.0, 1.0])
    mesh = SurfaceMesh.from_object_space(positions, triangles, np.arange(240).reshape(80, 3), normals, matrix,
                                         triangle_flat=flat, terminator_offset=0.1)
    triangle = np.repeat(rng.permutation(80), rng.integers(1, 20, 80))
    barycentric = rng.dirichlet((1.0, 1.0, 1.0), len(triangle))
    barycentric[::13, 1:] = 0.0, 0.0
    barycentric[::13, 0] = 1.0                                 # on a vertex
    builder = ShadePointBuilder(mesh)
    for nudge in (True, False):
        together = builder.points(triangle, barycentric, np.arange(len(triangle)), interior_nudge=nudge)
        for i in range(0, len(triangle), 7):
            alone = builder.points(triangle[i:i + 1], barycentric[i:i + 1], [i], interior_nudge=nudge)
            for field in ("position", "normal", "surface_position", "geometric_normal", "barycentric"):
                assert getattr(alone, field).tobytes() == getattr(together, field)[i:i + 1].tobytes(), (field, i)


def test_udim_tiles_match_a_loop_over_each_triangles_tiles():
    """texels.udim_tiles against the rule applied triangle by triangle and tile by tile."""
    from addon.texels import UDIM_FIRST, udim_tiles
    rng = np.random.default_rng(5)
    uvs = rng.uniform(-0.5, 3.5, (400, 3, 2))
    uvs[:100] = rng.uniform(0.1, 0.9, (100, 1, 2)) + rng.uniform(-0.05, 0.05, (100, 3, 2))   # one tile each
    uvs[150:160, :, 0] = [1.0, 2.0, 1.5]      # exactly on borders: the tile beyond is not reached
    uvs[160, 0, 1] = np.nan
    subset = rng.permutation(400)[:300]
    for triangles in (None, subset):
        order = np.arange(400) if triangles is None else subset
        expected, outside = {}, 0
        for t in order:
            lo, hi = uvs[t].min(axis=0), uvs[t].max(axis=0)
            first = np.floor(lo)
            last = np.where(hi > lo, np.ceil(hi) - 1.0, first)
            if not (np.all(np.isfinite(uvs[t])) and first.min() >= 0 and last[0] < 10 and last[1] < 100):
                outside += 1
                continue
            for v in range(int(first[1]), int(last[1]) + 1):
                for u in range(int(first[0]), int(last[0]) + 1):
                    expected.setdefault(UDIM_FIRST + u + 10 * v, []).append(t)
        found, found_outside = udim_tiles(uvs, triangles)
        assert found_outside == outside and list(found) == sorted(expected)
        for tile, rows in found.items():
            assert rows.dtype == np.int64 and rows.tolist() == expected[tile]
    assert udim_tiles(uvs[:1] - 5.0) == ({}, 1)
