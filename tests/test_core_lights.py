"""Lamps in the core: closed forms, exact visible polygons, bounded ray casting, invariances.

Every expected value is computed independently of the core (tests/lamp_reference.py, Lambert's
formula, closed forms in numpy); the Cycles conventions behind the lamps' radiance are checked in
tests/test_cycles_conventions.py and against Cycles bakes in tests/test_regression_cycles.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from addon.core import SH_Y00, SH_Y1, Scene
from addon.lights import AreaLight, EmissivePolygon, PointLight, SpotLight, Sun
from tests import lamp_reference as LR
from tests import reference as R

RADIANCE = ("irradiance", "vector_irradiance", "sh1")
BLACK = (0.0, 0.0, 0.0)


def far_triangle():
    """A scene with nothing near the lamps (the core needs one triangle)."""
    return Scene(np.array([[90.0, 90, -90], [91, 90, -90], [90, 91, -90]]), np.array([[0, 1, 2]]))


def integrate(scene, points, normals, lights, resolution=64, environment=BLACK, **kwargs):
    points = np.atleast_2d(np.asarray(points, float))
    normals = np.broadcast_to(np.asarray(normals, float), points.shape).copy()
    return scene.integrate(points, normals, outputs=RADIANCE, resolution=resolution, environment=environment,
                           lights=lights, **kwargs)


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------------- closed forms

def test_point_lamp_over_a_plane_gives_p_cos_over_4_pi2_d2():
    floor = R.quad((-5, -5, 0), (10, 0, 0), (0, 10, 0))
    scene = Scene(*floor)
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-3, 3, 40), rng.uniform(-3, 3, 40), np.zeros(40)]
    lamp = (0.3, -0.2, 1.7)
    got = integrate(scene, points, (0, 0, 1), [PointLight(lamp, power=100.0, colour=(1.0, 0.5, 0.25))])["irradiance"]
    d = np.asarray(lamp) - points
    distance = np.linalg.norm(d, axis=1)
    expected = 100.0 * (d[:, 2] / distance) / (4 * math.pi ** 2 * distance ** 2)
    # (the points lie on the floor: the core moves them off it by about 1e-11 of the scene)
    np.testing.assert_allclose(got, expected[:, None] * [1.0, 0.5, 0.25], rtol=1e-9)


def test_a_point_lamp_is_one_exact_shadow_ray_that_stops_at_the_lamp():
    # A box between the lamp and some points; a ceiling just above the lamp must not shadow it.
    box = R.box((-0.5, -0.5, 0.9), (0.5, 0.5, 1.0))
    ceiling = R.quad((-5, -5, 2.01), (10, 0, 0), (0, 10, 0))
    scene = Scene(*R.merge(box, ceiling))
    points = np.array([[0.0, 0, 0], [0.4, 0.3, 0], [3.0, 0.0, 0], [-2.5, 1.0, 0]])
    got = integrate(scene, points, (0, 0, 1), [PointLight((0, 0, 2), power=50.0)])["irradiance"][:, 0]
    d = np.array([0, 0, 2.0]) - points
    distance = np.linalg.norm(d, axis=1)
    unshadowed = 50.0 * (d[:, 2] / distance) / (4 * math.pi ** 2 * distance ** 2)
    np.testing.assert_allclose(got, [0.0, 0.0, unshadowed[2], unshadowed[3]], rtol=1e-9)


@pytest.mark.parametrize("resolution, tolerance", [(16, 1e-3), (64, 1e-6), (256, 1e-9)])
def test_rectangle_lamp_matches_lamberts_formula(resolution, tolerance):
    scene = far_triangle()
    turn = np.array([[math.cos(0.4), -math.sin(0.4), 0], [math.sin(0.4), math.cos(0.4), 0], [0, 0, 1]])
    lamp = AreaLight(position=(0.2, -0.1, 2.0), power=100.0, shape="RECTANGLE", size=1.2, size_y=0.7, matrix=turn)
    radiance = 100.0 / (math.pi * 1.2 * 0.7)
    rng = np.random.default_rng(5)
    points = np.c_[rng.uniform(-2, 2, 12), rng.uniform(-2, 2, 12), rng.uniform(-0.5, 1.5, 12)]
    normals = np.array([unit(v) for v in rng.normal(size=(12, 3)) + [0, 0, 1.5]])
    c, s = math.cos(0.4), math.sin(0.4)
    u, v = np.array([c, s, 0]) * 0.6, np.array([-s, c, 0]) * 0.35
    corners = np.array([0.2, -0.1, 2.0]) + np.array([-u - v, u - v, u + v, -u + v])
    got = integrate(scene, points, normals, [lamp], resolution)
    for i in range(len(points)):
        solid, first = LR.polygon_moments(corners, points[i], normals[i])
        np.testing.assert_allclose(got["vector_irradiance"][i, 0], radiance * first, rtol=tolerance, atol=1e-14)
        np.testing.assert_allclose(got["irradiance"][i, 0], radiance * first @ normals[i] / math.pi, rtol=tolerance)
        np.testing.assert_allclose(got["sh1"][i, 0, 0], SH_Y00 * radiance * solid, rtol=tolerance)


def test_emissive_polygon_matches_lamberts_formula_on_both_sides():
    scene = far_triangle()
    hexagon = np.array([[math.cos(a), math.sin(a), 0.0] for a in np.linspace(0, 2 * math.pi, 7)[:-1]]) * 0.6
    hexagon = hexagon + [0.0, 0.0, 1.5]
    lamp = EmissivePolygon(vertices=hexagon, radiance=(2.0, 1.0, 0.5))
    points = np.array([[0.3, 0.1, 0.0], [0.3, 0.1, 3.0], [2.0, 0.5, 1.0]])
    normals = np.array([[0, 0, 1.0], [0, 0, -1.0], unit((-1, 0, 0.2))])
    got = integrate(scene, points, normals, [lamp], 256)
    for i in range(3):
        _, first = LR.polygon_moments(hexagon, points[i], normals[i])
        np.testing.assert_allclose(got["irradiance"][i], np.array([2.0, 1.0, 0.5]) * (first @ normals[i]) / math.pi,
                                   rtol=1e-10)
    one_sided = integrate(scene, points, normals, [EmissivePolygon(vertices=hexagon, two_sided=False)], 64)
    lit = [bool(x > 0) for x in one_sided["irradiance"][:, 0]]
    assert lit[0] != lit[1], "a one-sided polygon lights only the side its winding faces"


def test_sphere_lamp_centred_on_the_horizon():
    """Half the lamp below the horizon: E = L (a - sin a cos a) with sin a = r / d."""
    scene = far_triangle()
    # (the last lamp spans 64 degrees: it is integrated as spherical triangles, a little less exactly)
    for r, d, tolerance in ((0.5, 2.0, 1e-9), (0.2, 5.0, 1e-9), (0.9, 1.0, 2e-6)):
        got = integrate(scene, [0, 0, 0], (0, 0, 1), [PointLight((d, 0, 0), 100.0, radius=r, soft_falloff=False)], 128)
        a = math.asin(r / d)
        expected = 100.0 * (a - math.sin(a) * math.cos(a)) / (4 * math.pi ** 3 * r * r)
        assert got["irradiance"][0, 0] == pytest.approx(expected, rel=tolerance)


@pytest.mark.parametrize("angle, tilt", [(30, 0), (60, 70), (120, 80), (10, 89), (170, 40)])
def test_sun_with_an_angle_is_its_cap_clipped_by_the_horizon(angle, tilt):
    scene = far_triangle()
    half, t = math.radians(angle) / 2, math.radians(tilt)
    travel = (-math.sin(t), 0.0, -math.cos(t))
    got = integrate(scene, [0, 0, 0], (0, 0, 1), [Sun(travel, strength=3.0, angle=math.radians(angle))], 128)
    radiance = 3.0 / (math.pi * math.sin(half) ** 2)
    expected = radiance * LR.cap_cosine_integral(-np.asarray(travel), math.cos(half), (0, 0, 1)) / math.pi
    assert got["irradiance"][0, 0] == pytest.approx(expected, rel=1e-7)
    if tilt == 0:
        assert got["irradiance"][0, 0] == pytest.approx(3.0 / math.pi, rel=1e-12)


@pytest.mark.parametrize("normal", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0.3, -0.5, 0.8)])
def test_a_sun_of_180_degrees_along_the_normal_is_the_whole_hemisphere(normal):
    """Its circumscribing polygon lies on a great circle (its corners have no mean direction).
    Note: caps wider than 100 degrees (split into spherical triangles) whose axis lies along a
    coordinate axis are off by a few 1e-6 that more lines do not remove (here along x and y: 4e-6
    at K = 64, 2e-6 at 512); with a generic axis they are exact to 1e-13."""
    got = integrate(far_triangle(), [0, 0, 0], normal, [Sun(-unit(normal), strength=3.0, angle=math.pi)], 64)
    assert got["irradiance"][0, 0] == pytest.approx(3.0 / math.pi, rel=2e-5)


def test_point_lamp_with_soft_falloff_is_a_disk_facing_the_point():
    scene = far_triangle()
    points = np.array([[0, 0, 0], [1.5, 0.5, 0.2], [0.2, -3, 1.0]])
    normals = np.array([[0, 0, 1.0], unit((0.3, 0.2, 1)), unit((0, 1, 0.3))])
    lamp = np.array([0.0, 0.0, 2.0])
    got = integrate(scene, points, normals, [PointLight(tuple(lamp), 100.0, radius=0.5)], 128)["irradiance"][:, 0]
    radiance = 100.0 / (4 * math.pi ** 2 * 0.25)
    for i in range(3):
        d = np.linalg.norm(lamp - points[i])
        expected = radiance * LR.cap_cosine_integral(lamp - points[i], d / math.hypot(d, 0.5), normals[i]) / math.pi
        assert got[i] == pytest.approx(expected, rel=1e-9)
    assert got[0] == pytest.approx(100.0 / (4 * math.pi ** 2 * (4 + 0.25)), rel=1e-12)


def test_disk_area_lamp_on_its_axis():
    scene = far_triangle()
    got = integrate(scene, [0, 0, 0], (0, 0, 1), [AreaLight((0, 0, 2), power=100.0, shape="DISK", size=1.0)], 128)
    radiance = 100.0 / (math.pi * math.pi * 0.25)
    assert got["irradiance"][0, 0] == pytest.approx(radiance * 0.25 / (0.25 + 4), rel=1e-11)


def test_spot_cone_and_blend_follow_the_smoothstep():
    scene = far_triangle()
    size, blend = math.radians(80), 0.4
    points = np.c_[np.linspace(-2.5, 2.5, 41), np.full(41, 0.1), np.zeros(41)]
    got = integrate(scene, points, (0, 0, 1), [SpotLight((0, 0, 1.5), 100.0, spot_size=size, spot_blend=blend)])
    d = np.array([0, 0, 1.5]) - points
    distance = np.linalg.norm(d, axis=1)
    cos_axis = d[:, 2] / distance  # the spot points down -z
    cos_half = math.cos(size / 2)
    x = np.clip((cos_axis - cos_half) / ((1 - cos_half) * blend), 0, 1)
    expected = 100.0 / (4 * math.pi ** 2) * cos_axis / distance ** 2 * x * x * (3 - 2 * x)
    np.testing.assert_allclose(got["irradiance"][:, 0], expected, rtol=1e-12, atol=1e-15)
    assert 0 < np.count_nonzero(expected) < len(expected)


def _numeric_region(points, normal, lamp_dirs, weights, radiance_of):
    n = unit(normal)
    return (radiance_of(lamp_dirs) * np.maximum(lamp_dirs @ n, 0) * weights).sum() / math.pi


def test_spot_with_a_radius_integrates_the_attenuation_over_the_lamp():
    scene = far_triangle()
    centre = np.array([0.0, 0.0, 1.0])
    point = np.array([0.55, 0.1, 0.0])
    size, blend, radius = math.radians(60), 0.5, 0.3
    got = integrate(scene, point, (0, 0, 1), [SpotLight(tuple(centre), 100.0, radius=radius, spot_size=size,
                                                        spot_blend=blend)], 256)["irradiance"][0, 0]
    d = centre - point
    dist = np.linalg.norm(d)
    dirs, w = LR.cap_directions(d, dist / math.hypot(dist, radius), 1500, 1500)
    cos_half = math.cos(size / 2)

    def radiance(w_dirs):
        x = np.clip((-w_dirs[:, 2] * -1 - cos_half) / ((1 - cos_half) * blend), 0, 1)  # the axis is -z
        return 100.0 / (4 * math.pi ** 2 * radius ** 2) * x * x * (3 - 2 * x)
    expected = _numeric_region(point, (0, 0, 1), dirs, w, radiance)
    assert got == pytest.approx(expected, rel=2e-5)


def test_area_spread_attenuates_by_cycles_law():
    scene = far_triangle()
    spread = math.radians(70)
    got = integrate(scene, [[0.0, 0, 0], [0.8, 0.4, 0]], (0, 0, 1),
                    [AreaLight((0, 0, 2), power=100.0, size=1.0, spread=spread)], 256)["irradiance"][:, 0]
    half = spread / 2
    tan_half = math.tan(half)
    m = 1500
    s = (np.arange(m) + 0.5) / m - 0.5
    x, y = np.meshgrid(s, s, indexing="ij")
    for value, point in zip(got, ([0.0, 0, 0], [0.8, 0.4, 0])):
        dx, dy, dz = x - point[0], y - point[1], 2.0
        r2 = dx * dx + dy * dy + dz * dz
        cos = dz / np.sqrt(r2)
        tan = np.sqrt(1 - cos * cos) / cos
        attenuation = np.maximum((tan_half - tan) / (tan_half - half), 0)
        expected = 100.0 / math.pi * (attenuation * cos * cos / r2).sum() / m / m / math.pi
        assert value == pytest.approx(expected, rel=2e-5)


def test_collimated_area_lamp_is_a_beam_of_power_over_area():
    scene = far_triangle()
    got = integrate(scene, [[0.1, 0.2, 0], [0.9, 0, 0]], unit((0.2, 0, 1)),
                    [AreaLight((0, 0, 2), power=100.0, size=1.0, spread=0.0)])["irradiance"][:, 0]
    assert got[0] == pytest.approx(100.0 * unit((0.2, 0, 1))[2] / math.pi, rel=1e-12)
    assert got[1] == 0.0  # outside the beam


def test_shade_point_inside_a_sphere_lamp_sees_it_over_the_hemisphere():
    scene = far_triangle()
    got = integrate(scene, [0, 0, 0], (0, 0, 1), [PointLight((0, 0, 2), 100.0, radius=3.0, soft_falloff=False)])
    assert got["irradiance"][0, 0] == pytest.approx(100.0 / (4 * math.pi ** 2 * 9), rel=1e-12)


# --------------------------------------------------------------------------- soft shadows

def test_soft_shadow_of_a_box_on_an_area_lamp_is_exact():
    """A box between the points and a 1 m lamp, a wall through the lamp and a ceiling just behind
    it: what each point sees is the lamp clipped by the wall minus the box's shadow (convex)."""
    lo, hi = (-0.3, -0.2, 0.8), (0.25, 0.35, 1.1)
    wall_x = 0.45
    box = R.box(lo, hi)
    ceiling = R.quad((-3, -3, 2.05), (6, 0, 0), (0, 6, 0))
    wall = R.quad((wall_x, -3, -1), (0, 6, 0), (0, 0, 4))
    scene = Scene(*R.merge(box, ceiling, wall))
    rng = np.random.default_rng(1)
    points = np.c_[rng.uniform(-1.2, 0.4, 16), rng.uniform(-1, 1, 16), np.zeros(16)]
    lamp_corners = np.array([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]])
    radiance = 100.0 / math.pi
    got = integrate(scene, points, (0, 0, 1), [AreaLight((0, 0, 2), power=100.0, size=1.0)], 256)
    plane_normal = np.array([0, 0, 1.0])
    for i, p in enumerate(points):
        seen = LR.clip_polygon(lamp_corners, np.array([-1.0, 0, 0]), -wall_x)  # the wall hides x > wall_x
        shadow = LR.box_shadow(lo, hi, p, (0, 0, 2), plane_normal)
        hidden = LR.clip_convex(seen, shadow, plane_normal)
        _, first = LR.polygon_moments(seen, p)
        if len(hidden):
            first = first - LR.polygon_moments(hidden, p)[1]
        assert got["irradiance"][i, 0] == pytest.approx(radiance * first[2] / math.pi, abs=2e-5 * radiance)
    assert np.ptp(got["irradiance"][:, 0]) > 0.5  # some points in the penumbra, some not


