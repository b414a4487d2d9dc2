"""Higher SH bands against closed forms and independent references (issue 29).

- the unoccluded hemisphere (Funk-Hecke), every band up to 15, exactly;
- a plane at a known angle (the lune) and tilted polygons: tests/test_core_exact_strips.py;
- spherical caps: a sun of 20 degrees and a sphere lamp (the lamp lines) against Funk-Hecke to
  1e-9, and a sphere hiding a cap of the sky against the exact reference (exact_sh);
- the world frame of the textured path against its isoline-level reference, a constant map
  against the colour times the visibility bands, and a bright disc against ray casting;
- orthonormality under the integrator: both hemispheres of a point add up to the sphere's
  integral sqrt(4 pi) delta_l0, and the per-band energy of an open hemisphere is Funk-Hecke's;
- sh_bands = 2 is sh1 bit for bit, and so are the first four coefficients of any order under an
  environment map (a uniform world's take the exact strip rule: close to sh1, not equal);
- results identical for 1 and 2 threads; an enclosed point sees nothing; bad input is refused.
"""
import math

import numpy as np
import pytest

from addon.core import Scene
from addon.lights import PointLight, Sun
from tests import reference as ref
from tests import sh_reference as shr


def funk_hecke(bands, normal, kernel):
    """Integral of kernel(n . omega) Y_lm over the sphere for every (l, m): lambda_l Y_lm(n)."""
    t, w = np.polynomial.legendre.leggauss(64)
    t, w = 0.5 * (t + 1.0), 0.5 * w                                        # [0, 1]: the hemisphere
    factors = [2 * math.pi * float(w @ (kernel(t) * np.polynomial.legendre.Legendre.basis(b)(t)))
               for b in range(bands)]
    return np.repeat(factors, [2 * b + 1 for b in range(bands)]) * shr.real_sh(bands, normal)


def per_band_max(errors, bands):
    return [float(np.abs(errors[..., b * b:(b + 1) ** 2]).max()) for b in range(bands)]


@pytest.fixture(scope="module")
def far_ground():
    return Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))


def unit_normals(rng, count):
    n = rng.normal(size=(count, 3))
    n[:, 2] = np.abs(n[:, 2]) + 0.5
    return n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.mark.parametrize("resolution", [16, 256])
def test_open_hemisphere_is_exact_for_every_band(far_ground, resolution):
    rng = np.random.default_rng(29)
    normals = unit_normals(rng, 12)
    points = rng.uniform(-1, 1, (12, 3))
    res = far_ground.integrate(points, normals, outputs=("transfer", "sh"), sh_bands=16, resolution=resolution,
                               environment=(0.25, 0.5, 2.0))
    cosine = far_ground.integrate(points, normals, outputs=("transfer_cosine",), sh_bands=15, resolution=resolution)
    expected = funk_hecke(16, normals, np.ones_like)
    expected_cosine = funk_hecke(15, normals, lambda t: t)
    errors = per_band_max(res["transfer"] - expected, 16)
    cosine_errors = per_band_max(cosine["transfer_cosine"] - expected_cosine, 15)
    print(f"K = {resolution}: max error per band, transfer", [f"{e:.1e}" for e in errors])
    print(f"K = {resolution}: max error per band, transfer_cosine", [f"{e:.1e}" for e in cosine_errors])
    assert max(errors) < 1e-12 and max(cosine_errors) < 1e-12
    np.testing.assert_allclose(res["sh"], np.array([0.25, 0.5, 2.0])[None, :, None] * res["transfer"][:, None, :],
                               rtol=1e-15, atol=0)


