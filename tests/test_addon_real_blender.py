"""The packaged add-on in a real Blender 4.3 (Python 3.13, numpy 2.2): headless bakes, and the
modal operator in the full UI (worker thread, progress in the panel and the status bar, Esc).

Skipped unless 'python3 build.py blender' has provisioned the chroot (tools/real_blender.py).
The pip bpy module has no window manager, so this is where the modal path is tested.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import pytest

from tests.real_blender_support import note_in_summary, remaining_seconds
from tools import real_blender

ROOT = Path(__file__).resolve().parent.parent

pytestmark = [
    pytest.mark.real_blender,
    pytest.mark.skipif(not real_blender.is_provisioned(),
                       reason=f"no real Blender at {real_blender.chroot_dir()}: run 'python3 build.py blender'"),
    pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                       reason="the real-Blender chroot needs root on Linux"),
]

INSTALL = """
import bpy, os
assert bpy.ops.extensions.package_install_files(
    filepath=os.environ["SB_ZIP"], repo="user_default", enable_on_install=True) == {"FINISHED"}
"""

HEADLESS = INSTALL + r"""
import json, math, sys
import numpy as np
out = {"versions": [bpy.app.version_string, sys.version.split()[0], np.__version__]}
pkg = sys.modules["bl_ext.user_default.silhouette_bake"]
from bl_ext.user_default.silhouette_bake.blender import bake as engine
from bl_ext.user_default.silhouette_bake.settings import BakeSettings
from bl_ext.user_default.silhouette_bake import exr

def scene():
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    ground = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.3, -0.2, 0.5))
    cube = bpy.context.active_object
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob == cube)
    bpy.context.view_layer.objects.active = cube
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    bpy.context.scene.world = world
    return ground, cube, world

def irradiance(cube):
    values = np.empty(len(cube.data.attributes["sb_irradiance"].data) * 4, np.float32)
    cube.data.attributes["sb_irradiance"].data.foreach_get("color", values)
    return values.reshape(-1, 4)[:, :3]

ground, cube, world = scene()
background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
background.inputs["Color"].default_value = (0.9, 0.5, 0.2, 1.0)
# Direct light only: this checks how each Blender's world reaches the core (bounced light is
# tests/test_bounce*.py's; its cache adds its own table error on top of the direct part's).
settings = BakeSettings(outputs=("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1"),
                        quality="CUSTOM", resolution=64, target="ATTRIBUTE", attribute_domain="CORNER", bounces=0)
report = engine.bake(bpy.context, settings)
out["attributes"] = sorted(report.attributes)
uniform = irradiance(cube)
# The same colour as a constant float image through an Environment Texture: same irradiance.
image = bpy.data.images.new("constant", 32, 16, float_buffer=True)
image.pixels.foreach_set(np.tile([0.9, 0.5, 0.2, 1.0], 32 * 16).astype(np.float32))
texture = world.node_tree.nodes.new("ShaderNodeTexEnvironment")
texture.image = image
world.node_tree.links.new(texture.outputs["Color"], background.inputs["Color"])
report = engine.bake(bpy.context, settings.replace(outputs=("irradiance",)))
out["environment_kind"] = report.plan.world_kind
out["environment_vs_uniform"] = float(np.abs(irradiance(cube) - uniform).max())
# A procedural world (rendered as a panorama): radiance (0.5, 0.5, 0.5 + 0.3 d_z).
world.node_tree.links.remove(background.inputs["Color"].links[0])
coords = world.node_tree.nodes.new("ShaderNodeTexCoord")
fma = world.node_tree.nodes.new("ShaderNodeVectorMath")
fma.operation = "MULTIPLY_ADD"
fma.inputs[1].default_value = (0.0, 0.0, 0.3)
fma.inputs[2].default_value = (0.5, 0.5, 0.5)
world.node_tree.links.new(coords.outputs["Generated"], fma.inputs[0])
world.node_tree.links.new(fma.outputs["Vector"], background.inputs["Color"])
for ob in bpy.context.view_layer.objects:
    ob.select_set(ob == ground)
