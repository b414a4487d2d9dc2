"""Hard cases, closed forms beyond spheres: differential-area-to-rectangle form factors.

For one rectangle above the tangent plane the AO deficit 1 - AO is the form factor from the shade
point to the rectangle (cosine-weighted, hemisphere-masked). The formulas (Howell B-3, B-4,
Lambert's polygon formula) live in tests/hard_reference.py and are checked against ray casting here
before the core is compared with them. Tolerance: at K = 256 the isoline discretisation of these
straight silhouettes errs by < 3e-5 (measured at K = 64/256/1024: 2e-4, 2e-5, 2e-6); 1e-4 leaves
room without hiding a wrong strip (one strip of width 2/K carries ~1e-2 of the integral).
"""
import math

import numpy as np
import pytest

from addon.core import Scene
from tests import hard_reference as hr
from tests import reference as ref

K = 256
TOLERANCE = 1e-4
SIZES = [(1.0, 1.0, 1.0), (2.0, 0.5, 1.0), (0.3, 3.0, 0.7), (5.0, 5.0, 0.2), (0.05, 0.1, 1.0)]


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


@pytest.mark.parametrize("a,b,c", SIZES[:3])
def test_form_factor_formulas_match_ray_casting(a, b, c):
    """The references themselves: Howell B-3 and B-4 equal Lambert's polygon formula to rounding,
    and stratified ray casting (65,536 rays, error ~3e-4) to 1e-3."""
    point, normal = np.zeros(3), np.array([0.0, 0, 1])
    parallel = hr.rectangle([0, 0, c], [a, 0, 0], [0, b, 0])
    perpendicular = hr.rectangle([c, 0, 0], [0, b, 0], [0, 0, a])
    assert hr.howell_b3(a, b, c) == pytest.approx(hr.polygon_cosine_fraction(point, normal, parallel), abs=1e-14)
    assert hr.howell_b4(a, b, c) == pytest.approx(hr.polygon_cosine_fraction(point, normal, perpendicular), abs=1e-14)
    for polygon, expected in ((parallel, hr.howell_b3(a, b, c)), (perpendicular, hr.howell_b4(a, b, c))):
        vertices, faces = polygon, np.array([[0, 1, 2], [0, 2, 3]])
        assert 1 - ref.reference_ao(vertices, faces, point, normal, 256) == pytest.approx(expected, abs=1e-3)
    # A tilted normal clips the polygon to the hemisphere: still the ray-cast value.
    tilted = np.array([0.5, -0.3, 0.8])
    vertices, faces = perpendicular, np.array([[0, 1, 2], [0, 2, 3]])
    assert 1 - ref.reference_ao(vertices, faces, point, tilted, 256) == pytest.approx(
        hr.polygon_cosine_fraction(point, tilted, perpendicular), abs=1e-3)


@pytest.mark.parametrize("a,b,c", SIZES)
def test_parallel_rectangle_corner_above_point_howell_b3(a, b, c):
    """Howell B-3: a rectangle parallel to the surface with one corner exactly on the normal line
    (that vertex projects onto the pole of the tangent frame, the normal direction). AO deficit =
    B-3 within 1e-4, for both windings, thread-invariant and in range."""
    for inward in (False, True):
        vertices, faces = ref.quad([0, 0, c], [a, 0, 0], [0, b, 0])
        if inward:
            faces = faces[:, ::-1].copy()
        res = hr.integrate_checked(Scene(vertices, faces), [[0, 0, 0]], [[0, 0, 1]], resolution=K)
        assert 1 - res["raw_ao"][0] == pytest.approx(hr.howell_b3(a, b, c), abs=TOLERANCE)


@pytest.mark.parametrize("a,b,c", SIZES)
def test_four_rectangles_around_the_normal_line(a, b, c):
    """Four parallel rectangles sharing the corner above the point, as one mesh: the inner edges
    project through the normal direction and lie along the planes x = 0 and y = 0. The deficit is
    the B-3 sum of the four quadrants (superposition)."""
    quads = [ref.quad([0, 0, c], [sx * a, 0, 0], [0, sy * b, 0]) for sx in (1, -1) for sy in (1, -1)]
    vertices, faces = ref.merge(*quads)
    res = hr.integrate_checked(Scene(vertices, faces), [[0, 0, 0]], [[0, 0, 1]], resolution=K)
    assert 1 - res["raw_ao"][0] == pytest.approx(4 * hr.howell_b3(a, b, c), abs=TOLERANCE)


