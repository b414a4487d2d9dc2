"""Engine layouts of the SH output (--sh-layout, addon/sh_layouts.py), each evaluated the engine's way.

The engines' formulas are written out here from their published shader code, not from the add-on:

- Unity (UnityCG.cginc ShadeSH9, SRP EntityLighting.hlsl SampleSH9, with the packing of
  SphericalHarmonicsL2 into unity_SHAr..SHC as the SRP's SphericalHarmonicMath.PackCoefficients
  does): SHA = (C3, C1, C2, C0 - C6), SHB = (C4, C5, 3 C6, C7), SHC = C8; E/pi =
  SHA . (n, 1) + SHB . (xy, yz, zz, zx) + SHC (x^2 - y^2).
- Unreal (SHCommon.ush): DotSH3(SH, CalcDiffuseTransferSH3(N, 1)) / PI, SHBasisFunction3 with the
  constants 0.282095, 0.488603, 1.092548, 0.315392, 0.546274 and their signs, the transfer scaled by
  2 pi / (1 + e), 2 pi / (2 + e), e 2 pi / (3 + 4e + e^2) for e = 1.
- Godot (scene_forward_clustered.glsl, 4.3+): L0 + 4 L0 (d_n1 n.y + d_0 n.z + d_p1 n.x) with
  d = (packed - 0.5) * 2, exposure normalisation 1.

Each is compared with our irradiance (E/pi at the bake normal, from the moments) in the engine's
axes; and a single sun (a delta: its radiance SH is E Y(d)) checks the engine coefficients beyond
the first against the engine's own convention, including the axes.
"""
import math

import numpy as np
import pytest

from addon import sh_layouts
from addon.core import Scene
from addon.lights import PointLight, Sun
from tests import reference as ref
from tests import sh_reference as shr

# Unity's kNormalizationConstants (SphericalHarmonicMath.cs: c0 = 1 / (2 sqrt pi), c1 = sqrt(3 / pi) / 3,
# c2 = sqrt(15 / pi) / 8, c3 = sqrt(5 / pi) / 16, c4 = sqrt(15 / pi) / 16), with their signs.
UNITY_CONSTANTS = np.array([0.28209479177387814347, -0.32573500793527994772, 0.32573500793527994772,
                            -0.32573500793527994772, 0.27313710764801976764, -0.27313710764801976764,
                            0.07884789131313000151, -0.27313710764801976764, 0.13656855382400988382])
UNITY_AXES = np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])    # Unity (x, y, z) = Blender (-x, z, -y)
UNREAL_AXES = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, 1.0]])    # Unreal (x, y, z) = Blender (x, -y, z)
GODOT_AXES = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])     # Godot (x, y, z) = Blender (x, z, -y)


def unity_shade_sh9(c, n):
    """(Q, 3) from SphericalHarmonicsL2 coefficients (Q, 3, 9) at normals (Q, 3), Unity's way."""
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    sha = np.stack([c[..., 3], c[..., 1], c[..., 2], c[..., 0] - c[..., 6]], -1)
    shb = np.stack([c[..., 4], c[..., 5], 3 * c[..., 6], c[..., 7]], -1)
    a = np.stack([x, y, z, np.ones_like(x)], -1)
    b = np.stack([x * y, y * z, z * z, z * x], -1)
    return (np.einsum("qck,qk->qc", sha, a) + np.einsum("qck,qk->qc", shb, b) + c[..., 8] * (x * x - y * y)[:, None])


def unreal_basis(n):
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    return np.stack([np.full_like(x, 0.282095), -0.488603 * y, 0.488603 * z, -0.488603 * x, 1.092548 * x * y,
                     -1.092548 * y * z, 0.315392 * (3 * z * z - 1), -1.092548 * x * z, 0.546274 * (x * x - y * y)], -1)


def unreal_irradiance(v, n, exponent=1.0):
    transfer = unreal_basis(n)
    l0, l1 = 2 * math.pi / (1 + exponent), 2 * math.pi / (2 + exponent)
    l2 = exponent * 2 * math.pi / (3 + 4 * exponent + exponent * exponent)
    transfer = transfer * np.array([l0, l1, l1, l1, l2, l2, l2, l2, l2])
    return np.einsum("qck,qk->qc", v, transfer) / math.pi


def godot_ambient(layers, n):
    l0 = layers[..., 0]
    d = (layers[..., 1:] - 0.5) * 2.0
    return l0 + 4 * l0 * (d[..., 0] * n[:, 1, None] + d[..., 1] * n[:, 2, None] + d[..., 2] * n[:, 0, None])


@pytest.fixture(scope="module")
def lit_scene():
    """A sphere and a wall over a floor, a bright disc sky and two lamps; points on the floor."""
    vertices, faces = ref.merge(ref.uv_sphere(0.6, [0.5, 0.2, 1.0], 24, 12),
                                ref.quad([-2, -1.0, -0.2], [4, 0, 0], [0, 0.4, 2.5]),
                                ref.quad([-4, -4, -0.5], [8, 0, 0], [0, 8, 0]))
    rng = np.random.default_rng(7)
    points = rng.uniform(-1.5, 1.5, (60, 3)) * [1, 1, 0.1]
    normals = rng.normal(size=(60, 3)) * [0.4, 0.4, 0] + [0, 0, 1]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    disc = ref.disc_environment(64, 128, [0.3, 0.2, 0.9], math.radians(12), [30.0, 25.0, 20.0], [0.2, 0.3, 0.5])
    lamps = [Sun(direction=(0.3, -0.4, -1.0), strength=2.0, angle=math.radians(3)),
             PointLight(position=(-0.8, 0.9, 1.5), power=200.0, radius=0.3)]
    return Scene(vertices, faces), points, normals, disc, lamps


