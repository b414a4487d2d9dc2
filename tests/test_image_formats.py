"""The files engines take (addon/image_formats.py, addon/channel_packing.py), read back with
OpenImageIO.

A box on a ground is baked once through the command line in 32-bit float OpenEXR (the values as
the engine computed them); every other format must hold those values as the format's table says:
16-bit half within half's rounding, the integer formats quantised from [0, 1], irradiance
sRGB-encoded only in 8 bits, AO one grey channel and linear, bent normals as a normal map (0.5 +
0.5 xyz, DirectX's green 1 - OpenGL's).  Channel packing writes AO into the red channel of a new
file and of an existing image (its other channels kept), and into one channel of an existing
colour attribute.
"""
from __future__ import annotations

import io
import json
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
pytest.importorskip("OpenImageIO")

from addon import batch, channel_packing, image_formats, outputs  # noqa: E402
from addon.previews import srgb_encode  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import box_on_ground, ensure_registered, select_only, uniform_world  # noqa: E402

BAKE = ["--objects", "Ground", "--outputs", "ao,bent_normal,irradiance", "--size", "32", "--resolution", "16",
        "--margin", "2", "--bent-normal-space", "tangent"]


def cli(*args):
    """The command line, in this process (``addon.batch.main``): (status, stderr) as a result."""
    stdout, stderr = io.StringIO(), io.StringIO()
    status = batch.main([str(a) for a in args], stdout=stdout, stderr=stderr)
    return types.SimpleNamespace(returncode=status, stderr=stderr.getvalue(), stdout=stdout.getvalue())


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A ground with a box, a second image 'ORM' (G = 0.25, B = 0.75) and a colour attribute 'Col' on the box."""
    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    ground, cube = box_on_ground()
    uniform_world((0.9, 0.8, 0.7))
    select_only(ground)
    orm = bpy.data.images.new("ORM", 32, 32, alpha=True, float_buffer=False)
    orm.colorspace_settings.name = "Non-Color"
    pixels = np.zeros((32, 32, 4), np.float32)
    pixels[..., 1], pixels[..., 2], pixels[..., 3] = 0.25, 0.75, 1.0
    orm.pixels.foreach_set(pixels.ravel())
    orm.pack()
    orm.use_fake_user = True
    colours = cube.data.color_attributes.new("Col", "BYTE_COLOR", "POINT")
    colours.data.foreach_set("color_srgb", np.tile([0.1, 0.2, 0.3, 0.4], len(colours.data)).astype(np.float32))
    path = tmp_path_factory.mktemp("formats") / "formats.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return path


@pytest.fixture(scope="module")
def float_bake(scene, tmp_path_factory):
    out = tmp_path_factory.mktemp("exr32")
    result = cli(scene, *BAKE, "--out", out)
    assert result.returncode == 0, result.stderr
    return {name: image_formats.read(out / f"Ground.{name}.exr") for name in ("ao", "bent_normal", "irradiance")}


@pytest.mark.parametrize("fmt", ["exr16", "png8", "png16", "tiff16"])
def test_each_format_holds_the_float_bake_as_its_table_says(scene, float_bake, tmp_path, fmt):
    key = fmt.upper()
    result = cli(scene, *BAKE, "--format", fmt, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    suffix = image_formats.FORMATS[key].suffix
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["settings"]["properties"]["file_format"] == key
    for name in ("ao", "bent_normal", "irradiance"):
        pixels, channels, header = image_formats.read(tmp_path / f"Ground.{name}{suffix}")
        reference, reference_channels, _ = float_bake[name]
        values = reference[..., :-1]
        covered = reference[..., -1] > 0
        if fmt == "exr16":
            assert channels == reference_channels and header["format"] == "half"
            np.testing.assert_allclose(pixels, reference, rtol=1e-3, atol=1e-3)
            continue
        bits = image_formats.FORMATS[key].bits
        step = 1.0 / (2 ** bits - 1)
        assert header["format"] == ("uint8" if bits == 8 else "uint16")
        expected = np.clip(values, 0.0, 1.0)
        if name == "bent_normal":  # a normal map, OpenGL's green
            expected = 0.5 + 0.5 * values
        colour = name == "irradiance"
        if colour and bits == 8:
            expected = srgb_encode(expected)
        assert channels == (("Y",) if name == "ao" else ("R", "G", "B"))      # AO: one grey channel, no alpha
        if suffix == ".png":
            assert header["oiio:ColorSpace"] == ("sRGB" if colour and bits == 8 else "lin_rec709")
        np.testing.assert_allclose(pixels[covered], expected[covered], atol=0.51 * step + 1e-6)
        assert np.all(pixels[~covered] == 0.0)


def test_directx_normals_flip_the_green_of_opengls(scene, tmp_path):
    maps = {}
    for encoding in ("opengl", "directx"):
        out = tmp_path / encoding
        result = cli(scene, *BAKE, "--outputs", "bent_normal", "--bent-normal-encoding", encoding, "--out", out)
        assert result.returncode == 0, result.stderr
        maps[encoding], _, _ = image_formats.read(out / "Ground.bent_normal.exr")
    covered = maps["opengl"][..., 3] > 0
    gl, dx = maps["opengl"][covered], maps["directx"][covered]
    np.testing.assert_allclose(dx[:, [0, 2]], gl[:, [0, 2]], atol=1e-6)
    np.testing.assert_allclose(dx[:, 1], 1.0 - gl[:, 1], atol=1e-6)
    assert gl[:, :3].min() >= 0.0 and gl[:, :3].max() <= 1.0
    # Unit vectors, encoded: |2 c - 1| = 1 (margins average neighbours, so only the baked texels).
    np.testing.assert_allclose(np.linalg.norm(2.0 * gl[:, :3] - 1.0, axis=1)[gl[:, 3] > 0], 1.0, atol=2e-3)


def test_ao_packed_into_a_new_file_and_into_an_existing_image(scene, float_bake, tmp_path):
    ao = float_bake["ao"][0][..., 0]
    covered = float_bake["ao"][0][..., 1] > 0
    new = tmp_path / "new"
    result = cli(scene, *BAKE, "--outputs", "ao", "--format", "png8", "--pack", "R=ao,G=keep,B=0.5", "--out", new)
    assert result.returncode == 0, result.stderr
    pixels, channels, header = image_formats.read(new / "Ground.packed.png")
    assert channels == ("R", "G", "B") and header["oiio:ColorSpace"] == "lin_rec709"   # data: no sRGB curve
    np.testing.assert_allclose(pixels[covered, 0], ao[covered], atol=0.51 / 255)
    assert np.all(pixels[..., 1] == 0.0) and np.allclose(pixels[..., 2], 128 / 255)
    into = tmp_path / "into"
    saved = tmp_path / "packed.blend"
    result = cli(scene, *BAKE, "--outputs", "ao", "--format", "png16", "--pack", "R=ao", "--pack-into", "ORM",
                 "--save-blend", saved, "--out", into)
    assert result.returncode == 0, result.stderr
    pixels, _, _ = image_formats.read(into / "Ground.packed.png")
    np.testing.assert_allclose(pixels[covered, 0], ao[covered], atol=0.51 / 255)  # the image is 8-bit
    np.testing.assert_allclose(pixels[..., 1], 64 / 255, atol=1e-4)     # G and B as the image held them
    np.testing.assert_allclose(pixels[..., 2], 191 / 255, atol=1e-4)
    bpy.ops.wm.open_mainfile(filepath=str(saved), load_ui=False)
    image = bpy.data.images["ORM"]
    stored = np.empty(32 * 32 * 4, np.float32)
    image.pixels.foreach_get(stored)
    stored = stored.reshape(32, 32, 4)
    np.testing.assert_allclose(stored[covered, 0], ao[covered], atol=0.51 / 255)
    np.testing.assert_allclose(stored[~covered, 0], 0.0)
    np.testing.assert_allclose(stored[..., 1], 64 / 255, atol=1e-6)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def test_ao_into_one_channel_of_a_colour_attribute(scene, tmp_path):
    saved = tmp_path / "vertex.blend"
    result = cli(scene, "--objects", "Cube", "--target", "vertex", "--outputs", "ao", "--resolution", "16",
                 "--pack", "G=ao", "--pack-into", "Col", "--save-blend", saved, "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(saved), load_ui=False)
    mesh = bpy.data.objects["Cube"].data
    colours = np.empty(len(mesh.vertices) * 4, np.float32)
    mesh.color_attributes["Col"].data.foreach_get("color_srgb", colours)
    ao = np.empty(len(mesh.vertices) * 4, np.float32)
    mesh.attributes["sb_ao"].data.foreach_get("color", ao)
    colours, ao = colours.reshape(-1, 4), ao.reshape(-1, 4)
    np.testing.assert_allclose(colours[:, 1], ao[:, 0], atol=0.51 / 255)   # the bytes hold AO, not sRGB(AO)
    np.testing.assert_allclose(colours[:, [0, 2, 3]], np.tile([0.1, 0.3, 0.4], (len(colours), 1)), atol=0.51 / 255)
    assert ao[:, 0].min() < 0.5 < ao[:, 0].max()  # the ground darkens the box's bottom: a real AO, not ones
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def test_what_cannot_be_written_is_refused_with_one_line(scene, tmp_path):
    for arguments, message in ((["--outputs", "sh1", "--format", "png8"], "write it as exr32 or exr16"),
                               (["--outputs", "vector_irradiance", "--format", "tiff16"], "exr32 or exr16"),
                               (["--pack", "R=irradiance"], "has 3 values; name one"),
                               (["--pack", "Q=ao"], "CHANNEL one of R, G, B, A"),
                               (["--pack", "R=2"], "must be in [0, 1]"),
                               (["--format", "jpeg"], "choose from exr32")):
        result = cli(scene, *BAKE, *arguments, "--out", tmp_path / "out")
        assert result.returncode == 2, (arguments, result.stderr)
        assert message in result.stderr.splitlines()[-1], (arguments, result.stderr)
    result = cli(scene, *BAKE, "--pack", "R=ao", "--pack-into", "Missing", "--out", tmp_path / "out")
    assert result.returncode == 1 and "no image 'Missing' to pack into" in result.stderr.splitlines()[-1]


def test_registry_states_how_each_output_is_stored():
    # Integer files take AO and irradiance (clipped), bent normals as normal maps, not SH or vector irradiance.
    for key, fits in (("ao", True), ("bent_normal", True), ("irradiance", True), ("vector_irradiance", False),
                      ("sh1", False)):
        assert (image_formats.check("PNG8", outputs.REGISTRY[key]) is None) == fits, key
        assert image_formats.check("EXR16", outputs.REGISTRY[key]) is None
    assert image_formats.colour_space("PNG8", True) == "sRGB"
    assert image_formats.colour_space("PNG16", True) == "Linear Rec.709"
    assert image_formats.colour_space("PNG8", False) == "Non-Color (linear data)"
    settings = BakeSettings(outputs=("bent_normal",), bent_normal_encoding="DIRECTX")
    assert outputs.REGISTRY["bent_normal"].encoding(settings) is outputs.DIRECTX
    assert outputs.REGISTRY["ao"].encoding(settings) is None
    packing = channel_packing.parse("g=ao, b=bent_normal.Y, A=1")
    assert channel_packing.describe(packing) == "R=keep,G=ao,B=bent_normal.Y,A=1"
    assert BakeSettings(outputs=("irradiance",), pack="R=ao").outputs == ("ao", "irradiance")  # what it reads