def test_an_emissive_face_of_the_mesh_does_not_shadow_itself():
    panel = R.quad((-0.5, -0.5, 2.0), (1, 0, 0), (0, 1, 0))
    housing = R.box((-0.6, -0.6, 2.0), (0.6, 0.6, 2.2))  # behind the panel: no shadow either
    scene = Scene(*R.merge(panel, housing))
    corners = np.array([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]])
    points = np.array([[0.0, 0, 0], [1.3, 0.4, 0.2]])
    got = integrate(scene, points, (0, 0, 1), [EmissivePolygon(corners, radiance=(5, 5, 5))], 128)
    for i, p in enumerate(points):
        first = LR.polygon_moments(corners, p, (0, 0, 1))[1]
        assert got["irradiance"][i, 0] == pytest.approx(5 * first[2] / math.pi, rel=1e-8)


@pytest.mark.parametrize("make", [
    lambda: Sun(unit((0.3, 0.1, -1)), strength=3.0, angle=math.radians(20)),
    lambda: PointLight((0.1, 0.1, 2.0), power=200.0, radius=0.4, soft_falloff=False),
    lambda: PointLight((0.1, 0.1, 2.0), power=200.0, radius=0.4),
], ids=["sun", "sphere", "disk"])
def test_soft_shadows_of_cap_lamps_match_bounded_ray_casting(make):
    lamp = make()
    native = lamp.native()[0]
    box = R.box((-0.3, -0.2, 0.8), (0.25, 0.35, 1.1))
    # A ceiling behind the point lamps' visible surface (it must not shadow them); the sun is above it.
    ceiling = R.quad((-3, -3, 2.3), (6, 0, 0), (0, 6, 0))
    vertices, faces = R.merge(box, ceiling) if native.kind != 0 else box
    scene = Scene(vertices, faces)
    points = np.c_[np.linspace(-0.9, 0.6, 10), np.full(10, 0.05), np.zeros(10)]
    got = integrate(scene, points, (0, 0, 1), [lamp], 256)["irradiance"][:, 0]
    for value, p in zip(got, points):
        if native.kind == 0:  # sun
            axis, cos_angle, radiance = native.direction, math.cos(native.radius), native.radiance[0]
            dirs, w = LR.cap_directions(axis, cos_angle, 500, 500)
            t = np.full(len(dirs), np.inf)
        else:
            to = native.position - p
            d = np.linalg.norm(to)
            r = native.radius
            cos_angle = math.sqrt(1 - (r / d) ** 2) if native.kind == 1 else d / math.hypot(d, r)
            dirs, w = LR.cap_directions(to, cos_angle, 500, 500)
            if native.kind == 1:  # to the sphere's near surface
                along = dirs @ to
                t = along - np.sqrt(np.maximum(along ** 2 - (d * d - r * r), 0))
            else:  # to the disk through the centre facing the point
                t = d * d / (dirs @ to)
            radiance = native.radiance[0]
        visible = LR.visible_before(vertices, faces, p, dirs, t)
        expected = radiance * (visible * np.maximum(dirs[:, 2], 0) * w).sum() / math.pi
        # The reference's own error: cells of 1/500 of the cap along each penumbra edge.
        assert value == pytest.approx(expected, abs=3e-3 * radiance * w * len(dirs) / math.pi)
    assert np.ptp(got) > 0.1 * got.max()


