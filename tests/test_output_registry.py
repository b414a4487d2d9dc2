"""The output registry (addon/outputs.py) is the one place an output is stated.

A throw-away output is added to the registry (and only there): the visible solid angle of the
hemisphere over 2 pi, a grey value in [0, 1], derived from the core's visibility moments.  The
panel then has its switch and draws it, the command line takes ``--outputs <it>`` and lists it,
the plan names it, a bake through the command line writes its OpenEXR file
(``<object>.<output>.exr``) and report entry, and a bake into attributes writes its colour
attribute.  Its values are checked against the closed form (an open plane sees the whole
hemisphere: 1) and against the box's shadow (below 1 next to the box, as the AO is).
"""
from __future__ import annotations

import io
import json
import math
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import batch, exr, outputs  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import (blank, box_on_ground, ensure_registered, ensure_unregistered,  # noqa: E402
                                 select_only, uniform_world)
from tests.test_addon_ui import CheckingLayout  # noqa: E402

__all__ = ["blank"]

KEY = "open_sky"


def _open_sky(moments: outputs.Moments) -> np.ndarray:
    return np.clip(moments.solid_angle / (2.0 * math.pi), 0.0, 1.0)


THROW_AWAY = outputs.Output(
    KEY, "Open Sky", "The visible fraction of the hemisphere (a test's output)", axes=(), group_axis=None,
    value_range=(0.0, 1.0), derive=_open_sky, radiance=False, bounded=True, attribute_type="FLOAT_COLOR",
    colour_space=outputs.DATA, preview=outputs.Preview(lambda channel: np.repeat(channel("Y")[..., None], 3, axis=2)))


@pytest.fixture
def with_throw_away(blank):
    """The registry with the throw-away output, the add-on registered again to pick it up."""
    ensure_unregistered()
    outputs.REGISTRY[KEY] = THROW_AWAY
    ensure_registered()
    try:
        bpy.ops.wm.read_homefile(use_empty=True, app_template="")
        yield THROW_AWAY
    finally:
        ensure_unregistered()
        del outputs.REGISTRY[KEY]
        ensure_registered()
        bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def test_every_entry_is_complete_and_its_names_follow_its_axes():
    for output in outputs.REGISTRY.values():
        assert output.cli_name == output.key and output.property_name == f"use_{output.key}"
        for s in (BakeSettings(outputs=(output.key,)), BakeSettings(outputs=(output.key,), sh_bands=5)):
            assert len(output.channels(s)) == int(np.prod(output.shape(s))) and "A" not in output.channels(s)
            assert output.group_size(s) <= 3 and len(output.groups(s)) * output.group_size(s) == output.channel_count(s)
        assert all(hasattr(BakeSettings(), name) for name in output.settings_used)
        assert output.colour_space in (outputs.LINEAR, outputs.DATA)
        assert (output.space_setting == "") == (output.to_space is None)
    assert outputs.sh_coefficients(3)[4:] == ("L2m2", "L2m1", "L20", "L21", "L22")
    # An axis whose length a setting chooses (SH of N bands): the layout follows the settings.
    sized = outputs.Axis("coefficient", lambda settings: outputs.sh_coefficients(settings.sh_bands))
    sh = outputs.Output("sh_test", "SH", "", axes=(outputs.COLOUR, sized), group_axis=1, value_range=(-1, 1),
                        derive=None, radiance=True, bounded=False, attribute_type="FLOAT_VECTOR",
                        colour_space=outputs.DATA, preview=None)
    three = types.SimpleNamespace(sh_bands=3)
    assert sh.channel_count(three) == 27 and sh.groups(three)[-1] == "L22" and sh.channels(three)[9] == "G.L00"
    with pytest.raises(ValueError, match="depends on the bake's settings"):
        sh.groups()
    values = np.arange(2 * 3 * 9, dtype=float).reshape(2, 3, 9)
    np.testing.assert_array_equal(sh.split(values, three)["L21"], values[:, :, 7])
    # Integer encodings: a bent normal as a normal map, OpenGL or DirectX.
    v = np.array([[0.6, -0.8, 0.0]])
    np.testing.assert_allclose(outputs.SIGNED.encode(v), [[0.8, 0.1, 0.5]])
    directx = outputs.Encoding("signed_directx", 0.5, 0.5, flip_green=True)
    np.testing.assert_allclose(directx.encode(v), [[0.8, 0.9, 0.5]])


