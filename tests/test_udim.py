"""UDIM: baking into every tile of a tiled image, margins per tile, one OpenEXR file per tile.

- Which tiles a UV layout reaches (addon/texels.py udim_tiles).
- Into the tile set of blend_scenes/udim_strip.blend (tiles 1001, 1002 at 64 x 64 and 1011 at
  32 x 32, a cube, a sphere and a torus over a strip unwrapped across them): texel by texel
  against Cycles' UDIM bake of the same tiles (the stored reference, margin 2 in every tile: the
  same texels filled, AO within its documented excess and bias, tests/regression_support.py).
- New UDIM images (Bake > UDIM Tiles): a tile per tile the UVs reach, the same values.
- What is kept: an existing tile's texels that the bake does not reach, the image's file path;
  the tiles are packed and survive saving the .blend.
- The command line: <object>.<output>.<tile>.exr, equal to the engine's tiles; refusals.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from addon.texels import udim_tile_origin, udim_tiles

ROOT = Path(__file__).resolve().parent.parent


def test_tiles_a_layout_reaches():
    uvs = np.array([[[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]],      # 1001
                    [[1.0, 0.0], [2.0, 0.0], [1.5, 1.0]],      # 1002 only: it touches 1001 at u = 1
                    [[0.5, 1.5], [1.5, 1.5], [1.0, 1.8]],      # across 1011 and 1012
                    [[-1.0, 0.0], [-0.5, 0.0], [-0.7, 0.3]],   # left of every tile
                    [[9.5, 0.2], [10.5, 0.2], [9.9, 0.8]]])    # beyond u = 10: not a UDIM tile
    tiles, outside = udim_tiles(uvs)
    assert {t: list(v) for t, v in tiles.items()} == {1001: [0], 1002: [1], 1011: [2], 1012: [2]}
    assert outside == 2
    assert udim_tile_origin(1001) == (0, 0) and udim_tile_origin(1012) == (1, 1) and udim_tile_origin(1100) == (9, 9)
    with pytest.raises(ValueError, match="not a UDIM tile"):
        udim_tile_origin(1000)


bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402
from tests import regression_support as judge  # noqa: E402
from tests.addon_support import blank  # noqa: E402

__all__ = ["blank"]
RESOLUTION = 128


@pytest.fixture
def strip(blank):
    (path,) = generate.ensure_scenes(["udim_strip"])
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return path


def _settings(**kwargs):
    # Cycles' texel footprint: the cube stands on the strip, and its contact shadow bends within texels.
    base = dict(outputs=("ao",), quality="CUSTOM", resolution=RESOLUTION, image_source="ACTIVE_NODE", margin=2,
                threads=2, samples_per_axis=4, texel_footprint="CYCLES", antialiasing="EVERY_TEXEL",
                margin_type="EXTEND")  # as the references were baked
    base.update(kwargs)
    return BakeSettings(**base)


def key_of(tile):
    """The tile's name in docs/regression_figures.json."""
    return f"udim_strip/Strip ao tile {tile}"


def _tile_comparison(tile, ours, theirs, noise):
    filled = theirs[..., 3] > 0.5
    return judge.compare(key_of(tile), "ao", ours[filled], theirs[filled], noise)