# --------------------------------------------------------------------------- invariances

def _lit_scene():
    vertices, faces = R.merge(R.uv_sphere(0.5, (0.2, 0.0, 0.9), 24, 12), R.quad((-3, -3, 0), (6, 0, 0), (0, 6, 0)))
    lights = [Sun(unit((0.2, 0.3, -1)), 2.0, math.radians(8), colour=(1.0, 0.9, 0.8)),
              PointLight((1.0, -0.5, 2.0), 300.0, radius=0.2, colour=(0.2, 0.5, 1.0)),
              SpotLight((-1.0, 1.0, 2.0), 500.0, radius=0.1, spot_size=math.radians(50), spot_blend=0.3,
                        matrix=np.array([[1, 0, 0], [0, math.cos(0.5), -math.sin(0.5)],
                                         [0, math.sin(0.5), math.cos(0.5)]])),
              AreaLight((0.0, 1.2, 1.8), power=200.0, shape="ELLIPSE", size=0.8, size_y=0.4, spread=math.radians(120))]
    rng = np.random.default_rng(11)
    points = np.c_[rng.uniform(-2, 2, 300), rng.uniform(-2, 2, 300), np.zeros(300)]
    return Scene(vertices, faces), lights, points


def test_results_do_not_depend_on_the_thread_count():
    scene, lights, points = _lit_scene()
    one = integrate(scene, points, (0, 0, 1), lights, threads=1)
    two = integrate(scene, points, (0, 0, 1), lights, threads=2)
    for key in RADIANCE:
        assert np.array_equal(one[key], two[key]), key


