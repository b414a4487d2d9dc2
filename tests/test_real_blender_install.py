"""The packaged extension installed as a user installs it, in the real Blender 4.3 (Python 3.13,
numpy 2.2): ``blender --command extension install-file -r user_default -e ZIP`` into a user
directory of this test session only ($BLENDER_USER_RESOURCES, fixture ``rb_user``), then a plain
``blender --background`` (no --factory-startup, so it reads that directory's preferences) finds it
enabled and registered.

Skipped unless 'python3 build.py blender' has provisioned the chroot (tools/real_blender.py).
"""
from __future__ import annotations

import zipfile

from addon import core
from tests.real_blender_support import EXTENSION_MODULE, REAL_END, VERSIONS_PY, assert_versions, run_real
from tests.real_blender_support import MARKS as pytestmark  # noqa: F401

PROBE = VERSIONS_PY + r"""
import importlib, json, sys, tomllib
from pathlib import Path
import bpy

MODULE = %(module)r
out = {"versions": VERSIONS, "enabled": MODULE in bpy.context.preferences.addons}
package = sys.modules[MODULE]
out["module_file"] = package.__file__
with open(Path(package.__file__).parent / "blender_manifest.toml", "rb") as handle:
    out["manifest_version"] = tomllib.load(handle)["version"]
out["extensions_dir"] = bpy.utils.user_resource("EXTENSIONS")


def registered():
    ops = bpy.ops.silhouette_bake
    return {
        "operators": sorted(name for name in ("bake", "cancel", "plan")
                            if hasattr(bpy.types, "SILHOUETTE_BAKE_OT_" + name)
                            and getattr(ops, name).idname() == "SILHOUETTE_BAKE_OT_" + name),
        "panels": {name: [getattr(cls, a, None) for a in ("bl_space_type", "bl_region_type", "bl_context",
                                                          "bl_category")]
                   for name in ("SILHOUETTE_BAKE_PT_render", "SILHOUETTE_BAKE_PT_view3d")
                   if (cls := getattr(bpy.types, name, None)) is not None},
        "scene_props": hasattr(bpy.types.Scene, "silhouette_bake"),
        "state_props": hasattr(bpy.types.WindowManager, "silhouette_bake"),
    }


out["registered"] = registered()
out["quality"] = bpy.context.scene.silhouette_bake.quality
core = importlib.import_module(MODULE + ".core")
out["library"] = core.library_path()
out["core_version"] = core.library_version()

# The operator, as a script calls it: the default cube (convex, nothing else) has AO 1 everywhere.
cube = bpy.data.objects["Cube"]
for ob in bpy.context.view_layer.objects:
    ob.select_set(ob == cube)
bpy.context.view_layer.objects.active = cube
props = bpy.context.scene.silhouette_bake
props.target = "ATTRIBUTE"
out["bake"] = sorted(bpy.ops.silhouette_bake.bake())
values = [d.color[0] for d in cube.data.attributes["sb_ao"].data]
out["ao_range"] = [min(values), max(values), len(values)]

# Disabling unregisters everything; enabling registers it again.
bpy.ops.preferences.addon_disable(module=MODULE)
out["after_disable"] = registered()
bpy.ops.preferences.addon_enable(module=MODULE)
out["after_enable"] = registered()
print("RESULT " + json.dumps(out))
"""

EXPECTED = {
    "operators": ["bake", "cancel", "plan"],
    "panels": {"SILHOUETTE_BAKE_PT_render": ["PROPERTIES", "WINDOW", "render", None],
               "SILHOUETTE_BAKE_PT_view3d": ["VIEW_3D", "UI", None, "Silhouette"]},
    "scene_props": True, "state_props": True,
}


def _addon_version() -> str:
    import build

    return build.addon_version()


def test_install_file_command_installs_into_the_session_user_directory(rb_user, rb_package):
    assert rb_user["returncode"] == 0, rb_user["output"]
    assert 'Installed "silhouette_bake"' in rb_user["output"], rb_user["output"]
    installed = rb_user["dir"] / "extensions" / "user_default" / "silhouette_bake"
    with zipfile.ZipFile(rb_package) as archive:
        members = [m for m in archive.namelist() if not m.endswith("/")]
        assert "lib/libsilhouette_core.so" in members and "blender_manifest.toml" in members
        for member in members:  # every file of the package, byte for byte
            assert (installed / member).read_bytes() == archive.read(member), member
    # The enabled state is saved in this directory's preferences, not in the (private) home.
    assert (rb_user["dir"] / "config" / "userpref.blend").is_file()


def test_enabled_extension_registers_in_background_blender(rb_user, tmp_path):
    script = tmp_path / "probe.py"
    script.write_text(PROBE % {"module": EXTENSION_MODULE})
    out = run_real(script, binds=[rb_user["dir"], tmp_path], env=rb_user["env"], factory_startup=False)
    assert_versions(out["versions"], REAL_END)
    assert out["enabled"] is True
    installed = rb_user["dir"] / "extensions" / "user_default" / "silhouette_bake"
    assert out["extensions_dir"] == str(rb_user["dir"] / "extensions")
    assert out["module_file"] == str(installed / "__init__.py")
    assert out["manifest_version"] == _addon_version()
    assert out["registered"] == EXPECTED
    assert out["quality"] == "HIGH"
    assert out["library"] == str(installed / "lib" / "libsilhouette_core.so")  # the packaged build
    assert out["core_version"] == core.library_version()  # the library this checkout built
    assert out["bake"] == ["FINISHED"]
    low, high, count = out["ao_range"]
    assert count == 8 and low > 0.999 and high <= 1.0 + 1e-6, out["ao_range"]
    assert out["after_disable"] == {"operators": [], "panels": {}, "scene_props": False, "state_props": False}
    assert out["after_enable"] == EXPECTED
