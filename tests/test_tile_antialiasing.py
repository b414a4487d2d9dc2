"""Adaptive anti-aliasing of a tiled bake (addon/tile_antialiasing.py) gives what the bake-wide
refinement of one pass over every texel gives (``antialiasing.refine`` over the whole texture
set, then ``antialiasing.combine``: main's one-pass adaptive bake), through the pip bpy module:
the same texels probed and refined and the same texel values, with an unbounded output (whose
scale comes from the lattice) and tiles of 256 points, so that most texels' neighbourhoods
reach into other tiles."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import antialiasing  # noqa: E402
from addon import surface_integration as surfaces  # noqa: E402
from addon import tile_antialiasing  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from addon.texels import TexelSamples, select_samples, texel_image  # noqa: E402
from tests.addon_support import (blank, box_on_ground, image_pixels, select_only, sky_and_ground_world,  # noqa: E402
                                 uniform_world)

__all__ = ["blank"]


def _bake_wide(settings):
    """(images {output: (H, W, C)}, Summary) of the one-pass adaptive bake: every one-point result
    from one call, then the refinement of the whole texture set at once."""
    prepared = engine.prepare(bpy.context.scene, settings, ["Ground"])
    prepared.parts()
    first = prepared.compute_points(points=np.arange(prepared.shade_points))  # one point per texel only
    with prepared.core_scene() as scene, prepared.sessions(scene) as sessions:
        # The footprints through the bake's sessions: the core's pass plan is the whole bake's.
        def integrate(points):
            return surfaces.integrate(prepared.occluders(), points, prepared.integrate_arguments(), None,
                                      surfaces.Integration(), scene, prepared.calls_together(), sessions)
        refinement = antialiasing.refine(prepared.adaptive, first, integrate,
                                         clear_lifts=antialiasing.lift_clearer(scene, settings.threads))
    works, merged = antialiasing.combine(prepared.works, first, refinement)
    texture_set = works[0].texture_sets[0]
    images = {key: texel_image(np.asarray(merged[key])[texture_set.start:texture_set.stop], texture_set.samples)[0]
              for key in settings.outputs}
    summary = prepared.adaptive.summary(refinement)
    prepared.close()
    return images, summary


def test_tiles_refine_as_the_bake_wide_one_pass_does(blank):
    ground, _ = box_on_ground()
    sky_and_ground_world()
    select_only(ground)
    settings = BakeSettings(outputs=("ao", "irradiance"), quality="HIGH", width=64, height=56,
                            margin=0, samples_per_axis=4, threads=2)
    assert settings.adaptive
    prepared = engine.prepare(bpy.context.scene, settings, ["Ground"])
    prepared.stream.retile(256)
    assert len(prepared.stream.tiles) >= 12
    report = prepared.write(prepared.compute())
    prepared.close()
    streamed = prepared.refinement
    expected, summary = _bake_wide(settings)
    assert summary.candidates > 20 and 0 < summary.refined < summary.candidates
    assert (streamed.texels, streamed.candidates, streamed.refined, streamed.extra_points) == \
        (summary.texels, summary.candidates, summary.refined, summary.extra_points)
    for key, image in expected.items():
        (name,) = [n for n in report.images if n.endswith(key)]
        found = image_pixels(name)[..., :image.shape[2]]
        np.testing.assert_array_equal(found, image, err_msg=key)  # bit for bit
    assert report.plan.antialiasing == summary.line()


def test_the_halo_is_the_ring_of_texels_around_a_window_inside_the_image():
    assert tile_antialiasing.halo_windows((16, 16, 16, 16), 64, 64) == [
        (15, 15, 18, 1), (15, 32, 18, 1), (15, 16, 1, 16), (32, 16, 1, 16)]
    assert tile_antialiasing.halo_windows((0, 0, 16, 16), 20, 16) == [(16, 0, 1, 16)]  # the image's edges


def test_the_lattices_scale_is_the_whole_texture_sets_in_any_order():
    rng = np.random.default_rng(3)
    width = height = 40
    pixel = rng.permutation(width * height)[:900]
    triangle = rng.integers(0, 5, len(pixel))
    values = {"irradiance": rng.random((len(pixel), 3))}
    order = np.lexsort((pixel, triangle))
    whole = TexelSamples(width, height, 1, pixel[order], triangle[order], np.zeros((len(pixel), 3)),
                         np.zeros((height, width), np.float32), 0)
    expected = antialiasing.scales({k: v[order] for k, v in values.items()}, whole)
    assert tile_antialiasing.image_scales(values, pixel, triangle, width, height) == expected
    lattice = antialiasing.scale_lattice(whole)
    assert expected["irradiance"] == float(np.abs(values["irradiance"][order][lattice]).max(axis=1).mean())


def _same_bits(found, expected, what):
    """Every field of two dataclasses (TexelSamples, SurfacePoints) the same bits, dtypes and shapes."""
    for item in dataclasses.fields(expected):
        a, b = getattr(found, item.name), getattr(expected, item.name)
        if isinstance(b, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), f"{what}.{item.name}"
        else:
            assert a == b, f"{what}.{item.name}"


def _sphere_crossed_by_a_box():
    """A smooth sphere (the source) that a box crosses (a second source), onto a smaller icosphere."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=32, ring_count=16, radius=1.0)
    bpy.context.active_object.name = "High"
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_cube_add(size=0.8, location=(0.0, 0.0, 0.95), rotation=(0.3, 0.2, 0.0))
    bpy.context.active_object.name = "Lump"
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2, radius=0.97)
    bpy.context.active_object.name = "Low"
    bpy.ops.object.shade_smooth()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=0.02)
    bpy.ops.object.mode_set(mode="OBJECT")
    uniform_world()
    return BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=16, width=48, height=48, margin=0,
                        use_selected_to_active=True, cage_extrusion=0.1, samples_per_axis=4, threads=2)