def test_sh_of_two_bands_is_sh1_bit_for_bit(far_ground):
    rng = np.random.default_rng(3)
    scene = Scene(*ref.merge(ref.uv_sphere(0.5, [0.2, 0.1, 1.0], 24, 12),
                             ref.quad([-3, -3, -0.5], [6, 0, 0], [0, 6, 0])))
    points = rng.uniform(-1, 1, (200, 3)) * [1, 1, 0.2]
    normals = unit_normals(rng, 200)
    disc = ref.disc_environment(32, 64, [0.3, 0.2, 0.9], math.radians(15), [20, 15, 10], [0.2, 0.3, 0.5])
    lamps = [Sun(direction=(-0.2, 0.1, -1.0), strength=2.0, angle=math.radians(5)),
             PointLight(position=(0.5, -0.5, 2.0), power=300.0, radius=0.2)]
    for environment in (None, (0.5, 1.0, 2.0), disc):
        for lights in (None, lamps):
            two = scene.integrate(points, normals, outputs=("sh", "sh1"), sh_bands=2, resolution=32,
                                  environment=environment, lights=lights)
            four = scene.integrate(points, normals, outputs=("sh",), sh_bands=4, resolution=32,
                                   environment=environment, lights=lights)
            assert np.array_equal(two["sh"], two["sh1"])
            if environment is disc:
                assert np.array_equal(four["sh"][..., :4], two["sh1"])
            else:  # the exact strip rule against sh1's: the default rule's error at K = 32
                assert 0 < np.abs(four["sh"][..., :4] - two["sh1"]).max() < 2e-2 * np.abs(two["sh1"]).max()


@pytest.mark.parametrize("lamp", ["sun", "sphere"])
def test_spherical_cap_of_a_lamp_matches_funk_hecke(far_ground, lamp):
    d = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    if lamp == "sun":
        light, cos_half = Sun(direction=tuple(-d), strength=3.0, angle=math.radians(20)), math.cos(math.radians(10))
    else:
        light, cos_half = PointLight(position=tuple(2.0 * d), power=100.0, radius=0.5, soft_falloff=False), \
            math.sqrt(1.0 - 0.25 ** 2)
    res = far_ground.integrate([[0, 0, 0]], [[0, 0, 1.0]], outputs=("sh",), sh_bands=8, environment=(0, 0, 0),
                               lights=[light], light_lines=64)
    cap = shr.cap_sh(8, d, cos_half)
    ratio = res["sh"][0, 0] / res["sh"][0, 0, 0]
    errors = per_band_max(ratio - cap / cap[0], 8)
    print(f"{lamp} cap, max relative error per band:", [f"{e:.1e}" for e in errors])
    assert max(errors) < 1e-9
    # The per-band energy does not depend on the axes or the signs.
    np.testing.assert_allclose(shr.band_energy(ratio, 8), shr.band_energy(cap / cap[0], 8), rtol=1e-9)


def test_a_sphere_hiding_part_of_the_sky_matches_the_exact_reference():
    vertices, faces = ref.merge(ref.uv_sphere(0.3, [0.35, -0.2, 0.8], 24, 12),
                                ref.quad([-3, -3, -0.5], [6, 0, 0], [0, 6, 0]))
    scene = Scene(vertices, faces)
    n = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    res = scene.integrate([[0.0, 0.0, 0.0]], [n], outputs=("transfer",), sh_bands=5, resolution=48)
    expected = shr.exact_sh(vertices, faces, [0, 0, 0], n, 5)
    assert np.abs(res["transfer"][0] - expected).max() < 1e-9


def test_world_frame_matches_its_isoline_reference_and_a_constant_map_its_colour():
    vertices, faces, _ = shr.roof(35.0, 0.4, size=1e3)
    vertices, faces = ref.merge((vertices, faces), ref.uv_sphere(0.2, [0.4, 0.1, 0.3], 16, 8))
    scene = Scene(vertices, faces)
    n = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    colour = np.array([0.5, 1.0, 0.25], np.float32)
    res = scene.integrate([[0.0, 0.0, 0.0]], [n], outputs=("transfer", "sh"), sh_bands=5, resolution=32,
                          environment=np.broadcast_to(colour, (16, 32, 3)).copy())
    expected = shr.isoline_sh(vertices, faces, [0, 0, 0], n, 32, 5, frame="world")
    assert np.abs(res["transfer"][0, 4:] - expected).max() < 1e-9
    np.testing.assert_allclose(res["sh"][0], colour[:, None] * res["transfer"][0][None, :], rtol=1e-12, atol=1e-15)


