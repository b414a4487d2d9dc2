"""Neighbouring shade points share one contour search and a single-precision filter drops the
contour edges that cannot reach the sweep (native/src/dual_bvh.cpp, isoline_filter.cpp): both must
leave every result exactly as a brute-force scan of every edge gives it, whatever the clusters.

The meshes are dense and bumpy, so that clusters see thousands of contour edges, many of them
unresolved over a cluster's box, and the points come as a bake has them (runs of neighbouring
texels, tests/benchmarks/meshes.py)."""
import math
import time

import numpy as np
import pytest

from addon.core import Scene
from tests import reference as ref
from tests.benchmarks.meshes import bake_points, loop_subdivide, weld, with_ground


def bumpy_sphere(segments=96, rings=48, amplitude=0.08):
    """A sphere with radial bumps: silhouettes that zig-zag across isolines, as on a sculpt."""
    v, f = ref.uv_sphere(1.0, [0.0, 0.0, 0.0], segments, rings)
    v, f = weld(v, f)
    x, y, z = v.T
    bumps = 1 + amplitude * (np.sin(7 * x + 3 * y) * np.cos(5 * z - 2 * x) + 0.5 * np.sin(17 * y + 11 * z))
    return v * bumps[:, None] + [0.0, 1.2, 0.0], f


def scene_and_points(count=1536, seed=0, levels=0, per_patch=256):
    """The bumpy sphere on its ground and `count` shade points in runs of `per_patch` neighbours
    (1: no two within many texels of each other)."""
    v, f = bumpy_sphere()
    if levels:
        v, f = loop_subdivide(v, f, levels)
    merged, ground, bounds = with_ground(v, f)
    points, normals = bake_points((v, f), ground, bounds, count, texture=512, per_patch=per_patch, seed=seed)
    return merged, points, normals


@pytest.fixture(scope="module")
def dense():
    merged, points, normals = scene_and_points()
    with Scene(*merged) as scene:
        yield scene, merged, points, normals


@pytest.mark.parametrize("resolution", [8, 32, 256])
def test_clustered_search_and_filter_equal_the_brute_force_scan(dense, resolution):
    scene, _, points, normals = dense
    outputs = ("ao", "bent_normal", "irradiance", "sh1")
    fast = scene.integrate(points, normals, outputs=outputs, resolution=resolution, threads=2, return_stats=True)
    slow = scene.integrate(points, normals, outputs=outputs, resolution=resolution, threads=1,
                           contour_search="brute_force")
    # Without counters the filter tests only what was not left out for a whole flat patch (the
    # ground's clusters): the same results.
    plain = scene.integrate(points, normals, outputs=outputs, resolution=resolution, threads=2)
    for name in outputs:
        assert np.array_equal(fast[name], slow[name]), name
        assert np.array_equal(plain[name], slow[name]), name
    stats = fast["stats"]
    # The searches were shared and the filter did work: at a coarse K most contour edges never
    # reached the exact projection (else this test would not exercise it).
    assert stats["cluster_points"].mean() > 8
    assert (stats["edges_projected"] <= stats["contour_edges"]).all()
    if resolution <= 32:
        assert stats["edges_projected"].sum() < 0.5 * stats["contour_edges"].sum()
    assert not stats["inconsistent"].any()


def test_world_frame_path_equals_the_brute_force_scan(dense):
    scene, _, points, normals = dense
    sky = ref.disc_environment(32, 64, [0.3, 0.2, 1.0], 0.4, [4.0, 3.0, 2.0], [0.2, 0.3, 0.5])
    subset = slice(0, 512)
    fast = scene.integrate(points[subset], normals[subset], outputs=("irradiance", "vector_irradiance"),
                           resolution=64, environment=sky, threads=2)
    slow = scene.integrate(points[subset], normals[subset], outputs=("irradiance", "vector_irradiance"),
                           resolution=64, environment=sky, threads=1, contour_search="brute_force")
    for name in ("irradiance", "vector_irradiance"):
        assert np.array_equal(fast[name], slow[name]), name


def assert_independent_of_company(scene, points, normals, seed, singles):
    """A point alone (`singles` of them), among the others, in shuffled order, on one thread or two:
    the same bits."""
    together = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=64, threads=2)
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(len(points))
    apart = scene.integrate(points[shuffled], normals[shuffled], outputs=("ao", "bent_normal"), resolution=64,
                            threads=1)
    for name in ("ao", "bent_normal"):
        back = np.empty_like(apart[name])
        back[shuffled] = apart[name]
        assert np.array_equal(back, together[name]), name
    for i in rng.choice(len(points), singles, replace=False):
        alone = scene.integrate(points[i:i + 1], normals[i:i + 1], outputs=("ao",), resolution=64, threads=1)
        assert alone["ao"][0] == together["ao"][i]