def test_the_cut_tests_footprints_are_the_refinements_own_bits(blank, monkeypatch):
    """Selected to active builds every texel's footprint to find those another surface cuts; the
    candidates' footprints are then taken from them (``SourceRefiner.of_texels``) instead of made
    again: the same bits as made again, for any choice of texels, and the same baked image."""
    settings = _sphere_crossed_by_a_box()
    assert settings.adaptive
    prepared = engine.prepare(bpy.context.scene, settings, ["Low"], ["High", "Lump"])
    with prepared.core_scene() as scene:
        part = prepared.stream.make(prepared.stream.tiles[0])
        refiner, samples, n = part.refiner, part.samples, prepared.adaptive.samples_per_axis
        every = refiner.refine(samples, n, np.arange(len(samples)))
        owner = antialiasing.footprint_owners(every[0].pixel, samples.pixel)
        cut = antialiasing.cut_footprints(every[1], owner, refiner.directions, refiner.hits.distance,
                                          antialiasing.surface_crossings(scene, settings.threads))
    assert len(samples) > 500 and 0 < cut.sum() < len(samples)  # the box hides parts of some footprints
    rng = np.random.default_rng(7)
    choices = [np.arange(len(samples)), np.array([0]), np.array([len(samples) - 1]), np.flatnonzero(cut),
               np.sort(rng.choice(len(samples), 37, replace=False)), np.zeros(0, np.int64)]
    for which in choices:
        found = refiner.of_texels(every, samples, n, which)
        expected = refiner.refine(select_samples(samples, which), n, which)
        _same_bits(found[0], expected[0], f"footprint of {len(which)} texels")
        _same_bits(found[1], expected[1], f"points of {len(which)} texels")
    prepared.close()

    def baked():
        again = engine.prepare(bpy.context.scene, settings, ["Low"], ["High", "Lump"])
        report = again.write(again.compute())
        again.close()
        return image_pixels(next(iter(report.images))).copy(), again.refinement

    reused, summary = baked()
    monkeypatch.setattr(antialiasing.SourceRefiner, "of_texels",
                        lambda self, footprints, centre, n, which: self.refine(select_samples(centre, which), n, which))
    made_again, summary_again = baked()
    assert summary.candidates >= cut.sum() and summary == summary_again
    assert reused.tobytes() == made_again.tobytes()
