"""The engine streams its shade points tile by tile (addon/blender/prepared.py, addon/streaming.py):
through the pip bpy module, every kind of bake cut into tiles of 256 points writes exactly what
one core call over all its points writes (PreparedBake.compute_points, the one-pass bake), bit
for bit: images, OpenEXR files and attributes; with tangent and object space, an environment map,
lamps, UDIM tiles, Cycles' footprint, selected to active with extrusion and a cage.  A tile never
holds more points than its budget, progress runs over the whole bake, and a cancel leaves nothing.
(tests/test_streaming.py checks the buffers against a dense one-pass reference without bpy.)
"""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from addon.tiles import TILE_ALIGN, TILE_POINTS  # noqa: E402
from blend_scenes import generate  # noqa: E402
from tests.addon_support import (  # noqa: E402
    attribute_values,
    blank,
    box_on_ground,
    image_pixels,
    select_only,
    sky_and_ground_world,
    uniform_world,
)

__all__ = ["blank"]

ALL = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")
SMALL_TILES = 256


def written(report, settings) -> dict:
    """{name: pixels or values} of everything a bake wrote (images, attributes, OpenEXR files)."""
    from addon import exr

    out = {name: image_pixels(name).copy() for name in report.images}
    for entry in report.attributes:
        object_name, attribute = entry.split(": ")
        out[entry] = attribute_values(bpy.data.objects[object_name], attribute).copy()
    for path in report.files:
        out[path] = exr.read_exr(path)[0]
    return out


def streamed_and_one_pass(settings, targets=None, sources=None, budget=SMALL_TILES):
    """(what the bake streamed in tiles of ``budget`` points wrote, what the one-pass bake wrote,
    the streamed bake's PreparedBake and the largest tile it made)."""
    prepared = engine.prepare(bpy.context.scene, settings, targets, sources)
    prepared.stream.retile(budget)
    largest = []
    make = prepared.stream.make

    def counting(tile, only=None):
        part = make(tile, only)
        largest.append(len(part))
        return part
    prepared.stream.make = counting
    report = prepared.write(prepared.compute())
    streamed = written(report, settings)
    prepared.close()
    one = engine.prepare(bpy.context.scene, settings, targets, sources)
    assert len(one.stream.tiles) < len(prepared.stream.tiles)
    one_pass = written(one.write(one.compute_points()), settings)
    one.close()
    return streamed, one_pass, prepared, max(largest)


def assert_same(found: dict, expected: dict) -> None:
    assert sorted(found) == sorted(expected) and expected
    for name, values in expected.items():
        assert found[name].shape == values.shape, name
        assert np.array_equal(found[name], values), name  # bit for bit


def test_images_and_files_in_tiles_equal_the_one_pass_bake(blank, tmp_path):
    ground, _ = box_on_ground()
    uniform_world((0.8, 0.6, 0.4), strength=1.5)
    select_only(ground)
    settings = BakeSettings(outputs=ALL, quality="CUSTOM", resolution=24, width=45, height=37, margin=3,
                            samples_per_axis=1, write_exr=True, exr_directory=str(tmp_path),
                            bent_normal_space="TANGENT", irradiance_space="TANGENT")
    streamed, one_pass, prepared, largest = streamed_and_one_pass(settings)
    assert_same(streamed, one_pass)
    assert len(prepared.stream.tiles) >= 9 and largest <= SMALL_TILES
    assert prepared.shade_points == 45 * 37


def test_an_environment_map_lamps_and_cycles_footprint_in_tiles(blank):
    ground, _ = box_on_ground()
    sky_and_ground_world()
    bpy.ops.object.light_add(type="AREA", location=(1.0, 0.5, 2.0))
    bpy.context.active_object.data.energy = 200.0
    select_only(ground)
    settings = BakeSettings(outputs=("ao", "irradiance", "bent_normal"), quality="CUSTOM", resolution=16, width=30,
                            height=30, margin=2, samples_per_axis=3, texel_footprint="CYCLES",
                            bent_normal_space="OBJECT")
    streamed, one_pass, _, largest = streamed_and_one_pass(settings, ["Ground"])
    assert_same(streamed, one_pass)
    assert largest <= TILE_ALIGN * TILE_ALIGN * 3 * 3  # the smallest window, 9 points a texel


