"""Atlases and texel density (addon/atlas.py, addon/blender/image_layout.py).

- The sizes against closed forms: a square image of side density * sqrt(area / UV share); an
  atlas's rectangles hold each object's UV bounding box at the density, do not overlap, keep the
  padding between them and lie inside; without a density the largest one that fits.
- A ground, a box and a ball baked into one atlas through the command line: one file per output,
  each object's UV map ``sb_atlas`` written into the saved .blend, and that atlas baked again by
  Cycles through those UV maps (all three objects into one image): the same texels covered,
  texel for texel, and AO within Cycles' noise; the plan lists each object's part.
- Texel density: each object's own image sized from its surface (the plan says the sizes).
"""
from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest

from addon import atlas

SPP = 1024


def test_image_side_is_the_density_over_the_surface():
    # A 4 x 4 m floor whose UVs fill the image: 50 texels per metre need 200 texels a side.
    assert atlas.image_side(50.0, 16.0, 1.0, 65536) == 200
    # Half the UV square covered: sqrt(2) more per side, rounded up to a multiple of four.
    assert atlas.image_side(50.0, 16.0, 0.5, 65536) == 4 * math.ceil(200 * math.sqrt(2) / 4)
    assert atlas.image_side(1e6, 16.0, 1.0, 8192) == 8192
    with pytest.raises(ValueError, match="texel density"):
        atlas.image_side(50.0, 0.0, 1.0, 8192)


def _pieces():
    return [atlas.Piece("Floor", 16.0, (0.0, 0.0), (1.0, 1.0), 1.0),
            atlas.Piece("Box", 6.0, (0.125, 0.0), (0.875, 1.0), 0.375),
            atlas.Piece("Ball", 2.0, (0.0, 0.0), (1.0, 1.0), 0.9),
            atlas.Piece("Thin", 0.5, (0.0, 0.4), (1.0, 0.6), 0.2)]


def _check_placement(layout, padding):
    for p in layout.pieces:
        assert 0 <= p.x and p.x + p.width <= layout.width and 0 <= p.y and p.y + p.height <= layout.height
    for i, a in enumerate(layout.pieces):
        for b in layout.pieces[i + 1:]:
            apart_x = a.x + a.width + padding <= b.x or b.x + b.width + padding <= a.x
            apart_y = a.y + a.height + padding <= b.y or b.y + b.height + padding <= a.y
            assert apart_x or apart_y, (a, b)


def test_an_atlas_at_a_density_gives_each_object_that_density_and_fits_them_apart():
    layout = atlas.layout(_pieces(), 0, 0, padding=6, density=40.0)
    _check_placement(layout, 6)
    assert layout.width == layout.height and layout.width % 4 == 0
    for p in layout.pieces:
        bw, bh = p.uv_max[0] - p.uv_min[0], p.uv_max[1] - p.uv_min[1]
        texels_on_surface = p.width * p.height * p.uv_share / (bw * bh)
        assert math.sqrt(texels_on_surface / p.area) == pytest.approx(40.0, rel=0.03), p
        assert p.width / p.height == pytest.approx(bw / bh, rel=0.05)


def test_an_atlas_of_a_given_size_takes_the_largest_density_that_fits():
    layout = atlas.layout(_pieces(), 256, 256, padding=4)
    _check_placement(layout, 4)
    assert layout.density > 0
    bigger = [p.size_at(layout.density * 1.02) for p in layout.pieces]
    assert atlas._shelves(bigger, 256, 4) is None or atlas._shelves(bigger, 256, 4)[1] > 256
    uvs = atlas.to_atlas(np.array([[0.125, 0.0], [0.875, 1.0]]), layout.piece("Box"), 256, 256)
    box = layout.piece("Box")
    np.testing.assert_allclose(uvs * 256, [[box.x, box.y], [box.x + box.width, box.y + box.height]], atol=1.0)


# --------------------------------------------------------------------------- through the bake

@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    bpy = pytest.importorskip("bpy")
    from tests.addon_support import box_on_ground, ensure_registered, uniform_world

    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    box_on_ground()
    uniform_world()
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.4, location=(-1.0, 1.0, 0.4))
    bpy.context.active_object.name = "Ball"
    path = tmp_path_factory.mktemp("atlas") / "atlas.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    return path


def _run(*args):
    from addon import batch

    stderr = io.StringIO()
    status = batch.main([str(a) for a in args], stdout=io.StringIO(), stderr=stderr)
    assert status == 0, stderr.getvalue()
    return stderr.getvalue()


