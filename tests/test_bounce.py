"""Bounced light (addon/bounce.py) against closed forms.

- **The white furnace**: inside a closed box whose every point receives the same direct light
  E0 (walls that emit uniformly), the light after N bounces is E0 (1 + a + ... + a^N) per colour
  channel of albedo a, at every point and for any discretisation of the cache.
- **A plate under the sky**: a square plate of albedo a under a uniform white world and a shade
  point above it, facing it: the plate's top receives E/pi = 1, so the point gets 1 - F
  directly (the sky around the plate) and a F bounced, F the point-to-polygon form factor
  (Lambert's formula, computed here).  This checks the quadrature, the side a ray hits and the
  cache's lookup, with the core's own direct light.
- The cache's node lookup maps every sub-triangle's centroid to its own node.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from addon import bounce, bounce_rays, bounce_refinement
from addon.core import Scene
from addon.surface_integration import SurfacePoints


def box(half=1.0):
    corners = np.array([[x, y, z] for x in (-half, half) for y in (-half, half) for z in (-half, half)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return corners, np.asarray(triangles, np.int64)


def points_at(positions, normals):
    positions, normals = np.asarray(positions, float), np.asarray(normals, float)
    return SurfacePoints(positions, normals, positions, normals)


def test_node_lookup_finds_each_sub_triangle():
    vertices = np.array([[0, 0, 0], [3, 0, 0], [0, 2, 0], [5, 5, 1], [6, 5, 1], [5, 6, 1.2]], float)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    cache = bounce.build_cache(vertices, triangles, None, nodes=60)
    assert cache.level[0] > cache.level[1] >= 1
    for t in range(2):
        n = int(cache.level[t])
        centroids = bounce.sub_triangle_barycentrics(n)
        found = cache.nodes_at(np.full(len(centroids), t), centroids)
        np.testing.assert_array_equal(found, cache.first[t] + np.arange(n * n))
        # the corners and edges of the triangle land in one of its own sub-triangles
        edges = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]])
        found = cache.nodes_at(np.full(len(edges), t), edges)
        assert np.all((found >= cache.first[t]) & (found < cache.first[t] + n * n))


def test_the_smooth_field_interpolates_linear_values_exactly():
    """Vertex values of a linear function of position, read at any point of a triangle through
    its patch's three grid vertices, give that function there (the final gather's continuous field)."""
    vertices = np.array([[0, 0, 0], [3, 0, 0], [0.5, 2, 0.4]], float)
    cache = bounce.build_cache(vertices, np.array([[0, 1, 2]]), None, nodes=40)
    n = int(cache.level[0])
    grid = np.array([(i / n, j / n) for j in range(n + 1) for i in range(n + 1 - j)])
    grid_points = (1 - grid.sum(axis=1))[:, None] * vertices[0] + grid[:, :1] * vertices[1] + grid[:, 1:] * vertices[2]
    linear = grid_points @ np.array([0.3, -0.7, 2.0]) + 0.1
    rng = np.random.default_rng(5)
    bary = rng.dirichlet((1, 1, 1), 200)
    corners, weights = cache.vertices_at(np.zeros(200, np.int64), bary)
    assert np.all(weights >= 0) and np.allclose(weights.sum(axis=1), 1)
    expected = (bary @ vertices) @ np.array([0.3, -0.7, 2.0]) + 0.1
    np.testing.assert_allclose(np.einsum("hk,hk->h", weights, linear[corners]), expected, atol=1e-12)
    # A uniform field stays uniform when smoothed, side by side.
    values = np.tile([[0.2, 0.4, 0.6], [1.0, 1.0, 1.0]], (len(cache), 1))
    field = cache.smooth(values)
    np.testing.assert_allclose(field[0::2], 0.2 * np.array([1, 2, 3]) * np.ones((cache.vertex_count, 1)))
    np.testing.assert_allclose(field[1::2], 1.0)


@pytest.mark.parametrize("bounces", [1, 2, 4])
def test_white_furnace_follows_the_geometric_series(bounces):
    vertices, triangles = box()
    albedo = np.array([0.5, 0.8, 0.2])
    direct_light = np.array([0.3, 0.5, 0.7])
    corner_albedo = np.broadcast_to(albedo, (len(triangles), 3, 3))

    def direct(points, _progress):
        return np.broadcast_to(direct_light, (len(points), 3)).copy()
    solver = bounce.BounceSolver(vertices, triangles, corner_albedo, bounces, direct, cache_nodes=400,
                                 cache_rays=64, gather_rays=64)
    rng = np.random.default_rng(3)
    floor = np.column_stack([rng.uniform(-0.9, 0.9, (20, 2)), np.full(20, -1.0)])
    points = points_at(floor, np.tile([0.0, 0.0, 1.0], (20, 1)))
    with Scene(vertices, triangles) as scene:
        result = solver.add_indirect(scene, {"irradiance": np.tile(direct_light, (20, 1))}, points)
    expected = direct_light * sum(albedo ** k for k in range(bounces + 1))
    np.testing.assert_allclose(result["irradiance"], np.tile(expected, (20, 1)), rtol=1e-12)


def form_factor(point, normal, polygon):
    """Lambert's point-to-polygon form factor (the cosine-weighted share of the hemisphere)."""
    r = np.asarray(polygon, float) - point
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    total = 0.0
    for i in range(len(r)):
        a, b = r[i], r[(i + 1) % len(r)]
        cross = np.cross(a, b)
        total += math.acos(np.clip(a @ b, -1, 1)) * (cross / np.linalg.norm(cross)) @ normal
    return abs(total) / (2.0 * math.pi)