def test_results_do_not_depend_on_the_company_of_a_point(dense):
    """A point alone, among its neighbours, in shuffled order, on one thread or two: the same bits."""
    scene, _, points, normals = dense
    assert_independent_of_company(scene, points, normals, seed=5, singles=12)


def test_planes_through_the_points_equal_the_brute_force_scan():
    """A scanned floor (thousands of ground triangles, off one plane by a few 1e-7 of the scene)
    and a tessellated wall standing on it (as uneven), with rows of ground points in its plane.
    Those planes pass through the points' boxes and within single-precision rounding of the points
    themselves, so the single-precision box and point tests must leave them to the exact ones; the
    wall's faces, seen edge-on above the horizon, then decide which of its edges are contour
    edges. Every bit as the brute-force scan gives it."""
    v, f = bumpy_sphere(segments=48, rings=24)
    lo, hi = v.min(axis=0), v.max(axis=0)
    extent = float((hi - lo).max())
    n = 40
    xs = np.linspace(lo[0] - extent, hi[0] + extent, n + 1)
    zs = np.linspace(lo[2] - extent, hi[2] + extent, n + 1)
    gx, gz = np.meshgrid(xs, zs, indexing="ij")
    rng = np.random.default_rng(3)
    gy = lo[1] + 3e-7 * extent * rng.standard_normal(gx.shape)
    ground_v = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    ids = np.arange((n + 1) * (n + 1)).reshape(n + 1, n + 1)
    quads = np.column_stack([ids[:-1, :-1].ravel(), ids[:-1, 1:].ravel(), ids[1:, 1:].ravel(), ids[1:, :-1].ravel()])
    ground_f = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    # The wall: the plane x = wall_x, tessellated 12 x 12, from the floor up to half the sphere.
    wall_x, m = 0.375, 12
    wy, wz = np.meshgrid(np.linspace(lo[1], lo[1] + 0.5 * extent, m + 1), np.linspace(-0.5, 0.5, m + 1),
                         indexing="ij")
    wall_v = np.column_stack([wall_x + 1e-8 * extent * rng.standard_normal(wy.size), wy.ravel(), wz.ravel()])
    wid = np.arange((m + 1) * (m + 1)).reshape(m + 1, m + 1)
    wq = np.column_stack([wid[:-1, :-1].ravel(), wid[:-1, 1:].ravel(), wid[1:, 1:].ravel(), wid[1:, :-1].ravel()])
    wall_f = np.vstack([wq[:, [0, 1, 2]], wq[:, [0, 2, 3]]])
    merged_v = np.vstack([v, ground_v, wall_v])
    merged_f = np.vstack([f, ground_f + len(v), wall_f + len(v) + len(ground_v)])
    _, (quad_v, quad_f), bounds = with_ground(v, f)
    points, normals = bake_points((v, f), (quad_v, quad_f), bounds, 1024, texture=512, per_patch=256, seed=5)
    ground = normals[:, 1] == 1.0
    # Runs of texels in the wall's plane, beyond its ends (where the wall is seen edge-on).
    step = 2.0 / 512
    rows = [np.column_stack([np.full(64, wall_x + dx), np.full(64, points[ground][0, 1]),
                             0.5 + step + step * np.arange(64) + 0.1 * k]) for k, dx in enumerate((0.0, step, 0.0))]
    points = np.vstack([points[ground]] + rows)
    normals = np.vstack([normals[ground], np.tile([0.0, 1.0, 0.0], (3 * 64, 1))])
    with Scene(merged_v, merged_f) as scene:
        for resolution in (8, 64):
            fast = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution, threads=2)
            slow = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution, threads=1,
                                   contour_search="brute_force")
            for name in ("ao", "bent_normal"):
                assert np.array_equal(fast[name], slow[name]), (resolution, name)
            assert (fast["ao"] > 0.05).all() and (fast["ao"] < 1.0).all()


def cards_and_fin(rng):
    """(vertices, faces): 60 open cards, a fin of three faces on one edge and a ground quad."""
    cards = [ref.quad(rng.uniform(-1, 1, 3) + [0, 1.5, 0], rng.normal(size=3) * 0.4, rng.normal(size=3) * 0.4)
             for _ in range(60)]
    fin_v = np.array([[0, 1, 0], [0, 2, 0], [0.8, 1.5, 0.2], [-0.8, 1.5, 0.1], [0.1, 1.5, 0.9]], float)
    fin_f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    ground = ref.quad([-3, 0, -3], [0, 0, 6], [6, 0, 0])
    return ref.merge(*cards, (fin_v, fin_f), ground)