def test_a_throw_away_output_is_offered_everywhere(with_throw_away, tmp_path):
    # The panel: its switch, drawn among the outputs, and what it brings (the AO distance).
    props = bpy.context.scene.silhouette_bake
    rna = props.bl_rna.properties[THROW_AWAY.property_name]
    assert rna.name == "Open Sky" and not rna.default
    ground, cube = box_on_ground()
    uniform_world()
    select_only(ground)
    props.use_ao, props.use_open_sky = False, True
    layout = CheckingLayout()
    bpy.types.SILHOUETTE_BAKE_PT_render.draw(types.SimpleNamespace(layout=layout), bpy.context)
    assert THROW_AWAY.property_name in layout.props and "ao_distance_mode" in layout.props
    assert BakeSettings.from_scene(bpy.context.scene).outputs == (KEY,)
    # The command line: the flag takes it, --help lists it, every panel property has its flag.
    assert batch.parser().parse_args(["--outputs", "ao,open-sky"]).outputs == ("ao", KEY)
    assert KEY in batch.parser().format_help() and batch.property_flags()[THROW_AWAY.property_name] == "--outputs"
    # The plan names it and counts its image.
    plan = engine.plan(bpy.context, BakeSettings(outputs=(KEY, "ao"), resolution=16, width=16, height=16))
    assert plan.lines()[0] == "Outputs: Ambient Occlusion, Open Sky"
    assert "2 new images 16x16" in plan.targets[0].destination
    # The files: a bake through the command line writes <object>.<output>.exr and its report entry.
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), check_existing=False)
    out = tmp_path / "out"
    stdout, stderr = io.StringIO(), io.StringIO()
    status = batch.main([str(blend), "--objects", "Ground", "--outputs", "ao,open_sky", "--size", "24",
                         "--resolution", "16", "--margin", "0", "--ao-distance", "0.3", "--out", str(out)],
                        stdout=stdout, stderr=stderr)
    assert status == 0, stderr.getvalue()
    assert sorted(p.name for p in out.iterdir()) == ["Ground.ao.exr", "Ground.open_sky.exr", "report.json"]
    pixels, channels = exr.read_exr(out / "Ground.open_sky.exr")
    ao, _ = exr.read_exr(out / "Ground.ao.exr")
    assert channels == ("Y", "A")
    report = json.loads((out / "report.json").read_text())
    (entry,) = [o for o in report["objects"][0]["outputs"] if o["output"] == KEY]
    assert entry["label"] == "Open Sky" and entry["file"] == "Ground.open_sky.exr" and entry["channels"] == ["Y", "A"]
    filled = pixels[..., 1] > 0
    value = pixels[..., 0][filled]
    assert filled.sum() > 100 and np.all((value >= 0.0) & (value <= 1.0))
    # Closed form: texels with no occluder within the AO distance see the whole hemisphere (AO 1) ...
    open_sky = ao[..., 0][filled] > 1.0 - 1e-6
    assert open_sky.sum() > 50
    np.testing.assert_allclose(value[open_sky], 1.0, atol=1e-6)
    # ... and next to the box less of it.
    assert value.min() < 0.9 and np.all(value[~open_sky] < 1.0)
    # Attributes: its colour attribute, through the engine.
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)
    report = engine.bake(bpy.context, BakeSettings(outputs=(KEY,), resolution=16, target="ATTRIBUTE"), ["Cube"])
    assert report.attributes == ["Cube: sb_open_sky"]
    attribute = bpy.data.objects["Cube"].data.attributes["sb_open_sky"]
    assert attribute.data_type == "FLOAT_COLOR" and attribute.domain == "POINT"
