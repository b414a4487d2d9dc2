"""The Embree sampling baseline of the accuracy benchmark is itself correct (closed forms)."""
import numpy as np
import pytest

pytest.importorskip("embreex")

from tests import reference as ref  # noqa: E402
from tests.benchmarks.embree_sampler import EmbreeSampler  # noqa: E402


def test_open_sky_and_sphere_over_plane():
    vertices, faces = ref.merge(ref.uv_sphere(1.0, [0, 0, 2], 128, 64), ref.quad([-9, -9, -1], [18, 0, 0], [0, 18, 0]))
    sampler = EmbreeSampler(vertices, faces)
    x = np.linspace(0, 3, 7)
    points = np.stack([x, np.zeros_like(x), np.zeros_like(x)], 1)
    normals = np.tile([0.0, 0, 1], (len(x), 1))
    ao = sampler.ao(points, normals, samples=4096)
    np.testing.assert_allclose(ao, ref.sphere_over_plane_ao(1.0, 2.0, x), atol=0.01)
    irradiance = sampler.irradiance(points, normals, samples=1024, environment=(0.5, 1.0, 2.0))
    np.testing.assert_allclose(irradiance[:, 2] / 2.0, ref.sphere_over_plane_ao(1.0, 2.0, x), atol=0.02)
    up = sampler.ao(np.array([[0.0, 0, 3.5]]), np.array([[0.0, 0, 1]]), samples=256)
    assert up[0] == 1.0


def test_parallel_sampler_equals_the_serial_one():
    from tests.benchmarks.embree_sampler import ParallelEmbree

    vertices, faces = ref.merge(ref.uv_sphere(1.0, [0, 0, 2], 32, 16), ref.quad([-9, -9, -1], [18, 0, 0], [0, 18, 0]))
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50), np.full(50, -1.0)])
    normals = np.tile([0.0, 0, 1], (50, 1))
    serial = EmbreeSampler(vertices, faces)
    with ParallelEmbree(vertices, faces, processes=2) as parallel:
        ao = parallel.ao(points, normals, samples=64, seed=3)
        assert parallel.build_seconds > 0 and parallel.cpu_seconds > 0
    # Chunk i is seeded seed + i, so rerun the serial sampler chunk by chunk.
    parts = np.array_split(np.arange(50), 4 * 2)
    expected = np.concatenate([serial.ao(points[p], normals[p], 64, seed=3 + i) for i, p in enumerate(parts)])
    np.testing.assert_array_equal(ao, expected)


def test_lamp_sampling_matches_closed_forms():
    """Next-event estimation of lamps: a point lamp over a plane, Lambert's square, a sun's cap."""
    import math

    from addon.lights import AreaLight, PointLight, Sun, native_lights
    from tests import lamp_reference as LR

    vertices, faces = ref.quad([-9, -9, -5], [18, 0, 0], [0, 18, 0])  # out of the way
    sampler = EmbreeSampler(vertices, faces)
    points = np.array([[0.0, 0, 0], [0.7, -0.3, 0]])
    normals = np.tile([0.0, 0, 1], (2, 1))
    (point,) = native_lights([PointLight((0, 0, 2), power=100.0)])
    np.testing.assert_allclose(sampler.lights(points, normals, [point], 1)[:, 0],
                               100 * 2 / np.linalg.norm([0, 0, 2] - points, axis=1) ** 3 / (4 * math.pi ** 2),
                               rtol=1e-9)
    (area,) = native_lights([AreaLight((0, 0, 2), power=100.0)])
    corners = np.array([[-0.5, -0.5, 2], [0.5, -0.5, 2], [0.5, 0.5, 2], [-0.5, 0.5, 2]])
    got = sampler.lights(points, normals, [area], 4096)[:, 0]
    for value, p in zip(got, points):
        assert value == pytest.approx(100 / math.pi * LR.polygon_moments(corners, p)[1][2] / math.pi, rel=2e-3)
    (sun,) = native_lights([Sun((0.3, 0, -1), 3.0, math.radians(20))])
    expected = sun.radiance[0] * LR.cap_cosine_integral(sun.direction, math.cos(sun.radius), (0, 0, 1)) / math.pi
    assert sampler.lights(points[:1], normals[:1], [sun], 4096)[0, 0] == pytest.approx(expected, rel=2e-3)
    # A point lamp with a radius: the disk facing the point (soft falloff) and the sphere.
    for soft, cos_angle in ((True, 2 / math.hypot(2, 0.5)), (False, math.sqrt(1 - 0.25 / 4))):
        (lamp,) = native_lights([PointLight((0, 0, 2), 100.0, radius=0.5, soft_falloff=soft)])
        expected = lamp.radiance[0] * LR.cap_cosine_integral((0, 0, 1), cos_angle, (0, 0, 1)) / math.pi
        assert sampler.lights(points[:1], normals[:1], [lamp], 4096)[0, 0] == pytest.approx(expected, rel=2e-3)