def test_a_plate_under_the_sky_bounces_its_form_factor():
    half, albedo = 1.0, 0.6
    vertices = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    shade = np.array([[0.0, 0.0, 0.5], [0.4, -0.3, 0.8], [0.9, 0.9, 0.3]])
    normals = np.tile([0.0, 0.0, -1.0], (3, 1))
    with Scene(vertices, triangles) as scene:
        def direct(points, _progress):
            return scene.integrate(points.surface_position, points.normal, outputs=("irradiance",),
                                   resolution=128)["irradiance"]
        solver = bounce.BounceSolver(vertices, triangles, np.full((2, 3, 3), albedo), 3, direct, cache_nodes=200,
                                     gather_rays=2048)
        points = points_at(shade, normals)
        direct_here = direct(points, None)
        result = solver.add_indirect(scene, {"irradiance": direct_here}, points)
    factors = np.array([form_factor(p, n, vertices) for p, n in zip(shade, normals)])
    np.testing.assert_allclose(direct_here[:, 0], 1.0 - factors, atol=2e-3)
    np.testing.assert_allclose(result["irradiance"][:, 0] - direct_here[:, 0], albedo * factors, rtol=5e-3)


def test_light_bounced_through_a_partially_transparent_screen_is_times_its_transmittance():
    """The plate under the sky again, one bounce, with a partially transparent screen (alpha 0.5:
    transmittance 0.5, addon/transparency.py) between it and the shade points, wide enough that
    every ray to the plate crosses it: the bounced light is 0.5 a F (F Lambert's form factor); a
    second screen behind the plate takes nothing away, as light from beyond a hit never comes."""
    from addon.transparency import PartialOccluder
    half, albedo, wide = 1.0, 0.6, 20.0
    vertices = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    shade = np.array([[0.0, 0.0, 0.5], [0.4, -0.3, 0.8], [0.9, 0.9, 0.3]])
    normals = np.tile([0.0, 0.0, -1.0], (3, 1))
    factors = np.array([form_factor(p, n, vertices) for p, n in zip(shade, normals)])

    def screen(z, transmittance):
        square = np.array([[-wide, -wide, z], [wide, -wide, z], [wide, wide, z], [-wide, wide, z]], float)
        return PartialOccluder(f"screen at {z}", square, triangles, transmittance)

    def sky(points, _progress):
        return np.where(points.normal[:, 2:] > 0, 1.0, 0.0) * np.ones(3)
    with Scene(vertices, triangles) as scene:
        bounced = {}
        for name, screens in (("open", ()), ("screened", (screen(0.2, 0.5), screen(-0.1, 0.3)))):
            solver = bounce.BounceSolver(vertices, triangles, np.full((2, 3, 3), albedo), 1, sky, cache_nodes=200,
                                         gather_rays=2048, partial=screens)
            bounced[name] = solver.add_indirect(scene, {"irradiance": np.zeros((3, 3))},
                                                points_at(shade, normals))["irradiance"][:, 0]
    np.testing.assert_allclose(bounced["open"], albedo * factors, rtol=5e-3)
    np.testing.assert_allclose(bounced["screened"], 0.5 * albedo * factors, rtol=5e-3)