def test_bright_disc_matches_ray_casting():
    vertices, faces = ref.merge(ref.uv_sphere(0.7, [0.8, 0.3, 1.4], 24, 12),
                                ref.quad([-5, -5, -0.5], [10, 0, 0], [0, 10, 0]))
    scene = Scene(vertices, faces)
    disc = ref.disc_environment(256, 512, [0.3, 0.2, 0.9], math.radians(12), [40.0, 30.0, 20.0], [0.2, 0.3, 0.5])
    points = np.array([[0.1, 0.0, 0.0], [1.0, 0.6, 0.1], [-0.4, 0.8, 0.2]])
    normals = np.array([[0.0, 0.0, 1.0], [0.3, -0.2, 1.0], [-0.2, 0.1, 1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    res = scene.integrate(points, normals, outputs=("sh",), sh_bands=4, resolution=512, environment=disc)
    for i in range(len(points)):
        dirs, weight = ref.stratified_hemisphere(normals[i], 320)
        visible = ~ref.occluded(vertices, faces, points[i], dirs)
        radiance = ref.equirect_lookup(disc, dirs)
        expected = weight * np.einsum("pc,pk->ck", radiance * visible[:, None], shr.real_sh(4, dirs))
        np.testing.assert_allclose(res["sh"][i], expected, atol=0.01 * np.abs(expected).max(), err_msg=f"point {i}")


def test_orthonormality_under_the_integrator(far_ground):
    rng = np.random.default_rng(5)
    normals = unit_normals(rng, 6)
    # In the quad's plane, beside it: it is seen edge on, so both hemispheres are open.
    points = np.column_stack([rng.uniform(3, 9, 6) * rng.choice([-1, 1], 6), rng.uniform(-9, 9, 6), np.full(6, -50.0)])
    up = far_ground.integrate(points, normals, outputs=("transfer",), sh_bands=12, resolution=24)["transfer"]
    down = far_ground.integrate(points, -normals, outputs=("transfer",), sh_bands=12, resolution=24)["transfer"]
    whole = up + down
    expected = np.zeros_like(whole)
    expected[:, 0] = math.sqrt(4 * math.pi)  # the integral of Y_lm over the sphere: sqrt(4 pi) delta_l0
    np.testing.assert_allclose(whole, expected, atol=1e-12)
    # Per band, sum_m c_lm^2 = lambda_l^2 (2l + 1) / (4 pi) (addition theorem), lambda_l = 2 pi int_0^1 P_l.
    energy = shr.band_energy(up, 12)
    lam = np.array([shr.cap_factor(b, 0.0) for b in range(12)])
    per_band = lam ** 2 * (2 * np.arange(12) + 1) / (4 * math.pi)
    np.testing.assert_allclose(energy, np.broadcast_to(per_band, energy.shape), rtol=1e-12, atol=1e-14)
    assert np.all(np.cumsum(energy, axis=1) <= 2 * math.pi + 1e-12)  # Parseval: the hemisphere's 2 pi


def test_threads_do_not_change_any_band():
    scene = Scene(*ref.merge(ref.uv_sphere(0.5, [0.2, 0.1, 1.0], 24, 12),
                             ref.quad([-3, -3, -0.5], [6, 0, 0], [0, 6, 0])))
    rng = np.random.default_rng(11)
    points = rng.uniform(-1, 1, (400, 3)) * [1, 1, 0.2]
    normals = unit_normals(rng, 400)
    lamps = [Sun(direction=(-0.2, 0.1, -1.0), strength=2.0, angle=0.2)]
    disc = ref.disc_environment(32, 64, [0.3, 0.2, 0.9], math.radians(15), [20, 15, 10], [0.2, 0.3, 0.5])
    for environment in (None, disc):
        one = scene.integrate(points, normals, outputs=("sh", "transfer_cosine"), sh_bands=5, resolution=48,
                              threads=1, lights=lamps, environment=environment)
        two = scene.integrate(points, normals, outputs=("sh", "transfer_cosine"), sh_bands=5, resolution=48,
                              threads=2, lights=lamps, environment=environment)
        for name in one:
            assert np.array_equal(one[name], two[name]), name


def test_an_enclosed_point_sees_no_band():
    scene = Scene(*ref.box([-1, -1, -1], [1, 1, 1]))
    res = scene.integrate([[0.1, 0.2, 0.3]], [[0, 0.3, 1.0]], outputs=("transfer", "transfer_cosine", "sh"),
                          sh_bands=6, resolution=32, lights=[Sun(strength=3.0, angle=0.3)])
    for name, values in res.items():
        assert np.array_equal(values, np.zeros_like(values)), name


def test_bad_orders_are_refused(far_ground):
    for bands in (1, 17, 2.5, True):
        with pytest.raises(ValueError, match="sh_bands"):
            far_ground.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("sh",), sh_bands=bands)
    with pytest.raises(ValueError, match="transfer_cosine"):
        far_ground.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("transfer_cosine",), sh_bands=16)
    with pytest.raises(ValueError, match="roughness"):
        far_ground.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("glossy",))
    with pytest.raises(ValueError, match="roughness"):
        far_ground.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("glossy",), roughness=1.5)