@pytest.mark.parametrize("environment", [BLACK, (0.3, 0.4, 0.5), "map"])
def test_the_clusters_lamp_edge_filter_gives_what_testing_every_edge_gives(environment):
    """The lamps' edges come from each cluster's candidates through a shaft and a cone test; with
    every edge tested (brute force) the results are bit-identical, with and without the world."""
    scene, lights, points = _lit_scene()
    if environment == "map":
        environment = np.random.default_rng(5).random((16, 32, 3)).astype(np.float32)
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    normals[::3] = unit(np.random.default_rng(4).normal(size=(len(normals[::3]), 3)) + [0, 0, 1.5])
    dense = np.c_[np.linspace(-1.5, 1.5, 400), np.linspace(-1, 1.2, 400) ** 2, np.zeros(400)]
    points = np.vstack([points, dense])
    normals = np.vstack([normals, np.tile([0.0, 0.0, 1.0], (len(dense), 1))])
    bvh = integrate(scene, points, normals, lights, resolution=32, environment=environment)
    every = integrate(scene, points, normals, lights, resolution=32, environment=environment,
                      contour_search="brute_force")
    for key in RADIANCE:
        assert np.array_equal(bvh[key], every[key]), key


def test_lamps_add_to_the_world_in_both_frames():
    """Uniform world (tangent frame) and an environment map (world frame): world + lamps is the sum."""
    scene, lights, points = _lit_scene()
    env = np.random.default_rng(2).random((16, 32, 3)).astype(np.float32)
    lamps_only = integrate(scene, points, (0, 0, 1), lights)
    for environment in ((0.3, 0.4, 0.5), env):
        world = integrate(scene, points, (0, 0, 1), None, environment=environment)
        both = integrate(scene, points, (0, 0, 1), lights, environment=environment)
        for key in RADIANCE:
            np.testing.assert_allclose(both[key], world[key] + lamps_only[key], rtol=1e-12, atol=1e-12)
    assert scene.last_integration["world_integrated"]