def test_footprint_strata_together_trace_the_finer_ray_set():
    """The points of a texel's footprint each trace one interleaved share (stratum) of a ray set
    strata times as fine: the strata partition that set, and at one place their mean is its
    gather (a plain mean over rays), less than half as far from Lambert's form factor as the strata."""
    rays, strata = 128, 4
    for uniform in (False, True):
        parts = np.concatenate([bounce_rays.stratified_rays(rays, j, strata, uniform) for j in range(strata)])
        whole = (bounce_rays.uniform_directions if uniform else bounce_rays.cosine_directions)(rays * strata)
        np.testing.assert_array_equal(np.sort(parts.view([("", float)] * 3), axis=0),
                                      np.sort(whole.view([("", float)] * 3), axis=0))
    np.testing.assert_array_equal(bounce_rays.stratified_rays(rays, -1, strata), bounce_rays.cosine_directions(rays))
    with pytest.raises(ValueError):
        bounce_rays.stratified_rays(rays, strata, strata)
    half, albedo = 1.0, 0.6
    vertices = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    shade = np.array([[0.1 * i - 0.45, 0.05 * i, 0.15 + 0.04 * i] for i in range(10)])
    normals = np.tile([0.0, 0.0, -1.0], (len(shade), 1))
    exact = albedo * np.array([form_factor(p, n, vertices) for p, n in zip(shade, normals)])

    def sky(points, _progress):
        return np.where(points.normal[:, 2:] > 0, 1.0, 0.0) * np.ones(3)
    with Scene(vertices, triangles) as scene:
        solver = bounce.BounceSolver(vertices, triangles, np.full((2, 3, 3), albedo), 1, sky, cache_nodes=200,
                                     gather_rays=rays)
        each = []
        for j in range(strata):
            points = replace(points_at(shade, normals), stratum=np.full(len(shade), j), strata=strata)
            each.append(solver.add_indirect(scene, {"irradiance": np.zeros((len(shade), 3))}, points)["irradiance"])
        fine = bounce.BounceSolver(vertices, triangles, np.full((2, 3, 3), albedo), 1, sky, cache_nodes=200,
                                   gather_rays=rays * strata)
        finer = fine.add_indirect(scene, {"irradiance": np.zeros((len(shade), 3))}, points_at(shade, normals))
    mean = np.mean(each, axis=0)
    np.testing.assert_allclose(mean, finer["irradiance"], rtol=1e-12)
    error_of_mean = np.sqrt(np.mean((mean[:, 0] - exact) ** 2))
    error_of_each = np.sqrt(np.mean([(e[:, 0] - exact) ** 2 for e in each]))
    assert error_of_mean < 0.5 * error_of_each, (error_of_mean, error_of_each)   # 0.21 % against 0.57 %


def test_surface_points_keep_their_strata_through_subsets_and_joins():
    from addon.texels import TexelSamples
    points = points_at(np.zeros((4, 3)), np.tile([0.0, 0.0, 1.0], (4, 1)))
    samples = TexelSamples(width=1, height=1, samples_per_axis=2, pixel=np.zeros(4, np.int64),
                           triangle=np.zeros(4, np.int64), barycentric=np.full((4, 3), 1 / 3),
                           coverage=np.ones((1, 1), np.float32), overlapping_samples=0, slot=np.arange(4))
    stratified = points.with_footprint_strata(samples)
    assert stratified.strata == 4 and stratified.subset([3, 1]).stratum.tolist() == [3, 1]
    joined = SurfacePoints.concatenate([stratified.subset([2]), points.subset([0])])
    assert joined.strata == 4 and joined.stratum.tolist() == [2, -1]
    assert points.with_footprint_strata(replace(samples, slot=None)) is points
    with pytest.raises(ValueError):
        points.subset([0]).with_footprint_strata(samples)


