"""Seeing the bake (addon/blender/preview.py, addon/previews.py): the viewport preview after a UI
bake and the rendered pictures of ``--previews``.

- An output's Blender images turned back into its OpenEXR channels (the preview colours' input).
- The viewport preview: a stand-in shows the display colours (its image holds exactly the PNG
  preview's colours), the target is hidden, the viewports are switched; the user's materials,
  meshes and objects are untouched; ending it (the button again, a bake, saving or loading a
  file) deletes all it made and puts every setting back; a saved file holds none of it.
  Images (one image, several groups, UDIM tiles) and colour attributes.
- The rendered picture: a lone cube's bent normals, whose faces have one colour each, come out
  in those colours; the command line writes <object>.<output>.render.png beside the previews.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from addon import previews
from addon.outputs import REGISTRY, names

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("output", names())
def test_images_back_to_the_files_channels(output):
    from addon.settings import BakeSettings

    rng = np.random.default_rng(3)
    settings = BakeSettings(outputs=(output,), sh_bands=3, sh_layout="UNITY")
    layout = REGISTRY[output]
    values = rng.normal(size=(7,) + layout.shape(settings))
    groups = {}
    for group, part in layout.split(values, settings).items():
        rgba = np.ones((1, 7, 4))
        rgba[0, :, :3] = part if part.shape[1] == 3 else part[:, :1]
        groups[group] = rgba
    pixels, channels = previews.channels_from_groups(output, groups, settings)
    assert channels == layout.channels(settings) + ("A",)
    np.testing.assert_allclose(pixels[0, :, :-1], layout.exr_values(values, settings), rtol=1e-6)
    # Its preview draws from those channels.
    assert previews.preview_rgb(output, pixels, channels).shape == (1, 7, 3)


def test_srgb_decode_inverts_the_encoding():
    v = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(previews.srgb_encode(previews.srgb_decode(v)), v, atol=1e-12)


bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.blender import images, preview  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import generate  # noqa: E402
from tests.addon_support import blank, box_on_ground, select_only, uniform_world  # noqa: E402

__all__ = ["blank"]


def _snapshot():
    """What the user owns: objects (with visibility and material slots), meshes, materials and
    their node trees, images; and the viewports' shading."""
    def nodes(material):
        return sorted(n.bl_idname for n in material.node_tree.nodes) if material.node_tree else []

    return {
        "objects": {ob.name: (ob.hide_get(), ob.select_get(),
                              [s.material.name if s.material else None for s in ob.material_slots])
                    for ob in bpy.data.objects},
        "active": bpy.context.view_layer.objects.active.name if bpy.context.view_layer.objects.active else None,
        "meshes": sorted(m.name for m in bpy.data.meshes),
        "materials": {m.name: nodes(m) for m in bpy.data.materials},
        "images": sorted(i.name for i in bpy.data.images),
        "shading": [(s.shading.type, s.shading.light, s.shading.color_type) for s in preview._viewports()],
    }


def _scene():
    ground, cube = box_on_ground()
    uniform_world()
    material = bpy.data.materials.new("Paint")
    cube.data.materials.append(material)
    select_only(cube)
    return ground, cube


def test_viewport_preview_shows_the_display_colours_and_leaves_nothing(blank):
    _, cube = _scene()
    report = engine.bake(bpy.context, BakeSettings(outputs=("ao", "sh1"), quality="DRAFT", width=32, height=32))
    before = _snapshot()
    assert before["shading"], "the test needs a 3D Viewport (the startup file has some)"
    shown = preview.show(bpy.context, report.baked, "sh1")
    assert shown == ["SB Preview Cube"] and preview.active_output() == "sh1"
    stand_in = bpy.data.objects["SB Preview Cube"]
    assert cube.hide_get() and not stand_in.hide_get() and stand_in.hide_render
    assert all(s[:3] == ("SOLID", "FLAT", "TEXTURE") for s in _snapshot()["shading"])
    # The stand-in's image holds the preview colours of the four SH images (linear: decoded).
    texture = next(n for n in stand_in.active_material.node_tree.nodes if n.type == "TEX_IMAGE")
    shown_pixels = np.empty(32 * 32 * 4, np.float32)
    texture.image.pixels.foreach_get(shown_pixels)
    groups = {}
    for group in REGISTRY["sh1"].groups():
        pixels = np.empty(32 * 32 * 4, np.float32)
        bpy.data.images[f"Cube_sh1_{group}"].pixels.foreach_get(pixels)
        groups[group] = pixels.reshape(32, 32, 4)
    expected = previews.preview_rgb("sh1", *previews.channels_from_groups("sh1", groups))
    np.testing.assert_allclose(previews.srgb_encode(shown_pixels.reshape(32, 32, 4)[..., :3]), expected, atol=1e-5)
    # The occluder export never sees the stand-in.
    from addon.blender.export import collect_occluders

    assert "SB Preview Cube" not in collect_occluders(bpy.context.evaluated_depsgraph_get(), arrays=False).objects
    assert preview.remove() and not preview.is_active()
    assert _snapshot() == before