def test_three_objects_in_one_atlas_as_cycles_bakes_it_through_their_atlas_uv_maps(scene, tmp_path):
    import bpy

    from addon import exr
    from blend_scenes import cycles_bake

    out, saved = tmp_path / "out", tmp_path / "baked.blend"
    log = _run(scene, "--objects", "Ground,Cube,Ball", "--layout", "atlas", "--size", "96", "--margin", "0",
               "--resolution", "64", "--save-blend", saved, "--out", out)
    assert sorted(p.name for p in out.iterdir()) == ["Atlas.ao.exr", "report.json"]
    assert "Atlas 'Atlas': 96x96" in log
    report = json.loads((out / "report.json").read_text())
    for item in report["objects"]:      # each object's part, and the file that holds it
        assert item["outputs"][0]["file"] == "Atlas.ao.exr"
        assert "at (" in item["destination"] and "via UV map 'sb_atlas'" in item["destination"]
    ours, _ = exr.read_exr(out / "Atlas.ao.exr")
    # Cycles, into one image through the UV maps our bake wrote.
    bpy.ops.wm.open_mainfile(filepath=str(saved), load_ui=False)
    scene_ = bpy.context.scene
    cycles_bake.configure_cycles(scene_, SPP, seed=5)
    image = bpy.data.images.new("CyclesAtlas", 96, 96, alpha=True, float_buffer=True, is_data=True)
    image.generated_color = (0.0, 0.0, 0.0, 0.0)
    objects = [bpy.data.objects[n] for n in ("Ground", "Cube", "Ball")]
    for obj in objects:
        obj.data.uv_layers.active = obj.data.uv_layers["sb_atlas"]
        material = bpy.data.materials.new(f"M_{obj.name}")
        cycles_bake._ensure_nodes(material)
        node = material.node_tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        material.node_tree.nodes.active = node
        obj.data.materials.clear()
        obj.data.materials.append(material)
    bpy.ops.object.select_all(action="DESELECT")
    for obj in objects:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    assert bpy.ops.object.bake(type="AO", margin=0, use_clear=False, target="IMAGE_TEXTURES") == {"FINISHED"}
    theirs = np.empty(96 * 96 * 4, np.float32)
    image.pixels.foreach_get(theirs)
    theirs = theirs.reshape(96, 96, 4)
    covered = theirs[..., 3] > 0
    np.testing.assert_array_equal(ours[..., 1] > 0, covered)        # the same texels, texel for texel
    difference = ours[covered, 0] - theirs[covered, 0]
    rmse = float(np.sqrt(np.mean(difference ** 2)))
    print(f"atlas against Cycles ({SPP} spp): {int(covered.sum()):,} texels, AO RMSE {rmse:.4f}, mean difference "
          f"{difference.mean():+.5f}")
    # Measured 0.0048 and -0.0004 (Cycles' noise at 1024 spp, and its jittered footprint against ours).
    assert rmse < 0.01 and abs(difference.mean()) < 0.002, (rmse, difference.mean())
    assert covered.sum() > 0.3 * 96 * 96 and np.ptp(theirs[covered, 0]) > 0.3   # a real AO over three objects
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def test_texel_density_sizes_each_objects_image_from_its_surface(scene, tmp_path):
    from addon import image_formats

    out = tmp_path / "out"
    log = _run(scene, "--objects", "Ground,Cube", "--texel-density", "16", "--resolution", "8", "--out", out)
    # The 4 x 4 m ground fills its UV square: 64 a side; the 1 m cube's six faces cover 3/8 of it:
    # 16 * sqrt(6 / 0.375) = 64 too.
    for name, side in (("Ground", 64), ("Cube", 64)):
        pixels, _, _ = image_formats.read(out / f"{name}.ao.exr")
        assert pixels.shape[:2] == (side, side), name
        assert f"Target {name}:" in log and f"{side}x{side} (16 texels per metre)" in log


def test_a_shared_uv_map_bakes_one_image_and_says_where_the_objects_overlap(scene, tmp_path):
    from addon import image_formats

    out = tmp_path / "out"
    _run(scene, "--objects", "Ground,Cube", "--layout", "shared-uv", "--atlas-name", "Level", "--size", "32",
         "--resolution", "8", "--format", "png8", "--out", out)
    assert sorted(p.name for p in out.iterdir()) == ["Level.ao.png", "report.json"]
    pixels, channels, _ = image_formats.read(out / "Level.ao.png")
    assert pixels.shape == (32, 32, 1) and channels == ("Y",)
    report = json.loads((out / "report.json").read_text())
    # Both objects' own UV maps fill the same square: the bake says so.
    assert any("their UV maps overlap" in w for w in report["warnings"]), report["warnings"]
