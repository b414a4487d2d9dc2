"""The command line can set every setting of the panel (addon.cli.arguments.property_flags()).

The test walks the panel's property group (``SILHOUETTE_BAKE_PG_settings``), so a property added
to the panel without a flag fails here.  For each property it derives two values from the
property's own RNA definition (type, default, range, enum items), stores one in the scene and
passes the other on the command line, and checks what ``batch.resolve_properties`` settles on:
the flag wins, the scene's value is used without it, the default without both.  Blender's own
settings that stand in for ours (Cycles' bake margin, target, selected to active; the render
threads) are checked where the file set neither.  A few bakes through the real CLI check that
flags that were refused before (``--texel-footprint``) and ``--strip-rule`` reach the engine, and
``--help`` lists every flag.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import batch, exr  # noqa: E402
from addon.blender.props import SILHOUETTE_BAKE_PG_settings  # noqa: E402
from addon.outputs import names  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import blank, box_on_ground, uniform_world  # noqa: E402

__all__ = ["blank"]

ROOT = Path(__file__).resolve().parent.parent
# Every PropertyGroup has these two; they are not settings.
NOT_SETTINGS = {"rna_type", "name"}
BLEND = Path("/nonexistent/parity.blend")   # only its folder is used (the default output folder)


def settings_properties():
    """The property group's properties, from Blender's RNA (registered first: an unregistered
    class has none)."""
    from tests.addon_support import ensure_registered

    ensure_registered()
    found = [p for p in SILHOUETTE_BAKE_PG_settings.bl_rna.properties if p.identifier not in NOT_SETTINGS]
    assert found, "the property group has no properties: it is not registered"
    return found


# For parametrising at collection time, before anything is registered (the same names).
PROPERTY_NAMES = list(SILHOUETTE_BAKE_PG_settings.__annotations__)


def test_every_property_has_a_flag_that_the_parser_knows():
    options = {s for action in batch.parser()._actions for s in action.option_strings}
    help_text = batch.parser().format_help()
    properties = settings_properties()
    assert sorted(p.identifier for p in properties) == sorted(PROPERTY_NAMES)
    missing = [p.identifier for p in properties if p.identifier not in batch.property_flags()]
    assert not missing, f"panel properties without a command-line flag (add them to SETTING_FLAGS): {missing}"
    for name, flag in batch.property_flags().items():
        assert flag in options, f"{name}: {flag} is not an option of the parser"
        assert flag in help_text, f"{name}: --help does not list {flag}"


# --------------------------------------------------------------------------- values from RNA

def _two_values(prop, scene):
    """(stored, given): two different values of ``prop``, both different from its default where
    the type allows (the flag's value may be the default for booleans)."""
    kind = prop.type
    if kind == "BOOLEAN":
        return (not prop.default), prop.default
    if kind == "ENUM":
        items = [item.identifier for item in prop.enum_items]
        others = [i for i in items if i != prop.default]
        return others[0], (others[1] if len(others) > 1 else prop.default)
    if kind in ("INT", "FLOAT"):
        step = 1 if kind == "INT" else 0.25
        low, high = prop.hard_min, prop.hard_max
        values = [v for v in (prop.default + step, prop.default + 2 * step, prop.default - step,
                              prop.default - 2 * step) if low <= v <= high]
        return values[0], values[1]
    if kind == "STRING":
        if prop.subtype == "DIR_PATH":
            return "/tmp/parity_stored", "/tmp/parity_given"
        return "stored_", "given_"
    if kind == "POINTER":
        meshes = sorted(ob.name for ob in scene.objects if ob.type == "MESH")
        return bpy.data.objects[meshes[0]], bpy.data.objects[meshes[1]]
    raise AssertionError(f"{prop.identifier}: no rule for a {kind} property in this test")


def _spell(name: str, value, flag: str) -> list[str]:
    """The command-line arguments that set property ``name`` to ``value`` through ``flag``."""
    if name.startswith("use_") and flag == "--outputs":
        output = name[len("use_"):]
        return ["--outputs", output if value else next(o for o in names() if o != output)]
    if name in ("width", "height"):
        other = 1024
        return ["--size", f"{value}x{other}" if name == "width" else f"{other}x{value}"]
    if isinstance(value, bool):
        return [flag] if value else ["--no-" + flag[2:]]
    if hasattr(value, "bl_rna"):
        return [flag, value.name]
    if isinstance(value, str) and value.isupper():  # an enum identifier, spelled as the CLI takes it
        return [flag, value.lower().replace("_", "-")]
    return [flag, str(value)]


def _comparable(value):
    return value.name if hasattr(value, "bl_rna") else value


@pytest.fixture
def parity_scene(blank):
    box_on_ground()
    uniform_world()
    return bpy.context.scene


@pytest.mark.parametrize("name", PROPERTY_NAMES)
def test_each_property_comes_from_its_flag_then_the_scene_then_the_default(parity_scene, name):
    scene = parity_scene
    prop = SILHOUETTE_BAKE_PG_settings.bl_rna.properties[name]
    flag = batch.property_flags()[name]
    stored, given = _two_values(prop, scene)

    nothing = batch.resolve_properties(batch.parser().parse_args([]), scene, BLEND)
    assert nothing.sources[name] in ("default",) or nothing.sources[name].startswith("Blender (")

    setattr(scene.silhouette_bake, name, stored)
    from_scene = batch.resolve_properties(batch.parser().parse_args([]), scene, BLEND)
    assert from_scene.sources[name] == "scene"
    assert from_scene.values[name] == _comparable(stored)

    arguments = _spell(name, given, flag)
    from_flag = batch.resolve_properties(batch.parser().parse_args(arguments), scene, BLEND)
    assert from_flag.sources[name] == flag, arguments
    assert from_flag.values[name] == _comparable(given), arguments
    if name == "quality" and given != "CUSTOM":  # the resolution K of a preset is what the bake uses
        settings = BakeSettings.from_properties(from_flag.properties())
        assert settings.quality == given


def test_defaults_are_the_panels_except_where_the_cli_says_otherwise(parity_scene):
    resolved = batch.resolve_properties(batch.parser().parse_args([]), parity_scene, BLEND)
    for prop in settings_properties():
        name = prop.identifier
        if resolved.sources[name] != "default":
            continue
        if name == "exr_directory":
            assert resolved.values[name] == str(BLEND.parent / batch.DEFAULT_OUT)
        elif name in batch.CLI_DEFAULTS:
            assert resolved.values[name] == batch.CLI_DEFAULTS[name]
        elif prop.type != "POINTER":
            assert resolved.values[name] == prop.default, name
    settings = BakeSettings.from_properties(resolved.properties())
    assert settings.outputs == ("ao",) and settings.target == "IMAGE"
    # One default quality: the panel's property default, the presets file's, BakeSettings'.
    assert settings.quality == SILHOUETTE_BAKE_PG_settings.bl_rna.properties["quality"].default == "HIGH"
    assert BakeSettings().quality == "HIGH"


# Blender's own setting, a value for it, and the property value it must give.
BLENDER_SETTINGS = {
    "margin": (lambda s: setattr(s.render.bake, "margin", 5), 5),
    "target": (lambda s: setattr(s.render.bake, "target", "VERTEX_COLORS"), "ATTRIBUTE"),
    "threads": (lambda s: (setattr(s.render, "threads_mode", "FIXED"), setattr(s.render, "threads", 3)), 3),
}


@pytest.mark.parametrize("name", sorted(BLENDER_SETTINGS))
def test_blenders_setting_stands_in_where_the_file_set_none(parity_scene, name):
    scene = parity_scene
    assert name in batch.CYCLES_FALLBACKS
    change, expected = BLENDER_SETTINGS[name]
    change(scene)
    resolved = batch.resolve_properties(batch.parser().parse_args([]), scene, BLEND)
    assert resolved.values[name] == expected and resolved.sources[name].startswith("Blender (")
    # The file's own Silhouette Bake setting comes first, the flag before both.
    prop = SILHOUETTE_BAKE_PG_settings.bl_rna.properties[name]
    stored, given = _two_values(prop, scene)
    if stored == expected:
        stored, given = given, stored
    setattr(scene.silhouette_bake, name, stored)
    assert batch.resolve_properties(batch.parser().parse_args([]), scene, BLEND).values[name] == stored


def test_threads_mode_auto_leaves_the_default(parity_scene):
    parity_scene.render.threads_mode = "AUTO"
    resolved = batch.resolve_properties(batch.parser().parse_args([]), parity_scene, BLEND)
    assert resolved.values["threads"] == 0 and resolved.sources["threads"] == "default"


# --------------------------------------------------------------------------- through the real CLI

def cli(*args):
    return subprocess.run([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def saved_scene(tmp_path_factory):
    """A ground with a box, whose file sets Cycles' bake margin to 3 and our Texel Samples to 2."""
    from tests.addon_support import ensure_registered

    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    box_on_ground()
    uniform_world()
    scene = bpy.context.scene
    scene.render.bake.margin = 3
    scene.silhouette_bake.samples_per_axis = 2
    path = tmp_path_factory.mktemp("parity") / "parity.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return path


def test_flags_refused_before_now_reach_the_bake(saved_scene, tmp_path):
    out = tmp_path / "out"
    result = cli(saved_scene, "--objects", "Ground", "--size", "16", "--resolution", "8",
                 "--texel-footprint", "cycles", "--attribute-prefix", "x_", "--out", out)
    assert result.returncode == 0, result.stderr
    settings = json.loads((out / "report.json").read_text())["settings"]
    assert settings["texel_footprint"] == "CYCLES" and settings["sources"]["texel_footprint"] == "--texel-footprint"
    assert settings["samples_per_axis"] == 2 and settings["sources"]["samples_per_axis"] == "scene"
    assert settings["margin"] == 3 and settings["sources"]["margin"] == "Blender (render.bake.margin)"
    assert settings["attribute_prefix"] == "x_"


def test_no_write_exr_needs_somewhere_to_write(saved_scene, tmp_path):
    result = cli(saved_scene, "--objects", "Ground", "--size", "8", "--no-write-exr", "--out", tmp_path / "out")
    assert result.returncode == 2 and "--save-blend" in result.stderr.splitlines()[-1]
    saved = tmp_path / "with_images.blend"
    result = cli(saved_scene, "--objects", "Ground", "--size", "8", "--resolution", "8", "--no-write-exr",
                 "--save-blend", saved, "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["report.json"] and saved.is_file()
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["objects"][0]["outputs"][0]["file"] is None and report["settings"]["write_exr"] is False


def test_bad_values_are_refused_with_one_line(saved_scene, tmp_path):
    for arguments, message in ((["--texel-footprint", "box"], "choose from texel, cycles"),
                               (["--texel-samples", "9"], "samples_per_axis must be an integer in [1, 8]"),
                               (["--bent-normal-space", "screen"], "choose from"),
                               (["--image-source", "old"], "choose from new, active-node")):
        result = cli(saved_scene, *arguments, "--out", tmp_path / "out")
        assert result.returncode == 2, (arguments, result.stderr)
        assert message in result.stderr.splitlines()[-1], (arguments, result.stderr)


def test_the_strip_rule_reaches_the_core_and_bad_values_are_refused(saved_scene, tmp_path):
    """--strip-rule (issue 29): PRT transfer of order 3 of the ground under the box, once per rule;
    the rules differ where the box's contour cuts the strips, and the report says which was set."""
    baked = {}
    for rule in ("centre", "exact"):
        out = tmp_path / rule
        result = cli(saved_scene, "--objects", "Ground", "--outputs", "transfer", "--sh-order", "3", "--size", "8",
                     "--margin", "0", "--resolution", "16", "--strip-rule", rule, "--out", out)
        assert result.returncode == 0, result.stderr
        report = json.loads((out / "report.json").read_text())
        assert report["settings"]["sources"]["strip_rule"] == "--strip-rule"
        assert report["settings"]["properties"]["strip_rule"] == rule.upper()
        plan = " ".join(report["plan"]["lines"])
        assert ("centre isoline" in plan) == (rule == "centre"), plan
        baked[rule], channels = exr.read_exr(out / "Ground.transfer.exr")
        assert "L22" in channels
    difference = np.abs(baked["centre"].astype(np.float64) - baked["exact"]).max()
    print(f"Ground's transfer, centre against exact: max difference {difference:.2e}")
    assert difference > 1e-5

    result = cli(saved_scene, "--strip-rule", "fast", "--out", tmp_path / "bad")
    assert result.returncode == 2
    assert "choose from exact, centre" in result.stderr.splitlines()[-1], result.stderr
