"""Shade points without neighbours are searched alone (native/src/lone_search.cpp): one walk of the
dual BVH for a packet of them that keeps, per point, only the contour edges that may cross one of
its isolines or the line v = 0. Every result must be what the brute-force scan of every edge gives,
bit for bit: on dense bumpy meshes, in the world frame, within a distance, with boundary and
non-manifold edges, and with edges placed within rounding of an isoline, of v = 0 and of the
horizon as a point sees them."""
import math

import numpy as np
import pytest

from addon.core import Scene
from tests import reference as ref
from tests.test_core_clusters import assert_independent_of_company, cards_and_fin, scene_and_points

OUTPUTS = ("ao", "bent_normal", "irradiance", "sh1")


@pytest.fixture(scope="module")
def lone():
    # Patches of one point: no two within many texels of each other.
    merged, points, normals = scene_and_points(count=384, seed=4, levels=1, per_patch=1)
    with Scene(*merged) as scene:
        yield scene, points, normals


def assert_same(fast, slow, names):
    for name in names:
        assert np.array_equal(fast[name], slow[name]), name


@pytest.mark.parametrize("resolution", [8, 32, 256])
def test_scattered_points_equal_the_brute_force_scan(lone, resolution):
    scene, points, normals = lone
    fast = scene.integrate(points, normals, outputs=OUTPUTS, resolution=resolution, threads=2, return_stats=True)
    plain = scene.integrate(points, normals, outputs=OUTPUTS, resolution=resolution, threads=1)
    # The contact flags alone: no contour edge counted beyond the search's own, the same results.
    flagged = scene.integrate(points, normals, outputs=OUTPUTS, resolution=resolution, threads=2, return_contact=True)
    slow = scene.integrate(points, normals, outputs=OUTPUTS, resolution=resolution, threads=1,
                           contour_search="brute_force")
    assert_same(fast, slow, OUTPUTS)
    assert_same(plain, slow, OUTPUTS)
    assert_same(flagged, slow, OUTPUTS)
    stats = fast["stats"]
    np.testing.assert_array_equal(flagged["contact"], stats["moved_off_face"])
    # The points were searched alone, and the search kept a small part of their contour edges.
    assert (stats["cluster_points"] == 1).mean() > 0.9
    assert (stats["edges_projected"] <= stats["contour_edges"]).all()
    if resolution <= 32:
        assert stats["edges_projected"].sum() < 0.25 * stats["contour_edges"].sum()
    assert not stats["inconsistent"].any()


def test_scattered_points_in_the_world_frame_and_within_a_distance(lone):
    scene, points, normals = lone
    subset = slice(0, 160)
    sky = ref.disc_environment(32, 64, [0.3, 0.2, 1.0], 0.4, [4.0, 3.0, 2.0], [0.2, 0.3, 0.5])
    names = ("irradiance", "vector_irradiance")
    fast = scene.integrate(points[subset], normals[subset], outputs=names, resolution=64, environment=sky, threads=2,
                           return_stats=True)
    slow = scene.integrate(points[subset], normals[subset], outputs=names, resolution=64, environment=sky, threads=1,
                           contour_search="brute_force")
    assert_same(fast, slow, names)
    assert (fast["stats"]["cluster_points"] == 1).mean() > 0.9
    for radius in (0.3, 1.0):
        fast = scene.integrate(points[subset], normals[subset], outputs=("ao", "bent_normal"), resolution=32,
                               max_distance=radius, threads=2, return_stats=True)
        slow = scene.integrate(points[subset], normals[subset], outputs=("ao", "bent_normal"), resolution=32,
                               max_distance=radius, threads=1, contour_search="brute_force")
        assert_same(fast, slow, ("ao", "bent_normal"))
        assert (fast["stats"]["cluster_points"] == 1).mean() > 0.9


def test_a_lone_point_does_not_depend_on_its_company(lone):
    """Alone, in a packet, shuffled, on one thread or two: the same bits."""
    scene, points, normals = lone
    assert_independent_of_company(scene, points, normals, seed=2, singles=8)