def test_vector_irradiance_and_sh1_agree_with_irradiance():
    """E(n) = n . v holds for the bounced part too; SH's L0 is the hemisphere's mean radiance."""
    vertices, triangles = box()

    def direct(points, _progress):
        return np.full((len(points), 3), 0.25)
    solver = bounce.BounceSolver(vertices, triangles, None, 1, direct, cache_nodes=200, gather_rays=256)
    points = points_at([[0.1, 0.2, -1.0]], [[0.0, 0.0, 1.0]])
    zero = {"irradiance": np.zeros((1, 3)), "vector_irradiance": np.zeros((1, 3, 3)), "sh1": np.zeros((1, 3, 4))}
    with Scene(vertices, triangles) as scene:
        result = solver.add_indirect(scene, zero, points)
    bounced = 0.25 * bounce.DEFAULT_ALBEDO  # every ray hits a wall of that radiance
    np.testing.assert_allclose(result["irradiance"], bounced, rtol=1e-3)
    np.testing.assert_allclose(result["vector_irradiance"][0, :, 2], math.pi * bounced, rtol=1e-3)
    np.testing.assert_allclose(result["sh1"][0, :, 0], 2 * math.pi * math.sqrt(1 / (4 * math.pi)) * bounced, rtol=1e-9)


def test_the_same_bits_on_any_thread_count():
    vertices, triangles = box()
    with Scene(vertices, triangles) as scene:
        def direct(points, _progress):
            return np.abs(points.normal) * 0.5 + 0.1
        runs = []
        for threads in (1, 2):
            solver = bounce.BounceSolver(vertices, triangles, None, 2, direct, threads=threads, cache_nodes=300)
            points = points_at([[0.1, 0.2, -1.0], [-0.5, 1.0, 0.3]], [[0, 0, 1.0], [0, -1.0, 0]])
            runs.append(solver.add_indirect(scene, {"irradiance": np.zeros((2, 3))}, points)["irradiance"])
    np.testing.assert_array_equal(runs[0], runs[1])


def test_sparse_gathering_reproduces_a_linear_field_and_keeps_surfaces_apart():
    """The interpolation (addon/bounce_interpolation.py) spreads a field linear along a surface
    exactly, also at its edge; a floor and the wall at its foot do not mix."""
    from addon import bounce_interpolation as spread
    rng = np.random.default_rng(11)
    floor = np.column_stack([rng.uniform(0, 2, (3000, 2)), np.zeros(3000)])
    wall = np.column_stack([np.zeros(800), rng.uniform(0, 2, 800), rng.uniform(0, 0.5, 800)])
    positions = np.vstack([floor, wall])
    normals = np.vstack([np.tile([0.0, 0.0, 1.0], (3000, 1)), np.tile([1.0, 0.0, 0.0], (800, 1))])
    field = np.where(normals[:, 2] > 0.5, 0.3 + 0.2 * positions[:, 0] - 0.1 * positions[:, 1], 5.0)
    plan = spread.interpolation(positions, normals, 0.1)
    assert len(plan.gather) < len(positions) / 3
    np.testing.assert_allclose(plan.weights.sum(axis=1), 1.0, atol=1e-12)
    values = plan.spread(field[plan.gather][:, None])[:, 0]
    # exact but for the small ridge on the fitted gradient (RIDGE of the kernel's weight)
    np.testing.assert_allclose(values, field, atol=2e-3 * np.ptp(field[:3000]))
    np.testing.assert_allclose(values[3000:], 5.0, rtol=1e-12)  # the wall takes nothing of the floor


