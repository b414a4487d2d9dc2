"""The add-on's irradiance against Cycles' Diffuse direct bake on a simple open scene.

A cube on a ground plane under a uniform world; the ground is baked into a 48 x 48 image by
both.  Cycles at more than one sample averages over each texel's footprint while the add-on
samples the texel at one point, so texels that the cube's footprint edge crosses are left out;
everywhere else the two must agree to 2 % of the sky's radiance (measured: 0.75 % at most,
0.16 % RMS at 1024 samples).
"""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import blank, box_on_ground, image_pixels, select_only, uniform_world  # noqa: E402
from tests.test_shade_points import bake_to_image  # noqa: E402

__all__ = ["blank"]


def test_uniform_world_irradiance_matches_cycles(blank):
    colour = np.array([0.8, 0.6, 0.4])
    ground, cube = box_on_ground(ground_size=4.0)  # cube: x in [-0.2, 0.8], y in [-0.7, 0.3]
    uniform_world(tuple(colour))
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 1024
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.seed = 0
    scene.render.bake.margin = 0
    select_only(ground)
    size = 48
    cycles = bake_to_image(bpy, ground, size, size, "DIFFUSE", pass_filter={"DIRECT"})[..., :3]
    ground.data.materials.clear()
    engine.bake(bpy.context, BakeSettings(outputs=("irradiance",), width=size, height=size, margin=0))
    ours = image_pixels("Ground_irradiance")[..., :3]

    centre = (np.arange(size) + 0.5) / size * 4.0 - 2.0
    x, y = np.meshgrid(centre, centre)  # row j = y (bottom-up), column i = x
    edge = np.minimum.reduce([np.abs(x + 0.2), np.abs(x - 0.8), np.abs(y + 0.7), np.abs(y - 0.3)])
    clear = edge > 4.0 / size
    assert clear.sum() > 0.8 * size * size
    assert ours[clear].min() < 0.6 * colour.max()  # the cube shadows part of what is compared
    assert np.all(np.abs(ours - cycles)[clear] < 0.02 * colour)
    np.testing.assert_allclose(ours[clear].mean(axis=0), cycles[clear].mean(axis=0), rtol=0.005)