def test_preview_of_attributes_and_udim_tiles(blank):
    _, cube = _scene()
    report = engine.bake(bpy.context, BakeSettings(outputs=("bent_normal",), quality="DRAFT", target="ATTRIBUTE"))
    before = _snapshot()
    preview.show(bpy.context, report.baked, "bent_normal")
    stand_in = bpy.data.objects["SB Preview Cube"]
    colours = stand_in.data.color_attributes.active_color
    assert colours.name == preview.ATTRIBUTE and all(s[2] == "VERTEX" for s in _snapshot()["shading"])
    assert preview.ATTRIBUTE not in cube.data.attributes
    preview.remove()
    assert _snapshot() == before

    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    (path,) = generate.ensure_scenes(["udim_strip"])
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    report = engine.bake(bpy.context, BakeSettings(outputs=("ao",), quality="DRAFT", image_source="ACTIVE_NODE"),
                         targets=["Strip"])
    preview.show(bpy.context, report.baked, "ao")
    texture = next(n for n in bpy.data.objects["SB Preview Strip"].active_material.node_tree.nodes
                   if n.type == "TEX_IMAGE")
    assert texture.image.source == "TILED" and sorted(t.number for t in texture.image.tiles) == [1001, 1002, 1011]
    tiles = images.tile_pixels(texture.image)
    baked = images.tile_pixels(bpy.data.images["StripTiles"])
    for number, pixels in baked.items():
        expected = previews.preview_rgb("ao", *previews.channels_from_groups("ao", {"": pixels}))
        np.testing.assert_allclose(previews.srgb_encode(tiles[number][..., :3]), expected, atol=1e-5)
    preview.remove()


def test_a_bake_a_save_and_a_load_end_the_preview(blank, tmp_path):
    _scene()
    props = bpy.context.scene.silhouette_bake
    props.width = props.height = 32
    props.quality = "DRAFT"
    bpy.ops.silhouette_bake.bake()  # the operator: it remembers what it wrote for the Preview buttons
    assert preview.last_outputs(bpy.context.scene) == ["ao"]
    before = _snapshot()
    assert bpy.ops.silhouette_bake.preview(output="ao") == {"FINISHED"} and preview.is_active()
    assert bpy.ops.silhouette_bake.preview(output="ao") == {"FINISHED"} and not preview.is_active()  # a toggle
    assert _snapshot() == before
    bpy.ops.silhouette_bake.preview(output="ao")
    props.width = props.height = 16
    bpy.ops.silhouette_bake.bake()
    assert not preview.is_active() and "SB Preview Cube" not in bpy.data.objects
    bpy.ops.silhouette_bake.preview(output="ao")
    saved = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))
    assert not preview.is_active() and not bpy.data.objects["Cube"].hide_get()
    bpy.ops.silhouette_bake.preview(output="ao")
    bpy.ops.wm.open_mainfile(filepath=str(saved), load_ui=False)
    assert not preview.is_active() and preview.last_outputs(bpy.context.scene) == []
    assert not [b.name for c in (bpy.data.objects, bpy.data.materials, bpy.data.images, bpy.data.meshes)
                for b in c if preview.TAG in b]
    assert not bpy.data.objects["Cube"].hide_get()


def test_the_rendered_picture_shows_the_display_colours(blank, tmp_path):
    uniform_world()
    bpy.ops.mesh.primitive_cube_add(size=1.0)
    report = engine.bake(bpy.context, BakeSettings(outputs=("bent_normal",), quality="DRAFT", width=32, height=32),
                         targets=["Cube"])
    before = _snapshot()
    path = tmp_path / "cube.png"
    preview.render_picture(bpy.context, report.baked[0], path, size=(200, 150))
    assert _snapshot() == before and [s.name for s in bpy.data.scenes] == ["Scene"]
    import OpenImageIO as oiio

    reader = oiio.ImageInput.open(str(path))
    pixels = reader.read_image("uint8")
    reader.close()
    opaque = pixels[..., 3] == 255
    assert 0.1 < opaque.mean() < 0.9  # the cube, framed, on a transparent background
    # A lone cube's bent normals are its face normals: one display colour per face, 0.5 + 0.5 n.
    faces = 255 * (0.5 + 0.5 * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]))
    rgb = pixels[opaque][:, :3].astype(np.float64)
    nearest = np.abs(rgb[:, None, :] - faces[None]).max(axis=2).min(axis=1)
    assert (nearest <= 2).mean() > 0.95  # all but the anti-aliased edges
    assert len(np.unique(np.argmin(np.abs(rgb[:, None, :] - faces[None]).max(axis=2), axis=1))) == 3  # faces seen


def test_cli_previews_write_rendered_pictures(tmp_path):
    (path,) = generate.ensure_scenes(["demo"])
    result = subprocess.run([sys.executable, "-m", "addon.batch", str(path), "--objects", "Cube", "--outputs",
                             "ao,irradiance", "--size", "32", "--resolution", "8", "--previews", "--out",
                             str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "Cube.ao.exr", "Cube.ao.png", "Cube.ao.render.png", "Cube.irradiance.exr", "Cube.irradiance.png",
        "Cube.irradiance.render.png", "report.json"]
    report = json.loads((tmp_path / "report.json").read_text())
    assert [o["render"] for o in report["objects"][0]["outputs"]] == ["Cube.ao.render.png",
                                                                     "Cube.irradiance.render.png"]
    # Without --previews a later run removes the pictures of the same object and output, as the PNGs.
    result = subprocess.run([sys.executable, "-m", "addon.batch", str(path), "--objects", "Cube", "--size", "32",
                             "--resolution", "8", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                            timeout=180)
    assert result.returncode == 0, result.stderr
    assert not (tmp_path / "Cube.ao.render.png").exists() and (tmp_path / "Cube.irradiance.render.png").exists()