def test_lamps_with_ao_within_a_distance_light_the_unbounded_pass():
    """AO within max_distance has a pass of its own; the lamps (and irradiance) stay unbounded, so
    the radiance outputs equal those of a call without AO, and a black world skips their world."""
    scene, lights, points = _lit_scene()
    radiance_only = integrate(scene, points, (0, 0, 1), lights)
    both = scene.integrate(points, np.tile([0.0, 0.0, 1.0], (len(points), 1)), outputs=("ao", *RADIANCE),
                           resolution=64, environment=BLACK, lights=lights, max_distance=0.3)
    assert scene.last_integration["passes"] == 2 and not scene.last_integration["world_integrated"]
    for key in RADIANCE:
        assert np.array_equal(both[key], radiance_only[key]), key
    bounded_ao = scene.integrate(points, np.tile([0.0, 0.0, 1.0], (len(points), 1)), outputs=("ao",),
                                 resolution=64, max_distance=0.3)["ao"]
    assert np.array_equal(both["ao"], bounded_ao)


def test_a_black_world_with_lamps_skips_the_worlds_integral():
    scene, lights, points = _lit_scene()
    lamps_only = integrate(scene, points, (0, 0, 1), lights)
    assert not scene.last_integration["world_integrated"]
    with_ao = scene.integrate(points, np.tile([0, 0, 1.0], (len(points), 1)), outputs=("ao",) + RADIANCE,
                              environment=BLACK, lights=lights, resolution=64)
    assert scene.last_integration["world_integrated"]
    for key in RADIANCE:
        np.testing.assert_allclose(with_ao[key], lamps_only[key], rtol=1e-12, atol=1e-14)