def test_every_tile_as_cycles_bakes_it(strip, report_figure):
    """Each tile texel by texel against Cycles' (its documented excess and bias, tests/regression_support.py);
    the bake's write step run with deliberate errors in the core's output fails them."""
    reference, entry = references.load_tiles("udim_strip", "Strip", "ao")
    record = json.loads((references.REFERENCES / "udim_strip.json").read_text())
    assert record["geometry_checksums"] == generate.scene_checksums(), "udim_strip changed since its reference"
    prepared = engine.prepare(bpy.context, _settings(), targets=["Strip"])
    written, report = judge.write_perturbed(prepared, prepared.compute_points(),
                                            lambda: cycles_bake.read_tiles(bpy.data.images["StripTiles"]))
    assert report.images == ["StripTiles"]
    ours = written[None]
    assert sorted(ours) == sorted(reference) == list(generate.UDIM_TILES)
    noise = entry["noise"]["rmse"]
    for tile, theirs in reference.items():
        assert ours[tile].shape == theirs.shape == (generate.UDIM_TILES[tile],) * 2 + (4,)
        filled = theirs[..., 3] > 0.5
        np.testing.assert_array_equal(ours[tile][..., 3] > 0, filled, err_msg=f"tile {tile}: other texels filled")
        comparison = _tile_comparison(tile, ours[tile], theirs, noise)
        judge.record(comparison)
        report_figure(f"{judge.line(comparison)} ({theirs.shape[1]}x{theirs.shape[0]}, margin 2, filled as Cycles)")
        assert not judge.excess_failure(comparison), judge.excess_failure(comparison)
        assert not judge.bias_failure(comparison), judge.bias_failure(comparison)
        assert 0.05 < float(1.0 - theirs[filled, 0].min())  # something occludes in every tile
        for perturbation in judge.PERTURBATIONS:
            if perturbation.name in written:
                wrong = _tile_comparison(tile, written[perturbation.name][tile], theirs, noise)
                judge.record_rejections(perturbation, [wrong])
                assert judge.rejections(wrong), f"'{perturbation.name}' passes tile {tile}"


def test_new_udim_images_hold_the_same_tiles(strip):
    engine.bake(bpy.context, _settings(), targets=["Strip"])
    into_existing = cycles_bake.read_tiles(bpy.data.images["StripTiles"])
    report = engine.bake(bpy.context, _settings(image_source="NEW", use_udim=True, width=64, height=64),
                         targets=["Strip"])
    image = bpy.data.images["Strip_ao"]
    assert report.images == ["Strip_ao"] and image.source == "TILED" and image.packed_file is not None
    assert {t.number: tuple(t.size) for t in image.tiles} == {1001: (64, 64), 1002: (64, 64), 1011: (64, 64)}
    assert image.colorspace_settings.name == "Non-Color"
    new = cycles_bake.read_tiles(image)
    for tile in (1001, 1002):  # the same sizes as the existing tile set: the same values
        np.testing.assert_allclose(new[tile], into_existing[tile], atol=1e-6)
    # A re-bake reuses the image.
    engine.bake(bpy.context, _settings(image_source="NEW", use_udim=True, width=64, height=64), targets=["Strip"])
    assert [im.name for im in bpy.data.images if im.name.startswith("Strip_ao")] == ["Strip_ao"]


def test_unbaked_texels_and_the_file_path_are_kept_and_the_tiles_saved(strip, tmp_path):
    image = bpy.data.images["StripTiles"]
    image.tiles.active = image.tiles.get(1002)
    with bpy.context.temp_override(edit_image=image):
        bpy.ops.image.tile_fill(color=(0.3, 0.3, 0.3, 1.0), width=64, height=64, float=True, alpha=True)
    before = cycles_bake.read_tiles(image)[1002]
    image.filepath_raw = "//textures/strip.<UDIM>.exr"
    engine.bake(bpy.context, _settings(), targets=["Strip"])
    after = cycles_bake.read_tiles(image)
    reference, _ = references.load_tiles("udim_strip", "Strip", "ao")
    baked = reference[1002][..., 3] > 0.5   # what the bake fills (the texels and their margin)
    kept = ~baked
    assert kept.any() and baked.any()
    np.testing.assert_array_equal(after[1002][kept], before[kept])
    assert np.all(before[kept][:, 0] > 0.05)  # the fill, not the clear value
    assert np.all(np.abs(after[1002][baked, 0] - reference[1002][baked, 0]) < 0.1)
    assert image.filepath_raw == "//textures/strip.<UDIM>.exr" and image.packed_file is not None
    saved = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))
    bpy.ops.wm.open_mainfile(filepath=str(saved), load_ui=False)
    reopened = cycles_bake.read_tiles(bpy.data.images["StripTiles"])
    for tile in after:
        np.testing.assert_array_equal(reopened[tile], after[tile])