def test_boundary_and_non_manifold_edges_seen_alone():
    rng = np.random.default_rng(8)
    vertices, faces = cards_and_fin(rng)
    points = np.column_stack([rng.uniform(-2.5, 2.5, 40), np.full(40, 1e-6), rng.uniform(-2.5, 2.5, 40)])
    normals = np.tile([0.0, 1.0, 0.0], (len(points), 1))
    with Scene(vertices, faces) as scene:
        assert scene.info["boundary_edges"] > 100 and scene.info["nonmanifold_edges"] >= 1
        for resolution in (16, 128):
            fast = scene.integrate(points, normals, resolution=resolution, threads=2, return_stats=True)
            slow = scene.integrate(points, normals, resolution=resolution, threads=1, contour_search="brute_force")
            assert np.array_equal(fast["ao"], slow["ao"])
            assert (fast["stats"]["cluster_points"] == 1).all()


def tangent_frame(n):
    """The rows of the core's tangent frame about unit n (integrator.cpp tangent_frame: Duff et
    al.'s basis turned by the Euler-Mascheroni constant), to place geometry on a point's isolines."""
    sign = math.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    t = np.array([1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]])
    bt = np.array([b, sign + n[1] * n[1] * a, -n[1]])
    c, s = math.cos(0.5772156649015329), math.sin(0.5772156649015329)
    return np.array([c * t + s * bt, c * bt - s * t, np.asarray(n, float)])


def octahedral_direction(u, v, upper=True):
    """The direction with octahedral coordinates (u, v) in the upper (z >= 0) or lower diamond."""
    z = 1.0 - abs(u) - abs(v)
    return np.array([u, v, z if upper else -z])


def tetrahedron(centre, size, rng):
    corners = centre + size * rng.normal(size=(4, 3))
    faces = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    # Wound outwards: flip where a face's normal points towards the centroid.
    middle = corners.mean(axis=0)
    for k, (i, j, m) in enumerate(faces):
        normal = np.cross(corners[j] - corners[i], corners[m] - corners[i])
        if np.dot(normal, corners[i] - middle) < 0:
            faces[k] = [i, m, j]
    return corners, faces


def open_fan(centre, size, rng, sides=16):
    """A tiny open disc about centre: a fan of `sides` triangles, its rim `sides` boundary edges
    (special edges, consecutive in the mesh's order: at least one run of eight lies on one disc)."""
    e1, e2 = np.linalg.qr(rng.normal(size=(3, 2)))[0].T
    angles = 2.0 * np.pi * np.arange(sides) / sides
    rim = centre + size * (np.outer(np.cos(angles), e1) + np.outer(np.sin(angles), e2))
    faces = np.column_stack([np.zeros(sides, int), 1 + np.arange(sides), 1 + (np.arange(sides) + 1) % sides])
    return np.vstack([centre, rim]), faces