@pytest.mark.parametrize("layout", ["UNITY", "UNREAL", "GODOT"])
def test_the_engines_evaluation_is_our_irradiance(lit_scene, layout):
    scene, points, normals, disc, lamps = lit_scene
    bands = sh_layouts.BANDS[layout]
    res = scene.integrate(points, normals, outputs=("sh", "irradiance"), sh_bands=bands, resolution=64,
                          environment=disc, lights=lamps, sh_layout=layout)
    if layout == "UNITY":
        evaluated = unity_shade_sh9(res["sh"], normals @ UNITY_AXES.T)
    elif layout == "UNREAL":
        evaluated = unreal_irradiance(res["sh"], normals @ UNREAL_AXES.T)
    else:
        evaluated = godot_ambient(res["sh"], normals @ GODOT_AXES.T)
        assert np.all((res["sh"][..., 1:] >= 0) & (res["sh"][..., 1:] <= 1)), "the packing never clips"
    # Unreal's shader writes its constants to six digits (float precision): 2e-6 relative.
    np.testing.assert_allclose(evaluated, res["irradiance"], rtol=1e-5 if layout == "UNREAL" else 1e-9, atol=1e-12)
    # The engine's own L2 (L1) convolution of the same radiance, without the correction at the
    # normal, is off by up to 0.094 (0.25) of the visible radiance: the correction is needed.
    plain = scene.integrate(points, normals, outputs=("sh",), sh_bands=bands, resolution=64, environment=disc,
                            lights=lamps)["sh"]
    factors = np.repeat(sh_layouts.COSINE[:bands], [2 * b + 1 for b in range(bands)]) / math.pi
    uncorrected = np.einsum("k,qk,qck->qc", factors, shr.real_sh(bands, normals), plain)
    worst = float(np.abs(uncorrected / res["irradiance"] - 1).max())
    print(f"{layout}: the engine's uncorrected {'L2' if bands == 3 else 'L1'} convolution is off by up to "
          f"{100 * worst:.1f} % at the normals")
    assert worst > 1e-3


@pytest.mark.parametrize("layout", ["UNITY", "UNREAL", "GODOT"])
def test_a_sun_lands_where_the_engine_puts_it(layout):
    scene = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    d = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    normals = np.array([[0.0, 0.0, 1.0], [0.2, -0.1, 1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    bands = sh_layouts.BANDS[layout]
    res = scene.integrate(np.zeros((2, 3)), normals, outputs=("sh", "irradiance"), sh_bands=bands,
                          environment=(0, 0, 0), lights=[Sun(direction=tuple(-d), strength=3.0)], sh_layout=layout)
    if layout == "GODOT":
        l0, direction = res["sh"][..., 0], (res["sh"][..., 1:] - 0.5) * 2 * 4 * res["sh"][..., :1]
        d_godot = GODOT_AXES @ d
        expected = np.array([d_godot[1], d_godot[2], d_godot[0]])        # (n.y, n.z, n.x) terms
        np.testing.assert_allclose(direction / np.linalg.norm(direction, axis=-1, keepdims=True),
                                   np.broadcast_to(expected, direction.shape), atol=1e-12)
        assert np.all(l0 > 0)
        return
    axes = UNITY_AXES if layout == "UNITY" else UNREAL_AXES
    radiance_sh = 3.0 * shr.real_sh(3, axes @ d)                          # a delta: E Y_lm(d) in the engine's axes
    expected = radiance_sh * (UNITY_CONSTANTS if layout == "UNITY" else 1.0)
    np.testing.assert_allclose(res["sh"][:, :, 1:], np.broadcast_to(expected[1:], (2, 3, 8)), atol=1e-12)


def test_an_open_sky_needs_no_correction():
    # Under a uniform sky with nothing in the way the engines' clamped-cosine L2 is exact: the first
    # coefficient is the engine's own.
    scene = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    n = np.array([[0.2, 0.3, 1.0]]) / np.linalg.norm([0.2, 0.3, 1.0])
    plain = scene.integrate([[0, 0, 0]], n, outputs=("sh",), sh_bands=3, environment=(1.0, 0.5, 0.25))["sh"]
    unity = scene.integrate([[0, 0, 0]], n, outputs=("sh",), sh_bands=3, environment=(1.0, 0.5, 0.25),
                            sh_layout="UNITY")["sh"]
    unreal = scene.integrate([[0, 0, 0]], n, outputs=("sh",), sh_bands=3, environment=(1.0, 0.5, 0.25),
                             sh_layout="UNREAL")["sh"]
    np.testing.assert_allclose(unity[..., 0], UNITY_CONSTANTS[0] * plain[..., 0], rtol=1e-12)
    np.testing.assert_allclose(unreal[..., 0], plain[..., 0], rtol=1e-12)
    np.testing.assert_allclose(unity_shade_sh9(unity, n @ UNITY_AXES.T), [[1.0, 0.5, 0.25]], rtol=1e-12)


def test_a_layout_needs_its_order():
    scene = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    for layout, bands in (("UNITY", 2), ("UNREAL", 4), ("GODOT", 3)):
        with pytest.raises(ValueError, match=f"order {sh_layouts.BANDS[layout]}"):
            scene.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("sh",), sh_bands=bands, sh_layout=layout)
    with pytest.raises(ValueError, match="sh_layout"):
        scene.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("sh",), sh_layout="FROSTBITE")