def test_refusals_say_what_to_do(strip):
    image = bpy.data.images["StripTiles"]
    byte_image = bpy.data.images.new("ByteTiles", 16, 16, tiled=True)
    bpy.data.materials["StripMaterial"].node_tree.nodes["UDIM"].image = byte_image
    with pytest.raises(engine.BakeError, match="8-bit UDIM tile set"):
        engine.bake(bpy.context, _settings(), targets=["Strip"])
    empty = bpy.data.images.new("EmptyTiles", 16, 16, float_buffer=True, tiled=True)
    empty.tiles.new(tile_number=1002)
    bpy.data.materials["StripMaterial"].node_tree.nodes["UDIM"].image = empty
    with pytest.raises(engine.BakeError, match="tile 1002 of image 'EmptyTiles' has no pixels"):
        engine.bake(bpy.context, _settings(), targets=["Strip"])
    bpy.data.materials["StripMaterial"].node_tree.nodes["UDIM"].image = image
    plan = engine.plan(bpy.context, _settings(image_source="NEW", width=32, height=32), targets=["Strip"])
    assert any("UVs reach UDIM tiles 1002, 1011" in w and "UDIM Tiles" in w for w in plan.warnings)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=180, env={**os.environ})


def test_cli_writes_one_file_per_tile(tmp_path):
    from addon import exr

    (path,) = generate.ensure_scenes(["udim_strip"])
    result = cli(path, "--image-source", "active-node", "--resolution", str(RESOLUTION), "--margin", "2",
                 "--margin-type", "extend", "--anti-aliasing", "every-texel", "--texel-samples", "4",
                 "--texel-footprint", "cycles", "--previews", "--out", tmp_path / "tiles")
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in (tmp_path / "tiles").iterdir())
    assert names == ["Strip.ao.1001.exr", "Strip.ao.1001.png", "Strip.ao.1002.exr", "Strip.ao.1002.png",
                     "Strip.ao.1011.exr", "Strip.ao.1011.png", "Strip.ao.render.png", "report.json"]
    report = json.loads((tmp_path / "tiles" / "report.json").read_text())
    (item,) = report["objects"][0]["outputs"]
    assert item["file"] is None and [(f["tile"], f["width"]) for f in item["files"]] == [(1001, 64), (1002, 64),
                                                                                          (1011, 32)]
    reference, entry = references.load_tiles("udim_strip", "Strip", "ao")
    for tile, theirs in reference.items():
        pixels, channels = exr.read_exr(tmp_path / "tiles" / f"Strip.ao.{tile}.exr")
        assert channels == ("Y", "A")
        filled = theirs[..., 3] > 0.5
        np.testing.assert_array_equal(pixels[..., 1] > 0, filled)
        comparison = _tile_comparison(tile, pixels, theirs, entry["noise"]["rmse"])
        assert not judge.excess_failure(comparison) and not judge.bias_failure(comparison), judge.line(comparison)
    new = cli(path, "--udim", "--size", "64", "--resolution", str(RESOLUTION), "--margin", "2",
              "--margin-type", "extend", "--anti-aliasing", "every-texel", "--texel-samples", "4",
              "--texel-footprint", "cycles", "--out", tmp_path / "new")
    assert new.returncode == 0, new.stderr
    for tile in (1001, 1002):
        a, _ = exr.read_exr(tmp_path / "new" / f"Strip.ao.{tile}.exr")
        b, _ = exr.read_exr(tmp_path / "tiles" / f"Strip.ao.{tile}.exr")
        np.testing.assert_array_equal(a, b)