ground.visible_shadow = True
cube.hide_render = True  # an open plane: E/pi = (0.5, 0.5, 0.5 + (2/3) 0.3 n_z) = (0.5, 0.5, 0.7)
report = engine.bake(bpy.context, settings.replace(outputs=("irradiance",)), targets=[ground])
out["panorama_kind"] = report.plan.world_kind
values = np.empty(len(ground.data.attributes["sb_irradiance"].data) * 4, np.float32)
ground.data.attributes["sb_irradiance"].data.foreach_get("color", values)
out["panorama_irradiance"] = values.reshape(-1, 4)[:, :3].tolist()
# Images and OpenEXR files through the operator, as a user would.
cube.hide_render = False
props = bpy.context.scene.silhouette_bake
props.use_sh1 = props.use_irradiance = True
props.width = props.height = 16
props.write_exr = True
props.exr_directory = sys.argv[sys.argv.index("--") + 1]
out["operator"] = sorted(bpy.ops.silhouette_bake.bake())
out["images"] = sorted(k for k in bpy.data.images.keys() if k.startswith("Plane_"))
pixels, names = exr.read_exr(os.path.join(props.exr_directory, "Plane.sh1.exr"))
out["sh1_channels"] = sorted(names)
print("RESULT " + json.dumps(out))
"""


@pytest.fixture(scope="module")
def package():
    sys.path.insert(0, str(ROOT))
    try:
        import build
    finally:
        sys.path.remove(str(ROOT))
    return build.build_package()


def test_headless_bakes_in_blender_43(package, tmp_path):
    script = tmp_path / "headless.py"
    script.write_text(HEADLESS)
    files = tmp_path / "exr"
    files.mkdir()
    result = real_blender.run_blender_background(None, script, [str(files)], binds=[str(ROOT), str(tmp_path)],
                                                 env={"SB_ZIP": str(package)}, timeout=300)
    lines = [line for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    assert result.returncode == 0 and lines, result.stdout[-3000:] + result.stderr[-3000:]
    out = json.loads(lines[-1][len("RESULT "):])
    blender, python, numpy = out["versions"]
    assert blender.startswith("4.") and python.startswith("3.13") and numpy.startswith("2.")
    assert len(out["attributes"]) == 1 + 1 + 1 + 3 + 4
    assert out["environment_kind"] == "ENVIRONMENT_TEXTURE" and out["environment_vs_uniform"] < 0.004
    assert out["panorama_kind"] == "PANORAMA"
    for row in out["panorama_irradiance"]:
        assert row == pytest.approx([0.5, 0.5, 0.7], rel=0.01)
    assert out["operator"] == ["FINISHED"]
    assert out["images"] == sorted(["Plane_ao", "Plane_irradiance", "Plane_sh1_L00", "Plane_sh1_L1m1",
                                    "Plane_sh1_L10", "Plane_sh1_L11"])
    assert out["sh1_channels"] == sorted(["A"] + [f"{c}.{k}" for c in "RGB" for k in ("L00", "L1m1", "L10", "L11")])
    assert sorted(p.name for p in files.iterdir()) == ["Plane.ao.exr", "Plane.irradiance.exr", "Plane.sh1.exr"]


SCENE = """
import bpy
for ob in list(bpy.data.objects):
    bpy.data.objects.remove(ob)
bpy.ops.mesh.primitive_plane_add(size=6)
bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 1))
monkey = bpy.context.active_object
monkey.modifiers.new("Subdivision", "SUBSURF").levels = 2
props = bpy.context.scene.silhouette_bake
props.width = props.height = SIZE
view = next(a for a in bpy.context.screen.areas if a.type == "VIEW_3D")
view.spaces.active.show_region_ui = True
try:  # writable in some Blender versions only; the sidebar otherwise keeps its last tab
    next(r for r in view.regions if r.type == "UI").active_panel_category = "Silhouette"
except AttributeError:
    pass
for area in bpy.context.screen.areas:
    if area.type == "PROPERTIES":
        area.spaces.active.context = "RENDER"
"""

START = """
with context_for("VIEW_3D"):
    result = sorted(bpy.ops.silhouette_bake.bake("INVOKE_DEFAULT"))
"""

STATE = ("[bpy.context.window_manager.silhouette_bake.is_baking, bpy.context.window_manager.silhouette_bake.progress,"
         " bpy.context.window_manager.silhouette_bake.status, sorted(bpy.data.images.keys())]")


def _wait(ui, condition, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        state = ui.exec_python(STATE)
        if condition(state):
            return state
        time.sleep(0.05)
    raise AssertionError(f"timed out; last state {state}")


def test_modal_bake_progress_and_escape(package, tmp_path):
    startup = tmp_path / "startup.py"
    startup.write_text(INSTALL)
    with real_blender.BlenderUI(startup_script=startup, binds=[str(ROOT), str(tmp_path)],
                                env={"SB_ZIP": str(package)}) as ui:
        assert ui.ready["startup_error"] is None, ui.ready["startup_error"]
        images_before = set(ui.exec_python("sorted(bpy.data.images.keys())"))
        ui.exec_python(SCENE.replace("SIZE", "1024"))
        assert ui.exec_python(START) == ["RUNNING_MODAL"]
        state = _wait(ui, lambda s: s[1] > 0.02, 60)  # the worker reports progress ...
        first = (time.monotonic(), state[1])
        assert state[0] and "Esc to cancel" in state[2]
        shot = ui.screenshot(tmp_path / "baking.png")  # ... and the panel draws a progress bar
        assert real_blender.count_colours(shot) > 500
        view = ui.area("VIEW_3D")
        ui.move(view["x"] + view["width"] // 3, view["y"] + view["height"] // 2)
        before = ui.exec_python(STATE)
        pressed = time.monotonic()
        ui.key("Escape")
        state = _wait(ui, lambda s: not s[0], 10)
        latency = time.monotonic() - pressed
        remaining = remaining_seconds(first, (pressed, before[1]))
        note_in_summary(f"modal bake: Esc stopped it {latency:.2f} s after the key (polling round trips "
                        f"included), {remaining:.1f} s before it would have finished")
        # A same-run ratio, not a duration: the machine's load slows the bake and the UI alike.
        assert before[0] and before[1] > first[1], (first, before)  # still baking, and advancing
        assert latency < 0.5 * remaining, (latency, remaining)
        assert set(state[3]) == images_before  # cancelled: nothing written
        plan = ui.exec_python("bpy.context.window_manager.silhouette_bake.plan_text")
        assert plan.startswith("Cancelled: Silhouette Bake cancelled; nothing was written")
        # A small bake runs to the end and writes its image; the panel shows the report.
        ui.exec_python(SCENE.replace("SIZE", "128"))
        assert ui.exec_python(START) == ["RUNNING_MODAL"]
        state = _wait(ui, lambda s: not s[0], 120)
        assert "Suzanne_ao" in state[3]
        plan = ui.exec_python("bpy.context.window_manager.silhouette_bake.plan_text")
        assert plan.startswith("Baked ") and "Plan was:" in plan
        ui.screenshot(tmp_path / "done.png")
        log = ui.log_text()
        assert "Traceback" not in log, log[-3000:]