def test_a_part_of_the_points_gets_the_bits_the_whole_gets():
    """A farm's shard integrates a part of the shade points: each point's bounced light must not
    depend on the others (the bake's gather is at every point, not sparse)."""
    vertices, triangles = box()
    rng = np.random.default_rng(2)
    floor = np.column_stack([rng.uniform(-0.9, 0.9, (300, 2)), np.full(300, -1.0)])
    points = points_at(floor, np.tile([0.0, 0.0, 1.0], (300, 1)))

    def direct(p, _progress):
        return np.abs(p.surface_position) * 0.3 + 0.05
    with Scene(vertices, triangles) as scene:
        solver = bounce.BounceSolver(vertices, triangles, None, 2, direct, cache_nodes=300, gather_rays=64)
        whole = solver.add_indirect(scene, {"irradiance": np.zeros((300, 3))}, points)["irradiance"]
        part = solver.add_indirect(scene, {"irradiance": np.zeros((100, 3))}, points.subset(np.arange(100, 200)))
        sparse = bounce.BounceSolver(vertices, triangles, None, 2, direct, cache_nodes=300, gather_rays=64,
                                     sparse=True)
        spread = sparse.add_indirect(scene, {"irradiance": np.zeros((300, 3))}, points)["irradiance"]
    np.testing.assert_array_equal(part["irradiance"], whole[100:200])
    assert np.abs(spread - whole).max() < 0.05 * whole.mean()   # the sparse gather stays close


def test_refinement_resolves_a_sharp_edge_of_direct_light_seen_from_nearby():
    """A plate lit on one side of a straight edge (E/pi = 1 for x > e, 0 beyond; a sun's patch
    border), seen from points a little above it on both sides: its bounced light is a times the
    form factor of the lit rectangle.  Patches of 0.2 m smear the edge over two of them, which
    points 0.1-0.3 m above it see; the refined cache resolves it."""
    half, albedo, edge = 1.0, 0.6, 0.037
    vertices = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    shade = np.array([[edge + dx, 0.33, h] for h in (0.1, 0.2, 0.3) for dx in (-0.1, -0.03, 0.03, 0.1)])
    normals = np.tile([0.0, 0.0, -1.0], (len(shade), 1))
    lit = np.array([[edge, -half, 0], [half, -half, 0], [half, half, 0], [edge, half, 0]])
    exact = albedo * np.array([form_factor(p, n, lit) for p, n in zip(shade, normals)])

    def direct(points, _progress):
        lit_side = (points.surface_position[:, 0] > edge) & (points.normal[:, 2] > 0)
        return np.repeat(lit_side[:, None], 3, axis=1).astype(float)
    errors = {}
    for children in (0, bounce_refinement.CHILDREN):
        with Scene(vertices, triangles) as scene:
            solver = bounce.BounceSolver(vertices, triangles, np.full((2, 3, 3), albedo), 1, direct, cache_nodes=200,
                                         gather_rays=4096, refine_children=children)
            result = solver.add_indirect(scene, {"irradiance": np.zeros((len(shade), 3))}, points_at(shade, normals))
        errors[children] = float(np.sqrt(np.mean((result["irradiance"][:, 0] / exact - 1.0) ** 2)))
        assert solver.stats.refined == (0 if children == 0 else 40)   # the patches the edge crosses and touches
    assert errors[0] > 0.3                                  # the coarse cache: 48 % RMS
    assert errors[bounce_refinement.CHILDREN] < 0.08        # refined: 6.4 % RMS (children of 5 cm)


