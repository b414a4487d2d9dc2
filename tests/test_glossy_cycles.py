"""The glossy output against Cycles' Glossy bake (issue 29), on a model held out of the order rule's
calibration, and the shading's own arithmetic.

- Spot (../shared/models/spot.obj) under the sunset HDRI, a white GGX Glossy BSDF at roughness 0.4
  and 0.7, against the stored references of blend_scenes/glossy_references.py (8192 spp, 32 x 32):
  the glossy output as a bake computes it (the order the rule gives the material's roughness)
  within 3 % relative RMSE, the reference's noise taken out; and the error at every order from 2 to
  12 reported, falling to that level, with band 1 alone well above it at roughness 0.4 (the order
  rule is measured, not assumed: orders below the rule's are worse). Rough materials (0.8 and up)
  take band 1 and cost what irradiance costs: one core pass without the higher bands.
- A sun of no angle: its SH are E Y(d) exactly, so the output must be E q_N(n . d), the order's
  kernel: to 1e-9 at 3 and 10 bands, and to 1e-5 at 16, where the kernel's Legendre coefficients
  reach 1e9 (the polynomial is free below the horizon) and rounding in the sum over bands shows;
  and within the kernel's own error of Cycles' lobe E g(n . d).
"""
import math

import numpy as np
import pytest

from addon import glossy
from addon.core import Scene
from addon.lights import Sun
from tests import reference as ref

bpy = pytest.importorskip("bpy")

from blend_scenes import glossy_references as scenes  # noqa: E402
from tests import glossy_support as support  # noqa: E402

REPORTED = tuple(range(2, 13))


@pytest.mark.parametrize("roughness", scenes.ROUGHNESS)
def test_glossy_matches_cycles_on_the_held_out_model(models_dir, roughness, report_figure):
    if not scenes.reference_path(scenes.HELD_OUT, roughness).is_file():
        pytest.skip("no stored glossy references (python -m blend_scenes.glossy_references)")
    reference, noise = support.stored(scenes.HELD_OUT, roughness)
    ours = support.OurGlossy(scenes.HELD_OUT, roughness)
    assert ours.checksum == support.record(scenes.HELD_OUT, roughness)["geometry_checksum"], (
        "the glossy scene changed since its references were baked: python -m blend_scenes.glossy_references")
    image, mask, seconds, passes = ours.output()
    error = support.relative_error(image, mask, reference, noise)
    per_order = {n: support.relative_error(*ours.image(n), reference, noise) for n in REPORTED}
    line = (f"glossy, {scenes.HELD_OUT} roughness {roughness}: the rule's order {ours.rule_bands} -> "
            f"{100 * error:.2f} % relative RMSE against Cycles ({seconds:.1f} s); per order: "
            + ", ".join(f"{n}: {100 * e:.2f} %" for n, e in per_order.items()))
    print(line)
    report_figure(line)
    assert passes == [(ours.rule_bands, len(ours.prepared.positions))]
    assert error <= 0.03
    if ours.rule_bands <= max(REPORTED):
        assert per_order[ours.rule_bands] == pytest.approx(error, rel=1e-6, abs=1e-9)  # the same bands
    # The order matters: with band 1 alone the error is well above 3 % at both roughness values,
    # and it falls as bands are added up to the rule's order.
    assert per_order[2] > 0.04
    assert per_order[2] > per_order[3] > per_order[4]


def test_a_rough_material_costs_band_one(models_dir):
    assert glossy.bands_for(0.8) == 2 and glossy.bands_for(1.0) == 2
    scene = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    points, normals = np.zeros((4, 3)), np.tile([0.0, 0.0, 1.0], (4, 1))
    roughness = np.array([0.9, 0.9, 0.4, 0.4])
    scene.integrate(points, normals, outputs=("glossy",), roughness=roughness)
    assert scene.last_integration["sh_passes"] == [(2, 2), (glossy.bands_for(0.4), 2)]


@pytest.mark.parametrize("roughness, bands", [(0.7, 3), (0.4, 10), (0.3, 16)])
def test_a_sun_is_shaded_by_the_orders_kernel(roughness, bands):
    scene = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    d = np.array([0.4, -0.3, 0.8]) / np.linalg.norm([0.4, -0.3, 0.8])
    normals = np.array([[0.0, 0.0, 1.0], [0.3, -0.2, 0.9], [0.35, -0.3, 0.85]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    res = scene.integrate(np.zeros((3, 3)), normals, outputs=("glossy",), roughness=roughness, glossy_bands=bands,
                          environment=(0, 0, 0), lights=[Sun(direction=tuple(-d), strength=2.0)])
    t = normals @ d
    legendre = glossy.kernel_coefficients(roughness, bands) * (2 * np.arange(bands) + 1) / (4 * math.pi)
    kernel = np.polynomial.legendre.legval(t, legendre)                       # q_N(t)
    np.testing.assert_allclose(res["glossy"], 2.0 * kernel[:, None] * np.ones(3), rtol=1e-9 if bands <= 10 else 1e-5)
    # Against Cycles' lobe itself: within the kernel's error relative to the lobe's peak.
    error = glossy.kernel_error(roughness, bands)
    peak = float(glossy.lobe(1.0, roughness))
    assert np.all(np.abs(res["glossy"][:, 0] - 2.0 * glossy.lobe(t, roughness)) <= 2.0 * peak * max(4 * error, 1e-3))