def test_udim_tiles_and_vertex_targets_in_tiles(blank):
    ground, cube = box_on_ground()
    uniform_world()
    uv = ground.data.uv_layers.active.data
    co = np.empty(len(uv) * 2, np.float32)
    uv.foreach_get("uv", co)
    co[0::2] *= 1.8  # across tiles 1001 and 1002
    uv.foreach_set("uv", co)
    select_only(ground)
    udim = BakeSettings(outputs=("ao", "sh1"), quality="CUSTOM", resolution=16, width=24, height=24, margin=2,
                        use_udim=True)
    streamed, one_pass, prepared, _ = streamed_and_one_pass(udim)
    assert_same(streamed, one_pass)
    assert {t.tile for t in prepared.works[0].texture_sets} == {1001, 1002}
    select_only(cube)
    bpy.ops.object.modifier_add(type="SUBSURF")  # 384 corners: runs of corners
    cube.modifiers[-1].levels = 2
    bpy.ops.object.modifier_apply(modifier=cube.modifiers[-1].name)
    for domain in ("POINT", "CORNER"):
        vertex = BakeSettings(outputs=("ao", "irradiance", "sh1"), quality="CUSTOM", resolution=16, target="ATTRIBUTE",
                              attribute_domain=domain)
        streamed, one_pass, prepared, largest = streamed_and_one_pass(vertex, ["Cube"], budget=64)
        assert_same(streamed, one_pass)
        assert len(prepared.stream.tiles) > 4 and largest <= 64


@pytest.mark.parametrize("footprint, samples, extra", [
    ("TEXEL", 1, {"cage_extrusion": 0.08, "max_ray_distance": 0.3}),
    ("CYCLES", 2, {"use_cage": True, "cage_object": "Cage"}),
])
def test_selected_to_active_in_tiles(footprint, samples, extra):
    from blend_scenes import cycles_bake

    (path,) = generate.ensure_scenes(["selected_to_active"])
    cycles_bake.open_blend(path)
    scene = bpy.context.scene
    settings = BakeSettings(outputs=("ao", "bent_normal"), quality="CUSTOM", resolution=16, width=48, height=48,
                            margin=2, samples_per_axis=samples, texel_footprint=footprint, use_selected_to_active=True,
                            bent_normal_space="TANGENT", **extra)
    streamed, one_pass, prepared, _ = streamed_and_one_pass(settings, ["Low"], list(scene["sb_sources"]))
    assert_same(streamed, one_pass)
    work = prepared.works[0]
    assert 0 < work.missed < work.sampled  # texels whose rays missed, counted over the tiles
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def test_progress_runs_over_the_whole_bake_and_a_cancel_writes_nothing(blank, tmp_path):
    ground, _ = box_on_ground()
    uniform_world()
    select_only(ground)
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=16, width=64, height=64, write_exr=True,
                            exr_directory=str(tmp_path), samples_per_axis=4,
                            antialiasing="ADAPTIVE")  # one point a texel, then the footprints of some
    prepared = engine.prepare(bpy.context.scene, settings)
    prepared.stream.retile(512)
    seen = []
    prepared.compute(progress=lambda done, total: seen.append((done, total)) or True)
    done = [d for d, _ in seen]
    assert done == sorted(done) and seen[-1] == (64 * 64, 64 * 64) and len(seen) > 8
    assert all(d <= t for d, t in seen)

    prepared = engine.prepare(bpy.context.scene, settings)
    prepared.stream.retile(512)
    calls = []

    def cancel_halfway(done, total):
        calls.append(done)
        return done < total // 2

    with pytest.raises(engine.Cancelled):
        prepared.compute(progress=cancel_halfway)
    assert 0 < calls[-1] < 64 * 64
    assert not list(tmp_path.iterdir()) and "Ground_ao" not in bpy.data.images


def test_the_memory_refusal_counts_buffers_tiles_scene_and_images(blank, monkeypatch):
    """The refusal adds up what the bake will hold at once (addon/memory.py) and says each part:
    at 16384 x 16384 with every output, the buffers alone are 16384^2 x (9 + 10 + 4 x (2 + 4 + 4 + 10 + 13))
    bytes (masks, the default Adjacent Faces margin's working set, the channels and A);
    adaptive anti-aliasing (4 x 4, the default) adds its share of footprints to the tile."""
    from addon import memory, planning

    ground, _ = box_on_ground()
    uniform_world()
    select_only(ground)
    monkeypatch.setattr(memory, "available", lambda: 8 << 30)
    settings = BakeSettings(outputs=ALL, width=16384, height=16384, samples_per_axis=4, antialiasing="ADAPTIVE")
    with pytest.raises(engine.BakeError) as refused:
        engine.prepare(bpy.context.scene, settings)
    texels = 16384 ** 2
    assert settings.margin and settings.margin_type == "ADJACENT_FACES"
    buffers = texels * (9 + 10 + 4 * (2 + 4 + 4 + 10 + 13))
    message = str(refused.value)
    assert f"the outputs' buffers {buffers / 2**30:.1f}" in message and "Blender's images" in message
    needed = float(message.split("needs about ")[1].split(" GiB")[0])
    groups = 1 + 1 + 1 + 3 + 4
    images = texels * 16 * (groups + 1)
    tile = TILE_POINTS * memory.TILE_BYTES_PER_POINT * (1.0 + planning.ADAPTIVE_EXTRA_SHARE)
    assert needed == pytest.approx((buffers + images + tile + memory.scene_bytes(14) + memory.PROCESS_BYTES) / 2**30,
                                   abs=0.06)
    # Files only (the command line without --save-blend): Blender's images do not count, and 4096^2 fits.
    small = engine.prepare(bpy.context.scene, settings.replace(width=4096, height=4096), blender_images=False)
    small.close()
    assert math.isfinite(small.stream.expected_points)