def test_a_session_integrates_sh_orders_glossy_and_moments_as_one_call_does():
    """The SH bands beyond 1 and glossy's per-point orders (one integrator per order, opened on
    first use) go through a session (Scene.session, what a streamed bake's tiles use) as through
    one integrate() call over all the points, bit for bit, moments included."""
    rng = np.random.default_rng(7)
    g = np.linspace(-1.0, 1.0, 9)
    x, y = np.meshgrid(g, g)
    vertices = np.stack([x, y, 0.3 * np.sin(3 * x) * np.cos(2 * y)], -1).reshape(-1, 3)
    quads = [(j * 9 + i, j * 9 + i + 1, (j + 1) * 9 + i + 1, (j + 1) * 9 + i) for j in range(8) for i in range(8)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int64)
    points = np.column_stack([rng.uniform(-0.9, 0.9, (600, 2)), rng.uniform(0.35, 0.6, 600)])
    normals = unit_normals(rng, 600)
    roughness = np.linspace(0.35, 1.0, 600)  # several glossy orders among the points
    arguments = dict(outputs=("ao", "transfer", "glossy"), resolution=16, sh_bands=3, max_distance=0.5,
                     environment=np.ones((4, 8, 3), np.float32), threads=2)
    box = (points.min(axis=0), points.max(axis=0))
    with Scene(vertices, triangles) as scene:
        whole = scene.integrate(points, normals, roughness=roughness, return_moments=True, **arguments)
        orders = {bands for bands, _ in scene.last_integration["sh_passes"]}
        assert len(orders) > 2, orders
        with scene.session(**arguments, points_within=box) as session:
            cuts = [0, 11, 400, 600]
            parts = [session.integrate(points[a:b], normals[a:b], roughness=roughness[a:b], return_moments=True)
                     for a, b in zip(cuts[:-1], cuts[1:])]
            assert session.last_integration["passes"] == scene.last_integration["passes"]
    for name in arguments["outputs"]:
        assert np.array_equal(np.concatenate([p[name] for p in parts]), whole[name]), name
        assert np.array_equal(np.concatenate([p["moments"][name].solid_angle for p in parts]),
                              whole["moments"][name].solid_angle), name