def test_near_field_children_resolve_the_ground_under_a_plate_that_hovers_over_it():
    """A square plate 1 cm over a ground under a white sky: the ground's light falls from its open
    value to nearly nothing within centimetres under the plate's edge, and points on the plate's
    underside, 1 cm above the ground, see only that.  Their one bounce is the albedo times the mean,
    over cosine-distributed rays, of the ground's exact direct light where each ray lands (the
    core's own integral at the hit points, no cache): 10 cm patches and their 2.5 cm children at
    the edges of that light smear it; the children 16 times finer where the plate hovers resolve it."""
    albedo, gap, half = 0.5, 0.01, 0.2
    ground = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    plate = np.array([[-half, -half, gap], [half, -half, gap], [half, half, gap], [-half, half, gap]])
    vertices = np.vstack([ground, plate])
    triangles = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    shade = np.array([[x, y, gap] for x in (0.12, 0.16, 0.19) for y in (-0.05, 0.07)])
    down = np.tile([0.0, 0.0, -1.0], (len(shade), 1))
    rays = 4096
    with Scene(vertices, triangles) as scene:
        def direct(points, _progress):
            return scene.integrate(points.surface_position, points.normal, outputs=("irradiance",),
                                   resolution=128)["irradiance"]
        local = bounce_rays.cosine_directions(rays) * [1.0, 1.0, -1.0]
        origins = np.repeat(shade + 1e-7 * down, rays, axis=0)
        hits = scene.closest_hits(origins, np.tile(local, (len(shade), 1)))
        on_ground = (hits["triangle"] >= 0) & (hits["triangle"] < 2)
        landed = origins[on_ground] + hits["distance"][on_ground, None] * np.tile(local, (len(shade), 1))[on_ground]
        up = np.tile([0.0, 0.0, 1.0], (len(landed), 1))
        light = np.zeros(len(origins))
        light[on_ground] = direct(points_at(landed, up), None)[:, 0]
        exact = albedo * light.reshape(len(shade), rays).mean(axis=1)
        errors, near = {}, {}
        for children in (0, bounce_refinement.NEAR_CHILDREN):
            solver = bounce.BounceSolver(vertices, triangles, np.full((4, 3, 3), albedo), 1, direct, cache_nodes=900,
                                         gather_rays=rays, near_children=children)
            result = solver.add_indirect(scene, {"irradiance": np.zeros((len(shade), 3))}, points_at(shade, down))
            errors[children] = float(np.sqrt(np.mean((result["irradiance"][:, 0] / exact - 1.0) ** 2)))
            near[children] = solver.stats.children
    assert near[bounce_refinement.NEAR_CHILDREN] > near[0] > 0
    assert errors[0] > 0.2, errors                                  # 31 % RMS (768 children at the edges)
    assert errors[bounce_refinement.NEAR_CHILDREN] < 0.08, errors  # 4.3 % RMS (12,288 children)


def test_patches_shut_inside_a_sunk_solid_do_not_darken_the_ground_beside_it(monkeypatch):
    """A closed box sunk to half its height into a ground under a white sky (the overhang's model
    sits so): the ground's light steps from about half its open value to nothing at the box's wall,
    and points on the wall just above the ground see that ground at close range.  Their one bounce
    is the albedo times the mean, over cosine-distributed rays, of the ground's exact direct light
    where each ray lands (the core's own integral at the hit points, no cache).  The ground's patches
    inside the box (dark, every ray from them hits the box's inside) averaged into the smooth field
    darken the visible ground along the wall; left out where a vertex has visible ones, they do not."""
    albedo, half = 0.5, 0.2
    ground = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    cube, cube_triangles = box(half)
    vertices = np.vstack([ground, cube + [0.03, 0.02, 0.0]])
    triangles = np.vstack([[[0, 1, 2], [0, 2, 3]], cube_triangles + 4])
    shade = np.array([[half + 0.03, y, z] for y in (-0.1, 0.05) for z in (0.003, 0.01)])
    out = np.tile([1.0, 0.0, 0.0], (len(shade), 1))
    rays = 4096
    with Scene(vertices, triangles) as scene:
        def direct(points, _progress):
            return scene.integrate(points.surface_position, points.normal, outputs=("irradiance",),
                                   resolution=128)["irradiance"]
        local = bounce_rays.cosine_directions(rays)[:, [2, 0, 1]]             # about +x
        origins = np.repeat(shade + 1e-7 * out, rays, axis=0)
        directions = np.tile(local, (len(shade), 1))
        hits = scene.closest_hits(origins, directions)
        on_ground = (hits["triangle"] >= 0) & (hits["triangle"] < 2) & (directions[:, 2] < 0)
        landed = origins[on_ground] + hits["distance"][on_ground, None] * directions[on_ground]
        light = np.zeros(len(origins))
        light[on_ground] = direct(points_at(landed, np.tile([0.0, 0.0, 1.0], (len(landed), 1))), None)[:, 0]
        exact = albedo * light.reshape(len(shade), rays).mean(axis=1)
        corners = np.full((len(triangles), 3, 3), albedo)
        errors, hidden = {}, {}
        for leave_out in (False, True):
            if not leave_out:
                monkeypatch.setattr(bounce, "hidden_sides", lambda seen: np.zeros(len(seen), bool))
            else:
                monkeypatch.undo()
            solver = bounce.BounceSolver(vertices, triangles, corners, 1, direct, cache_nodes=900, gather_rays=rays)
            result = solver.add_indirect(scene, {"irradiance": np.zeros((len(shade), 3))}, points_at(shade, out))
            errors[leave_out] = float(np.sqrt(np.mean((result["irradiance"][:, 0] / exact - 1.0) ** 2)))
            hidden[leave_out] = solver.stats.hidden
    assert hidden[False] == 0 and hidden[True] > 0
    assert errors[False] > 0.1, errors
    assert errors[True] < 0.04, errors