def test_a_sculpt_onto_its_low_poly_casts_its_rays_into_the_occluders_scene(blank, monkeypatch):
    """Where the occluders are exactly the sources (the target never occludes), the rays use the
    occluders' scene instead of building a second one of the same triangles: the same hits, so
    the same bits as with a scene of the sources' own."""
    from addon.blender.source_mapping import SourceMapper

    bpy.ops.mesh.primitive_uv_sphere_add(segments=48, ring_count=24, radius=1.0)
    high = bpy.context.active_object
    high.name = "High"
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1, radius=0.97)
    low = bpy.context.active_object
    low.name = "Low"
    bpy.ops.object.shade_smooth()
    uniform_world()
    settings = BakeSettings(outputs=("ao", "bent_normal"), quality="CUSTOM", resolution=16, width=40, height=40,
                            margin=2, use_selected_to_active=True, cage_extrusion=0.1)
    shared = []
    share = SourceMapper.share
    monkeypatch.setattr(SourceMapper, "share", lambda self, *a: shared.append(share(self, *a)) or shared[-1])
    streamed, one_pass, prepared, _ = streamed_and_one_pass(settings, ["Low"], ["High"])
    assert shared and all(shared)
    assert_same(streamed, one_pass)
    monkeypatch.setattr(SourceMapper, "share", lambda self, *a: False)  # a scene of the sources' own
    again = engine.prepare(bpy.context.scene, settings, ["Low"], ["High"])
    own = written(again.write(again.compute()), settings)
    again.close()
    assert_same(own, streamed)
    assert prepared.works[0].sampled > 0


def test_the_first_tile_made_to_plan_the_calls_is_not_made_again(blank, monkeypatch):
    """Where a surface may lift its points (a smooth sphere with the terminator offset) the call
    plan makes tiles up to the first with a lifted point (``calls_together``); that first tile's
    points are kept for the bake's first tile, not made twice, and the bake writes the same bits."""
    from addon.streaming import Stream
    from addon.tiles import TargetPoints

    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6, radius=1.0)
    sphere = bpy.context.active_object
    bpy.ops.object.shade_smooth()
    sphere.shadow_terminator_geometry_offset = 0.1
    bpy.ops.mesh.primitive_plane_add(size=6.0, location=(0.0, 0.0, -1.0))
    uniform_world()
    select_only(sphere)
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=16, width=24, height=24, margin=0)
    made = []
    make = TargetPoints.make

    def counting(self, tile, only=None):
        made.append((tile, only))
        return make(self, tile, only)
    monkeypatch.setattr(TargetPoints, "make", counting)

    prepared = engine.prepare(bpy.context.scene, settings)
    assert len(prepared.stream.tiles) == 1
    first = prepared.stream.tiles[0]
    kept = written(prepared.write(prepared.compute()), settings)
    assert prepared.together is False  # a point was lifted: the plan had to make the tile
    assert sum(1 for tile, only in made if tile == first and only is None) == 1
    assert prepared.stream.kept is None
    prepared.close()

    made.clear()
    monkeypatch.setattr(Stream, "keep", lambda self, tile, part: None)  # made again, as before
    again = engine.prepare(bpy.context.scene, settings)
    assert_same(kept, written(again.write(again.compute()), settings))
    assert sum(1 for tile, only in made if tile == first and only is None) == 2
    again.close()


def test_the_bounce_cache_reports_progress_and_cancels_before_the_first_tile(blank, tmp_path, monkeypatch):
    """The bounce pass's cache is solved before any tile, with the bake's progress called (no shade
    point done yet) so the bar shows the bake running; a False from it there cancels the bake
    before a tile is integrated, and nothing is written."""
    from addon import bounce

    box_on_ground()
    uniform_world()
    select_only(bpy.data.objects["Ground"])
    settings = BakeSettings(outputs=("irradiance",), quality="CUSTOM", resolution=16, width=32, height=32,
                            margin=0, samples_per_axis=1, bounces=2, exr_directory=str(tmp_path))
    phases = []
    solve = bounce.BounceSolver.solve
    monkeypatch.setattr(bounce.BounceSolver, "solve",
                        lambda self, scene, progress=None: phases.append(self.radiosity is None) or
                        solve(self, scene, progress))
    prepared = engine.prepare(bpy.context.scene, settings)
    assert prepared.bounce is not None
    tiles = []
    run = prepared.stream.run
    monkeypatch.setattr(prepared.stream, "run", lambda *a, **k: tiles.append(1) or run(*a, **k))
    calls = []

    def cancel_at_once(done, total):
        calls.append((done, total))
        return False

    with pytest.raises(engine.Cancelled):
        prepared.compute(progress=cancel_at_once)
    assert phases == [True] and tiles == []  # cancelled inside the cache's solve, before the tiles
    assert calls and all(done == 0 for done, _ in calls)
    assert not list(tmp_path.iterdir())
