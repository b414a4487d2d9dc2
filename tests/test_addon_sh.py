"""SH of order 3 and the PRT transfer vectors through the bake engine (pip bpy): images, colour
attributes and OpenEXR channels of a lone plane under a uniform sky, against the closed forms of
an open hemisphere about +z (only the zonal coefficients are not zero):

- transfer, the integral of H Y_lm: sqrt(pi), sqrt(3 pi) / 2, 0 for l = 0, 1, 2;
- transfer_cosine, the integral of H cos Y_lm: sqrt(pi) / 2, sqrt(pi / 3), sqrt(5 pi) / 8;
- sh, the sky's radiance times transfer, per colour channel;
- glossy, per material: the sky's radiance times 2 pi times the integral over t in [0, 1] of the GGX
  lobe seen along the normal (glossy.lobe, measured against Cycles in test_cycles_conventions.py),
  at every order the material's roughness gets (the least-squares kernel keeps the lobe's mean).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import exr, glossy  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.outputs import REGISTRY  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes.glossy_references import glossy_material  # noqa: E402
from tests.addon_support import attribute_values, blank, image_pixels, select_only, uniform_world  # noqa: E402

__all__ = ["blank"]  # the fixture, imported for pytest

COLOUR = np.array([0.8, 0.6, 0.4])
NAMES = ("L00", "L1m1", "L10", "L11", "L2m2", "L2m1", "L20", "L21", "L22")   # Sloan's order, m = -l .. l
OPEN = {"transfer": np.array([math.sqrt(math.pi), 0, math.sqrt(3 * math.pi) / 2, 0, 0, 0, 0, 0, 0]),
        "transfer_cosine": np.array([math.sqrt(math.pi) / 2, 0, math.sqrt(math.pi / 3), 0,
                                     0, 0, math.sqrt(5 * math.pi) / 8, 0, 0])}
OUTPUTS = ("transfer", "transfer_cosine", "sh")


def _lone_plane():
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    plane.name = "Plane"
    uniform_world(tuple(COLOUR))
    select_only(plane)
    return plane


def _settings(**kwargs):
    return BakeSettings(outputs=OUTPUTS, sh_bands=3, quality="CUSTOM", resolution=32, width=8, height=8,
                        margin=0, **kwargs)


def test_images_and_exr_channels_hold_the_open_hemisphere(blank, tmp_path):
    _lone_plane()
    lines = engine.plan(bpy.context, _settings()).lines()
    assert "SH: order 3 (bands 0-2, 9 coefficients) for transfer, transfer_cosine, sh, as set; the core integrates " \
           "bands 0-3 (the cosine times band l reaches band l + 1)" in lines, lines
    assert any(line.startswith("SH: transfer, transfer_cosine, sh exact in u as well") for line in lines), lines
    engine.bake(bpy.context, _settings(write_exr=True, exr_directory=str(tmp_path)))
    for output in OUTPUTS:
        layout = REGISTRY[output]
        settings = _settings()
        assert layout.groups(settings) == NAMES
        pixels, channels = exr.read_exr(tmp_path / f"Plane.{output}.exr")
        by_name = {name: pixels[..., i] for i, name in enumerate(channels)}
        for k, name in enumerate(NAMES):
            image = image_pixels(layout.image_name("Plane", name))
            if output == "sh":   # RGB: the three colour channels of one coefficient
                want = COLOUR * OPEN["transfer"][k]
                np.testing.assert_allclose(image[..., :3], np.broadcast_to(want, image[..., :3].shape), atol=2e-6)
                for c, colour in enumerate("RGB"):
                    np.testing.assert_allclose(by_name[f"{colour}.{name}"], want[c], atol=2e-6)
            else:                # grey
                for c in range(3):
                    np.testing.assert_allclose(image[..., c], OPEN[output][k], atol=2e-6)
                np.testing.assert_allclose(by_name[name], OPEN[output][k], atol=2e-6)


def test_vertex_attributes_hold_the_open_hemisphere(blank):
    plane = _lone_plane()
    engine.bake(bpy.context, _settings(target="ATTRIBUTE", attribute_domain="POINT"))
    for k, name in enumerate(NAMES):
        for output in ("transfer", "transfer_cosine"):
            values = attribute_values(plane, f"sb_{output}_{name.lower()}")
            assert plane.data.attributes[f"sb_{output}_{name.lower()}"].data_type == "FLOAT_COLOR"
            np.testing.assert_allclose(values[:, :3], OPEN[output][k], atol=2e-6)
        sh = attribute_values(plane, f"sb_sh_{name.lower()}")
        np.testing.assert_allclose(sh, np.broadcast_to(COLOUR * OPEN["transfer"][k], sh.shape), atol=2e-6)


def _open_glossy(roughness: float) -> float:
    """2 pi times the integral of the lobe over t in [0, 1]: 4,096 pieces of 8 Gauss-Legendre nodes."""
    x, w = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(0.0, 1.0, 4097)
    half = 0.5 * np.diff(edges)[:, None]
    t = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half * x
    return 2.0 * math.pi * float(np.sum(half * w * glossy.lobe(t, roughness)))


def test_glossy_takes_each_materials_order_and_shades_the_open_hemisphere(blank):
    planes = []
    for name, roughness, x in (("Rough", 0.9, -1.5), ("Shiny", 0.4, 1.5)):
        bpy.ops.mesh.primitive_plane_add(size=2.0, location=(x, 0.0, 0.0))
        plane = bpy.context.active_object
        plane.name = name
        plane.data.materials.append(glossy_material(roughness))
        planes.append(plane)
    uniform_world(tuple(COLOUR))
    select_only(*planes)
    settings = BakeSettings(outputs=("glossy",), quality="CUSTOM", resolution=32, width=8, height=8, margin=0)
    lines = engine.plan(bpy.context, settings).lines()
    assert any("roughness 0.90" in line and "-> SH order 2 " in line and "band 1 suffices" in line for line in lines)
    assert any("roughness 0.40" in line and "-> SH order 10 " in line for line in lines), lines
    engine.bake(bpy.context, settings)
    for name, roughness in (("Rough", 0.9), ("Shiny", 0.4)):
        image = image_pixels(REGISTRY["glossy"].image_name(name, ""))[..., :3]
        want = COLOUR * _open_glossy(roughness)
        np.testing.assert_allclose(image, np.broadcast_to(want, image.shape), rtol=1e-5, err_msg=name)