@pytest.mark.parametrize("a,b,c", SIZES)
def test_perpendicular_rectangle_howell_b4(a, b, c):
    """Howell B-4: a wall perpendicular to the surface, one edge exactly in the tangent plane (on
    the horizon), the foot of the perpendicular from the point at a corner. Deficit = B-4; a wall
    raised off the floor (z in [a/2, a]) gives B-4(a) - B-4(a/2)."""
    scene = Scene(*ref.quad([c, 0, 0], [0, b, 0], [0, 0, a]))
    res = hr.integrate_checked(scene, [[0, 0, 0]], [[0, 0, 1]], resolution=K)
    assert 1 - res["raw_ao"][0] == pytest.approx(hr.howell_b4(a, b, c), abs=TOLERANCE)
    raised = Scene(*ref.quad([c, 0, a / 2], [0, b, 0], [0, 0, a / 2]))
    res = hr.integrate_checked(raised, [[0, 0, 0]], [[0, 0, 1]], resolution=K)
    assert 1 - res["raw_ao"][0] == pytest.approx(hr.howell_b4(a, b, c) - hr.howell_b4(a / 2, b, c), abs=TOLERANCE)


@pytest.mark.parametrize("seed", range(4))
def test_rectangles_under_rigid_motions(seed):
    """The B-3 and B-4 configurations rotated and translated at random (nothing axis-aligned any
    more) still give the form factor, and so does a tilted normal (Lambert's formula with the
    polygon clipped to the hemisphere)."""
    rng = np.random.default_rng(seed)
    a, b, c = rng.uniform(0.3, 3.0, 3)
    rotation, shift = random_rotation(rng), rng.uniform(-5, 5, 3)
    for polygon in (hr.rectangle([0, 0, c], [a, 0, 0], [0, b, 0]), hr.rectangle([c, 0, 0], [0, b, 0], [0, 0, a])):
        moved = polygon @ rotation.T + shift
        scene = Scene(moved, np.array([[0, 1, 2], [0, 2, 3]]))
        normals = np.array([[0, 0, 1.0], [0.3, -0.2, 0.9], [-0.6, 0.1, 0.5]]) @ rotation.T
        res = hr.integrate_checked(scene, np.tile(shift, (3, 1)), normals, resolution=K)
        expected = [1 - hr.polygon_cosine_fraction(shift, n, moved) for n in normals]
        hr.assert_close(np.tile(shift, (3, 1)), normals, res["raw_ao"], expected, TOLERANCE)


def test_infinite_walls_give_one_half():
    """An 'infinite' wall (2e4 wide, 1 unit away, or through the point itself) covers half of the
    cosine-weighted hemisphere of a normal parallel to it: AO = 0.5 (the finite size costs
    ~c/extent = 1e-4). Facing the wall, AO ~ 0."""
    wall = Scene(*ref.quad([1.0, -1e4, -1e4], [0, 2e4, 0], [0, 0, 2e4]))
    points = [[0, 0, 0], [0, 3, 7], [0.999, 0, 0], [0, 0, 0]]
    normals = [[0, 0, 1], [0, 1, 0], [0, 0, -1], [1, 0, 0]]
    res = hr.integrate_checked(wall, points, normals, resolution=512)
    np.testing.assert_allclose(res["raw_ao"][:3], 0.5, atol=2e-4)
    assert res["raw_ao"][3] < 1e-6
    # The wall's plane through the point (just behind it): the same half.
    through = Scene(*ref.quad([0.0, -1e4, -1e4], [0, 2e4, 0], [0, 0, 2e4]))
    res = hr.integrate_checked(through, [[-1e-9, 0, 0], [-1e-9, 5, -3]], [[0, 0, 1], [0, 1, 1]], resolution=512)
    np.testing.assert_allclose(res["raw_ao"], 0.5, atol=2e-4)


def test_floor_below_tilted_normals():
    """An 'infinite' floor just below the point: the deficit is the part of the tilted hemisphere
    below the floor plane, (1 - cos t) / 2, for tilts up to 89 degrees in every azimuth."""
    floor = Scene(*ref.quad([-1e4, -1e4, 0], [2e4, 0, 0], [0, 2e4, 0]))
    tilt, azimuth = np.meshgrid(np.radians([0, 20, 45, 60, 75, 89]), np.radians(np.arange(0, 360, 30)))
    tilt, azimuth = tilt.ravel(), azimuth.ravel()
    normals = np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], 1)
    points = np.tile([0.25, -0.5, 1e-6], (len(normals), 1))
    res = hr.integrate_checked(floor, points, normals, resolution=512)
    hr.assert_close(points, normals, res["raw_ao"], (1 + np.cos(tilt)) / 2, 2e-4)


def test_open_top_room_matches_lambert_sum():
    """Inside a convex room without a ceiling the walls' projections do not overlap, so the deficit
    is the sum of Lambert's formula over the wall and floor triangles: exact, for random interior
    points and normals."""
    vertices, faces = ref.box([0, 0, 0], [4, 3, 2.5], inward=True)
    faces = faces[~np.all(vertices[faces][:, :, 2] == 2.5, axis=1)]
    rng = np.random.default_rng(3)
    points = rng.uniform([0.1, 0.1, 0.1], [3.9, 2.9, 2.4], (24, 3))
    normals = hr.random_unit(rng, 24)
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [1 - hr.mesh_cosine_fraction(p, n, vertices, faces) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, 5 * TOLERANCE)
    assert math.isfinite(res["raw_ao"].sum())
