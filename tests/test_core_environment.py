"""Textured environments: summed-area tables in the world frame against brute-force ray casting."""
import math

import numpy as np
import pytest

from addon.core import SH_Y00, SH_Y1, Scene
from tests import reference as ref

RADIANCE = ("irradiance", "vector_irradiance", "sh1")


@pytest.fixture(scope="module")
def occluded_scene():
    # A sphere and a wall partly hiding the sky, over a ground quad below the points.
    return ref.merge(ref.uv_sphere(0.7, [0.8, 0.3, 1.4], 24, 12), ref.quad([-2, -1.2, -0.2], [4, 0, 0], [0, 0.3, 2.5]),
                     ref.quad([-5, -5, -0.5], [10, 0, 0], [0, 10, 0]))


@pytest.fixture(scope="module")
def disc_map():
    # A bright, coloured 12-degree disc (a "sun") on a dim blue-grey sky: all-frequency lighting.
    return ref.disc_environment(256, 512, [0.3, 0.2, 0.9], math.radians(12), inside=[40.0, 30.0, 20.0],
                                outside=[0.2, 0.3, 0.5])


def test_bright_disc_matches_ray_casting(occluded_scene, disc_map):
    vertices, faces = occluded_scene
    scene = Scene(vertices, faces)
    rng = np.random.default_rng(4)
    points = np.column_stack([rng.uniform(-1, 1.5, 8), rng.uniform(-1, 1.5, 8), rng.uniform(0, 0.4, 8)])
    normals = rng.normal(size=(8, 3)) * [0.5, 0.5, 0.0] + [0, 0, 1]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    res = scene.integrate(points, normals, outputs=RADIANCE, resolution=512, environment=disc_map)
    for i in range(len(points)):
        moment0, moment1 = ref.reference_radiance_moments(vertices, faces, points[i], normals[i], disc_map, strata=320)
        expected_irradiance = moment1 @ normals[i] / math.pi
        # 1 % of each quantity's largest channel (the sun dominates, so this is a relative bound).
        np.testing.assert_allclose(res["irradiance"][i], expected_irradiance,
                                   atol=0.01 * np.abs(expected_irradiance).max(), err_msg=f"point {i}")
        np.testing.assert_allclose(res["vector_irradiance"][i], moment1, atol=0.01 * np.abs(moment1).max(),
                                   err_msg=f"point {i}")
        np.testing.assert_allclose(res["sh1"][i, :, 0], SH_Y00 * moment0, atol=0.01 * SH_Y00 * np.abs(moment0).max(),
                                   err_msg=f"point {i}")


def test_irradiance_is_n_dot_vector_irradiance(occluded_scene, disc_map):
    scene = Scene(*occluded_scene)
    rng = np.random.default_rng(5)
    points = rng.uniform(-1, 1, (20, 3)) * [1, 1, 0.2]
    normals = rng.normal(size=(20, 3)) + [0, 0, 1.5]
    res = scene.integrate(points, normals, outputs=RADIANCE, resolution=128, environment=disc_map)
    n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    np.testing.assert_allclose(res["irradiance"], np.einsum("qcj,qj->qc", res["vector_irradiance"], n) / math.pi,
                               rtol=1e-12, atol=1e-12)
    # Band-1 SH and vector irradiance are the same three numbers (Appendix A): E = n . v.
    v_from_sh = np.stack([-res["sh1"][..., 3], -res["sh1"][..., 1], res["sh1"][..., 2]], -1) / SH_Y1
    np.testing.assert_allclose(v_from_sh, res["vector_irradiance"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("resolution", [64, 256])
def test_uniform_map_equals_closed_form_path(occluded_scene, resolution):
    scene = Scene(*occluded_scene)
    rng = np.random.default_rng(6)
    points = rng.uniform(-1, 1, (30, 3)) * [1, 1, 0.3]
    normals = rng.normal(size=(30, 3)) + [0, 0, 1.0]
    colour = np.array([0.5, 1.0, 2.0], np.float32)
    uniform_map = np.broadcast_to(colour, (32, 64, 3)).copy()
    tables = scene.integrate(points, normals, outputs=RADIANCE, resolution=resolution, environment=uniform_map)
    closed = scene.integrate(points, normals, outputs=RADIANCE, resolution=resolution, environment=tuple(colour))
    # Two discretisations of the same integral (world-frame and tangent-frame isolines).
    tolerance = {64: 0.012, 256: 0.0015}[resolution]
    for name in RADIANCE:
        np.testing.assert_allclose(tables[name], closed[name], atol=tolerance * math.pi * colour.max(), err_msg=name)


def test_constant_map_open_sky_is_exact_per_channel():
    # No occluder above: the tables integrate the hemisphere of a constant map; with the horizon
    # applied analytically the result is exact up to the u discretisation.
    scene = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    colour = np.array([1.0, 2.0, 3.0], np.float32)
    res = scene.integrate([[0, 0, 0]], [[0.1, 0.2, 1.0]], outputs=("irradiance",), resolution=512,
                          environment=np.broadcast_to(colour, (8, 16, 3)).copy())
    np.testing.assert_allclose(res["irradiance"][0], colour, rtol=2e-5)


def test_ao_does_not_need_the_map(occluded_scene, disc_map):
    scene = Scene(*occluded_scene)
    points, normals = [[0.1, 0.2, 0.1]], [[0, 0, 1]]
    with_map = scene.integrate(points, normals, outputs=("ao",), environment=disc_map)
    without = scene.integrate(points, normals, outputs=("ao",))
    assert scene.last_integration["path"] == "tangent-frame closed form"
    np.testing.assert_array_equal(with_map["ao"], without["ao"])