def test_vector_irradiance_and_sh_include_the_lamps_consistently():
    scene, lights, points = _lit_scene()
    normals = np.array([unit(v) for v in np.random.default_rng(4).normal(size=(len(points), 3)) + [0, 0, 2]])
    got = integrate(scene, points, normals, lights)
    e = np.einsum("qcj,qj->qc", got["vector_irradiance"], normals) / math.pi
    np.testing.assert_allclose(got["irradiance"], np.maximum(e, 0), rtol=1e-12, atol=1e-15)
    # Band 1 of SH is the vector irradiance, up to the constants.
    np.testing.assert_allclose(got["sh1"][..., 3], -SH_Y1 * got["vector_irradiance"][..., 0], rtol=1e-12)
    assert np.all(got["sh1"][..., 0] >= 0) and got["irradiance"].max() > 0


def test_ao_and_bent_normals_ignore_lamps_and_no_lamps_changes_nothing():
    scene, lights, points = _lit_scene()
    normals = np.tile([0, 0, 1.0], (len(points), 1))
    outputs = ("ao", "bent_normal", "irradiance")
    plain = scene.integrate(points, normals, outputs=outputs, resolution=32, environment=(0.5, 0.5, 0.5))
    empty = scene.integrate(points, normals, outputs=outputs, resolution=32, environment=(0.5, 0.5, 0.5), lights=[])
    lit = scene.integrate(points, normals, outputs=outputs, resolution=32, environment=(0.5, 0.5, 0.5), lights=lights)
    for key in outputs:
        assert np.array_equal(plain[key], empty[key])
    assert np.array_equal(plain["ao"], lit["ao"]) and np.array_equal(plain["bent_normal"], lit["bent_normal"])
    assert np.all(lit["irradiance"] >= plain["irradiance"]) and np.any(lit["irradiance"] > plain["irradiance"])