@pytest.mark.parametrize("open_parts", [False, True])
def test_edges_within_rounding_of_isolines_the_anchor_line_and_the_horizon(open_parts):
    """Tiny closed tetrahedra centred exactly on isolines, on the line v = 0 and on the horizon of
    points far apart (so each is searched alone): their silhouettes cross those lines by anything
    from a rounding error to a millionth of a strip, where the node and edge tests must keep them
    (an edge dropped there would leave W wrong along the rest of an isoline). Tiny open discs in
    their place have boundary edges, special edges tested in runs of eight whose balls lie as
    close to those lines (lone_search.h, SpecialEdgeRun)."""
    rng = np.random.default_rng(11)
    K = 16
    isolines = -1.0 + (np.arange(K) + 0.5) * 2.0 / K
    parts = []
    points, normals = [], []
    for k in range(6):
        p = np.array([8.0 * k, 0.3 * k, -2.0 * k])
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        frame = tangent_frame(n)
        for size in (1e-13, 1e-10, 1e-7, 1e-4):
            targets = [(u, v) for u in rng.choice(isolines, 4, replace=False) for v in rng.uniform(-0.8, 0.8, 1)]
            targets += [(rng.uniform(-0.9, 0.9), 0.0), (rng.uniform(-0.3, 0.3), 0.0)]   # the anchor's line
            targets += [(u, 1.0 - abs(u)) for u in rng.uniform(-0.9, 0.9, 2)]             # the horizon
            targets += [(0.0, rng.uniform(-0.5, 0.5))]                                      # x = 0
            for u, v in targets:
                v = float(np.clip(v, -(1.0 - abs(u)), 1.0 - abs(u)))
                direction = frame.T @ octahedral_direction(u, v)
                centre = p + rng.uniform(0.5, 2.0) * direction / np.linalg.norm(direction)
                scale = size * rng.uniform(0.5, 2.0)
                parts.append(open_fan(centre, scale, rng) if open_parts else tetrahedron(centre, scale, rng))
        points.append(p)
        normals.append(n)
    vertices, faces = ref.merge(*parts)
    points, normals = np.array(points), np.array(normals)
    with Scene(vertices, faces) as scene:
        assert (scene.info["boundary_edges"] >= 3000) == open_parts
        for resolution in (K, 2 * K):
            fast = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution, threads=2,
                                   return_stats=True)
            slow = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution, threads=1,
                                   contour_search="brute_force")
            assert_same(fast, slow, ("ao", "bent_normal"))
            stats = fast["stats"]
            assert (stats["cluster_points"] == 1).all()
            if resolution == K:  # the tetrahedra sit on these isolines (between those of 2 K)
                assert (stats["crossings"] > 0).all() and (fast["ao"] < 1.0).all()


@pytest.mark.parametrize("resolution", [4096, 8192])
def test_scattered_points_at_the_finest_resolutions(lone, resolution):
    """Where the lone walk's single-precision strip tests round most (t reaches K + 1/2, where a strip
    is narrowest against a float's rounding): still the brute-force scan's bits."""
    scene, points, normals = lone
    subset = slice(0, 12)
    fast = scene.integrate(points[subset], normals[subset], outputs=("ao", "bent_normal"), resolution=resolution,
                           threads=2, return_stats=True)
    slow = scene.integrate(points[subset], normals[subset], outputs=("ao", "bent_normal"), resolution=resolution,
                           threads=1, contour_search="brute_force")
    assert_same(fast, slow, ("ao", "bent_normal"))
    assert (fast["stats"]["cluster_points"] == 1).all()


def dense_sheet_beside_a_far_ground(quads=120, bumps=0.2, frequency=9.0):
    """A smooth bumpy sheet of 2 quads^2 triangles over [-1, 1]^2 (edges 2 / quads long) and a large
    ground quad far below it, which makes the scene 20 units wide: in its normalised coordinates the
    sheet's texels lie close enough together to be clustered, as a 512² map of a 1.6M-triangle
    sculpt's are."""
    x = np.linspace(-1.0, 1.0, quads + 1)
    gx, gy = np.meshgrid(x, x, indexing="ij")
    height = 0.15 * np.sin(2.1 * gx) * np.cos(1.7 * gy) + bumps * np.sin(frequency * gx + 3.1 * gy)
    vertices = np.column_stack([gx.ravel(), gy.ravel(), height.ravel()])
    index = np.arange((quads + 1) ** 2).reshape(quads + 1, quads + 1)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    ground = np.array([[-10.0, -10.0, -3.0], [10.0, -10.0, -3.0], [10.0, 10.0, -3.0], [-10.0, 10.0, -3.0]])
    faces = np.concatenate([faces, len(vertices) + np.array([[0, 1, 2], [0, 2, 3]])])
    vertices = np.concatenate([vertices, ground])

    def texels(spacing, count):
        # Runs of texels on a patch of the sheet, lifted along its normal as selected-to-active's are.
        side = int(math.ceil(math.sqrt(count)))
        u = -0.5 + spacing * np.arange(side)
        px, py = (g.ravel()[:count] for g in np.meshgrid(u, u, indexing="ij"))
        dzdx = 0.15 * 2.1 * np.cos(2.1 * px) * np.cos(1.7 * py) + bumps * frequency * np.cos(frequency * px + 3.1 * py)
        dzdy = -0.15 * 1.7 * np.sin(2.1 * px) * np.sin(1.7 * py) + bumps * 3.1 * np.cos(frequency * px + 3.1 * py)
        normals = np.column_stack([-dzdx, -dzdy, np.ones(count)])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pz = 0.15 * np.sin(2.1 * px) * np.cos(1.7 * py) + bumps * np.sin(frequency * px + 3.1 * py)
        return np.column_stack([px, py, pz]) + 0.01 * normals, normals

    return vertices, faces, texels