def test_refinement_leaves_smooth_light_alone_and_the_bits_thread_independent():
    vertices, triangles = box()
    with Scene(vertices, triangles) as scene:
        def smooth(points, _progress):
            return np.full((len(points), 3), 0.3) + 0.01 * points.surface_position[:, :1]
        solver = bounce.BounceSolver(vertices, triangles, None, 2, smooth, cache_nodes=300)
        solver.solve(scene)
        assert solver.fine is None and solver.stats.refined == 0

        def step(points, _progress):
            return np.where(points.surface_position[:, :1] > 0.1, 1.0, 0.05) * np.ones(3)
        runs = []
        for threads in (1, 2):
            solver = bounce.BounceSolver(vertices, triangles, None, 2, step, threads=threads, cache_nodes=300)
            points = points_at([[0.1, 0.2, -1.0], [-0.5, 1.0, 0.3]], [[0, 0, 1.0], [0, -1.0, 0]])
            runs.append(solver.add_indirect(scene, {"irradiance": np.zeros((2, 3))}, points)["irradiance"])
            assert solver.stats.refined > 0
    np.testing.assert_array_equal(runs[0], runs[1])


def test_sh_of_any_order_takes_the_bounced_light_of_its_hemisphere():
    """Higher-order SH get the bounced part too (issue 29: sh "from the bounces"): inside a closed
    box every ray sees walls of one radiance L, so the bounced SH are L times the projection of the
    normal's hemisphere, 2 pi K_l (integral of P_l over [0, 1]) for m = 0 and nothing else; the
    bands sh1 holds are sh1's."""
    vertices, triangles = box()

    def direct(points, _progress):
        return np.full((len(points), 3), 0.25)
    solver = bounce.BounceSolver(vertices, triangles, None, 1, direct, cache_nodes=200, gather_rays=256)
    points = points_at([[0.1, 0.2, -1.0]], [[0.0, 0.0, 1.0]])
    bands = 4
    zero = {"irradiance": np.zeros((1, 3)), "sh1": np.zeros((1, 3, 4)), "sh": np.zeros((1, 3, bands * bands))}
    with Scene(vertices, triangles) as scene:
        result = solver.add_indirect(scene, zero, points)
    radiance = 0.25 * bounce.DEFAULT_ALBEDO
    expected = np.zeros(bands * bands)
    for band in range(bands):
        legendre = np.polynomial.legendre.Legendre.basis(band).integ(lbnd=0.0)
        k_l = math.sqrt((2 * band + 1) / (4 * math.pi))
        expected[band * band + band] = radiance * 2 * math.pi * k_l * legendre(1.0)
    for channel in range(3):
        # 256 rays' quadrature of the hemisphere
        np.testing.assert_allclose(result["sh"][0, channel], expected, rtol=0, atol=1e-2 * expected[0])
    np.testing.assert_allclose(result["sh"][0, :, :4], result["sh1"][0], rtol=1e-12, atol=1e-15)
    assert abs(expected[3 * 3 + 3]) > 0.1 * expected[0]  # band 3's m = 0 term is not small: the check sees it