def test_a_lamp_that_casts_no_shadow_ignores_occluders():
    scene = Scene(*R.box((-1, -1, 0.9), (1, 1, 1.0)))
    lamp = AreaLight((0, 0, 2), power=100.0, cast_shadow=False)
    got = integrate(scene, [0, 0, 0], (0, 0, 1), [lamp])["irradiance"][0, 0]
    assert got == pytest.approx(100.0 / math.pi ** 2 * 0.2308367977301706, rel=1e-8)
    assert integrate(scene, [0, 0, 0], (0, 0, 1), [AreaLight((0, 0, 2), power=100.0)])["irradiance"][0, 0] == 0.0


def test_more_light_lines_converge_on_a_penumbra():
    scene, lights, points = _lit_scene()
    errors = []
    reference = integrate(scene, points, (0, 0, 1), lights, light_lines=512)["irradiance"]
    for lines in (8, 32, 128):
        got = integrate(scene, points, (0, 0, 1), lights, light_lines=lines)["irradiance"]
        errors.append(float(np.sqrt(np.mean((got - reference) ** 2)) / reference.mean()))
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-3, errors


# --------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("light, message", [
    (object(), r"lights\[0\] is a object"),
    (PointLight((0, 0, 1), power=-1.0), "power"),
    (PointLight((0, math.nan, 1), power=1.0), "position"),
    (AreaLight((0, 0, 1), matrix=[[1, 0, 0], [0.5, 1, 0], [0, 0, 1]]), "perpendicular"),
    (EmissivePolygon(vertices=[[0, 0, 0], [1, 0, 0]]), "vertices"),
    (SpotLight((0, 0, 1), spot_blend=2.0), "spot_blend"),
    (Sun(direction=(0, 0, 0)), "direction"),
])
def test_bad_lamps_raise_value_errors_naming_them(light, message):
    with pytest.raises(ValueError, match=message):
        integrate(far_triangle(), [0, 0, 0], (0, 0, 1), [light])