def test_boundary_and_non_manifold_edges_in_clusters():
    """Open cards and a fin of three faces on one edge: their edges are resolved per box or tested
    per point (every face of a non-manifold edge), and agree with the scan."""
    vertices, faces = cards_and_fin(np.random.default_rng(8))
    with Scene(vertices, faces) as scene:
        assert scene.info["boundary_edges"] > 100 and scene.info["nonmanifold_edges"] >= 1
        # Rows of neighbours close enough to share searches (points farther apart are searched alone,
        # tests/test_core_lone_points.py).
        g = np.linspace(-0.4, 0.4, 40)
        gx, gz = np.meshgrid(g, g)
        points = np.column_stack([gx.ravel(), np.full(gx.size, 1e-6), gz.ravel()])
        normals = np.tile([0.0, 1.0, 0.0], (len(points), 1))
        for resolution in (16, 128):
            fast = scene.integrate(points, normals, resolution=resolution, threads=2, return_stats=True)
            plain = scene.integrate(points, normals, resolution=resolution, threads=2)
            slow = scene.integrate(points, normals, resolution=resolution, threads=1, contour_search="brute_force")
            assert np.array_equal(fast["ao"], slow["ao"])
            assert np.array_equal(plain["ao"], slow["ao"])
            assert fast["stats"]["cluster_points"].mean() > 8


def test_real_mesh_clusters_equal_the_brute_force_scan(models_dir):
    vertices, faces = ref.load_obj(models_dir / "beast.obj")
    v, f = weld(vertices, faces)
    merged, ground, bounds = with_ground(v, f)
    points, normals = bake_points((v, f), ground, bounds, 512, per_patch=256, seed=3)
    with Scene(*merged) as scene:
        fast = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=32, threads=2)
        slow = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=32, threads=1,
                               contour_search="brute_force")
    for name in ("ao", "bent_normal"):
        assert np.array_equal(fast[name], slow[name]), name


def test_estimate_is_within_a_factor_of_two_of_the_bake(report_figure):
    """Scene.estimate (what a bake's plan states) against the measured integration of the same
    points: within a factor of 2, a same-run ratio that load on the machine cannot break (each
    timed twice, interleaved, the faster kept; the benchmark shows the figures, within 30 %). Two
    threads whatever the machine has (1 to 64 cores), so the sample is the same everywhere."""
    from addon.core import SAMPLE_BLOCK

    threads = 2
    merged, points, normals = scene_and_points(count=65536, seed=2, levels=1)
    estimates, measured = [], []
    with Scene(*merged) as scene:
        for _ in range(2):
            estimates.append(scene.estimate(points, normals, resolution=64, threads=threads))
            started = time.perf_counter()
            scene.integrate(points, normals, resolution=64, threads=threads)
            measured.append(time.perf_counter() - started)
    estimate = min(estimates, key=lambda e: e["seconds"])
    blocks = -(-len(points) // SAMPLE_BLOCK)
    # The sample: runs of SAMPLE_BLOCK neighbours, about 3 % of them, at least 4 per thread.
    assert estimate["sample_points"] <= max(4 * threads, math.ceil(0.03 * blocks)) * SAMPLE_BLOCK < len(points) / 4
    assert estimate["seconds"] == pytest.approx(
        estimate["setup_seconds"] + estimate["sample_seconds"] * len(points) / estimate["sample_points"])
    assert 0 <= estimate["setup_seconds"] < 0.25 * estimate["seconds"]  # the per-point part is what it scales
    report_figure(f"Scene.estimate: {estimate['seconds']:.2f} s from {estimate['sample_points']:,} of {len(points):,} "
                  f"points, integrate() {min(measured):.2f} s on {threads} threads (ratio "
                  f"{estimate['seconds'] / min(measured):.2f})")
    assert 0.5 < estimate["seconds"] / min(measured) < 2.0, (estimates, measured)


def test_estimate_rejects_bad_input_like_integrate(dense):
    scene, _, points, normals = dense
    with pytest.raises(ValueError, match="normals"):
        scene.estimate(points, normals[:-1])
    with pytest.raises(ValueError, match="resolution"):
        scene.estimate(points, normals, resolution=1)
    assert scene.estimate(points[:0], normals[:0])["seconds"] == 0.0
