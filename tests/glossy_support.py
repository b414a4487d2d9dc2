"""Our glossy output on the scenes of blend_scenes/glossy_references.py, texel by texel beside
Cycles' stored Glossy bakes: shared by tests/test_glossy_cycles.py and the order rule's calibration
(``python3 build.py bench glossy``).

Ours is baked as Cycles' reference is: the same scene (rebuilt by the same function), size and UV
map, margin 0, Cycles' texel footprint with 8 x 8 points over its quarter-texel jitter box (a
texel of these 32 x 32 bakes spans enough of the model that the glossy highlight bends within it:
2 x 2 points leave 3 to 7 % of texel-to-texel difference that is footprint, not lobe), K = 64; the
roughness from the material (its Glossy BSDF). The SH of L V H is integrated once with 16 bands
and shaded at every order from it (``glossy.shade``, which is what the glossy output does with the
bands of its order).
The error is the RMSE over the texels both baked, less the reference's own noise (in quadrature),
relative to the reference's mean.
"""
from __future__ import annotations

import json
import math

import numpy as np

from addon import core, glossy
from addon.blender import bake as engine
from addon.settings import BakeSettings
from addon.texels import texel_image
from blend_scenes import glossy_references as scenes
from blend_scenes import references

RESOLUTION = 64
SAMPLES_PER_AXIS = 8


def record(model: str, roughness: float) -> dict:
    """The stored record of a reference (noise, mean, geometry checksum, ...)."""
    return json.loads(scenes.RECORD.read_text())["bakes"][f"{model} {roughness:.2f}"]


def stored(model: str, roughness: float) -> tuple[np.ndarray, float]:
    """(pixels (H, W, 4), noise sigma) of a stored reference."""
    return references.read_exr(scenes.reference_path(model, roughness)), record(model, roughness)["noise"]


class OurGlossy:
    """The prepared bake of one scene: ``image(bands)`` integrates it at an order (None: the rule's)."""

    def __init__(self, model: str, roughness: float):
        import bpy

        obj = scenes.build(model, roughness)
        #: The scene's checksum now, to set against the reference's (a changed scene is stale).
        self.checksum = scenes.geometry_checksum(obj)
        for other in bpy.context.scene.objects:
            other.select_set(other is obj)
        bpy.context.view_layer.objects.active = obj
        settings = BakeSettings(outputs=("glossy",), quality="CUSTOM", resolution=RESOLUTION, width=scenes.SIZE,
                                height=scenes.SIZE, margin=0, samples_per_axis=SAMPLES_PER_AXIS,
                                texel_footprint="CYCLES", antialiasing="EVERY_TEXEL",
                                uv_map=obj.data.uv_layers.active.name, lights="NONE")
        self.prepared = engine.prepare(bpy.context, settings, [obj])
        self.roughness = roughness
        self.rule_bands = glossy.bands_for(roughness)
        self._sh = None

    def _image(self, values) -> tuple[np.ndarray, np.ndarray]:
        texture_set = self.prepared.works[0].texture_sets[0]
        return texel_image(values[texture_set.start:texture_set.stop], texture_set.samples, margin=0)

    def sh(self) -> np.ndarray:
        """(Q, 3, 256): the SH of L V H, 16 bands, at every shade point (integrated once)."""
        if self._sh is None:
            p = self.prepared
            arguments = p.integrate_arguments() | {"outputs": ("sh",), "sh_bands": glossy.MAX_BANDS}
            with core.Scene(p.vertices, p.triangles) as scene:
                self._sh = scene.integrate(p.positions, p.normals, **arguments)["sh"]
        return self._sh

    def image(self, bands: int) -> tuple[np.ndarray, np.ndarray]:
        """(RGB (H, W, 3), mask (H, W)) of our glossy shaded with `bands` bands."""
        p = self.prepared
        roughness = p.surface_points().roughness
        values = np.maximum(glossy.shade(self.sh(), p.normals, roughness, np.full(len(roughness), bands)), 0.0)
        return self._image(values)

    def output(self) -> tuple[np.ndarray, np.ndarray, float, list]:
        """The glossy output as a bake computes it (the rule's order): (RGB, mask, core seconds,
        (bands, points) per pass)."""
        p = self.prepared
        with core.Scene(p.vertices, p.triangles) as scene:
            values = scene.integrate(p.positions, p.normals, **p.integrate_arguments(),
                                     roughness=p.surface_points().roughness)["glossy"]
            seconds, passes = scene.last_integration["seconds"], scene.last_integration["sh_passes"]
        image, mask = self._image(values)
        return image, mask, seconds, passes


def relative_error(ours: np.ndarray, mask: np.ndarray, reference: np.ndarray, noise: float) -> float:
    """RMSE over the texels both baked, the reference's noise taken out in quadrature, over its mean."""
    both = (mask > 0) & (reference[..., 3] > 0)
    difference = ours[both] - reference[..., :3][both]
    rmse = math.sqrt(float(np.mean(difference ** 2)))
    return math.sqrt(max(rmse * rmse - noise * noise, 0.0)) / float(reference[..., :3][both].mean())