def test_texels_a_few_edges_apart_on_a_dense_surface_are_searched_alone():
    """Texels about three of the surface's edges apart share too little for a cluster's search: a
    cluster whose box meets more than 6 faces per point is searched alone before any shared search
    (native/src/integrator.cpp, kLoneFacesPerPoint). Texels half an edge apart still share one. Both
    are the brute-force scan's bits, on one thread and two."""
    vertices, faces, texels = dense_sheet_beside_a_far_ground()
    edge = 2.0 / 120
    with Scene(vertices, faces) as scene:
        for spacing, alone in ((3.0 * edge, True), (0.5 * edge, False)):
            points, normals = texels(spacing, 256)
            for resolution in (8, 32):
                fast = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution,
                                       threads=2, return_stats=True)
                plain = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution,
                                        threads=1)
                slow = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution,
                                       threads=1, contour_search="brute_force")
                assert_same(fast, slow, ("ao", "bent_normal"))
                assert_same(plain, slow, ("ao", "bent_normal"))
                shared = fast["stats"]["cluster_points"]
                if alone:
                    assert (shared == 1).all()
                else:
                    assert shared.mean() > 8
                assert fast["ao"].min() < 0.999  # the sheet's bumps occlude
            # The world frame (an environment map) and a distance bound take the same choice.
            sky = ref.disc_environment(32, 64, [0.3, 0.2, 1.0], 0.4, [4.0, 3.0, 2.0], [0.2, 0.3, 0.5])
            for extra in ({"environment": sky, "outputs": ("irradiance",)}, {"max_distance": 0.2, "outputs": ("ao",)}):
                fast = scene.integrate(points[:96], normals[:96], resolution=32, threads=2, return_stats=True, **extra)
                slow = scene.integrate(points[:96], normals[:96], resolution=32, threads=1,
                                       contour_search="brute_force", **extra)
                assert_same(fast, slow, extra["outputs"])
                assert (fast["stats"]["cluster_points"] == 1).all() == alone


def test_texels_beside_a_dense_open_sheets_boundary():
    """Texels a few edges apart near the border of an open dense sheet: its 480 boundary edges are
    special edges, which a lone point tests in runs of eight, skipping a run whose ball it sees
    quiet (lone_search.h, SpecialEdgeRun). The runs near the points cross their isolines, v = 0
    and the horizon; the results are the brute-force scan's bits, in the tangent and world frames
    and within a distance."""
    vertices, faces, texels = dense_sheet_beside_a_far_ground()
    edge = 2.0 / 120
    points, normals = texels(3.0 * edge, 400)
    points[:, :2] += 0.45  # the patch [-0.05, 0.95]^2 reaches the sheet's border at 1
    sky = ref.disc_environment(32, 64, [0.3, 0.2, 1.0], 0.4, [4.0, 3.0, 2.0], [0.2, 0.3, 0.5])
    with Scene(vertices, faces) as scene:
        assert scene.info["boundary_edges"] >= 480
        for extra in ({"outputs": ("ao", "bent_normal"), "resolution": 8},
                      {"outputs": ("ao", "bent_normal"), "resolution": 64},
                      {"outputs": ("irradiance",), "resolution": 32, "environment": sky},
                      {"outputs": ("ao",), "resolution": 32, "max_distance": 0.1}):
            fast = scene.integrate(points, normals, threads=2, return_stats=True, **extra)
            slow = scene.integrate(points, normals, threads=1, contour_search="brute_force", **extra)
            assert_same(fast, slow, extra["outputs"])
            assert (fast["stats"]["cluster_points"] == 1).mean() > 0.8
            assert fast[extra["outputs"][0]].min() < 0.999 * fast[extra["outputs"][0]].max()