def test_light_lines_is_checked():
    with pytest.raises(ValueError, match="light_lines"):
        integrate(far_triangle(), [0, 0, 0], (0, 0, 1), [Sun()], light_lines=2)


# --------------------------------------------------------------------------- random lamps

def _area_reference(light, point, normal, m=600):
    """E/pi of an unshadowed rectangle or ellipse lamp (NativeLight) by the midpoint rule over its area."""
    s = (np.arange(m) + 0.5) / m * 2 - 1
    a, b = np.meshgrid(s, s, indexing="ij")
    a, b = a.ravel(), b.ravel()
    cell = 4.0 / (m * m) * np.linalg.norm(light.axis_u) * np.linalg.norm(light.axis_v)
    if light.kind == 4:  # ellipse
        keep = a * a + b * b <= 1
        a, b = a[keep], b[keep]
    x = light.position + a[:, None] * light.axis_u + b[:, None] * light.axis_v
    d = x - point
    r2 = (d * d).sum(axis=1)
    w = d / np.sqrt(r2)[:, None]
    cos_lamp = np.maximum(-(w @ light.direction), 0)
    f = cos_lamp * np.maximum(w @ normal, 0) / r2
    if light.flags & 8 and light.spread_tan_half > 0:
        c = np.clip(cos_lamp, 1e-12, 1)
        f *= np.maximum((light.spread_tan_half - np.sqrt(1 - c * c) / c) * light.spread_normalisation, 0)
    return light.radiance[0] * f.sum() * cell / math.pi


@pytest.mark.parametrize("seed", range(6))
def test_random_unshadowed_lamps_match_independent_quadratures(seed):
    """Any kind, size, orientation and spread, points near and far, tilted normals: finite, and
    equal to a closed form (caps, to 2e-5) or the midpoint rule over the lamp (area lamps, to 1e-3)."""
    rng = np.random.default_rng(100 + seed)
    scene = far_triangle()
    for _ in range(8):
        point = rng.uniform(-1, 1, 3)
        normal = unit(rng.normal(size=3))
        kind = rng.integers(4)
        if kind == 0:
            angle = rng.uniform(0.01, math.pi)
            lamp = Sun(tuple(unit(rng.normal(size=3))), strength=2.0, angle=angle)
        elif kind == 1:
            centre = point + unit(rng.normal(size=3)) * rng.uniform(0.3, 3.0)
            lamp = PointLight(tuple(centre), 100.0, radius=rng.uniform(0.05, 0.25), soft_falloff=bool(rng.integers(2)))
        else:
            centre = point + unit(rng.normal(size=3)) * rng.uniform(0.4, 3.0)
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            spread = math.pi if rng.random() < 0.5 else rng.uniform(0.3, 3.0)
            lamp = AreaLight(tuple(centre), matrix=q, power=100.0, shape=("RECTANGLE", "ELLIPSE")[kind - 2],
                             size=rng.uniform(0.1, 0.5), size_y=rng.uniform(0.1, 0.5), spread=spread)
        native = lamp.native()[0]
        got = integrate(scene, point, normal, [lamp], 128)["irradiance"][0, 0]
        assert np.isfinite(got) and got >= 0
        if native.kind in (3, 4):
            expected = _area_reference(native, point, normal)
            assert got == pytest.approx(expected, rel=1e-3, abs=1e-6 * native.radiance[0]), (lamp, point, normal)
        else:
            if native.kind == 0:
                axis, cos_angle = native.direction, math.cos(native.radius)
            else:
                to = native.position - point
                d, r = np.linalg.norm(to), native.radius
                axis = to
                cos_angle = math.sqrt(1 - (r / d) ** 2) if native.kind == 1 else d / math.hypot(d, r)
            expected = native.radiance[0] * LR.cap_cosine_integral(axis, cos_angle, normal) / math.pi
            # (caps wider than 100 degrees are split into spherical triangles: a few 1e-6 then)
            assert got == pytest.approx(expected, rel=2e-5, abs=1e-12), (lamp, point, normal)
