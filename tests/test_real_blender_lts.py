"""Blender 5.2 LTS, the Blender people download today: the pip ``bpy`` 5.2.3 module (Python 3.13,
numpy 2.5) in a venv inside the real-Blender chroot (``tools/real_blender.py provision_lts``,
``python3 build.py blender``), beside Debian's Blender 4.3.

Each test runs the add-on there as a user would, and the same with the pip bpy 5.0.1 module of
this interpreter, on the same .blend files (written by 5.0.1, which 5.2 reads):

- the command line bakes the demo (uniform world) and suzanne_sunset (an HDRI) into the same
  OpenEXR files;
- the Python API bakes selected to active, UDIM tiles and tangent-space bent normals alike;
- the packaged extension installs from the zip, registers (its properties and operators exist,
  its Bake operator bakes), unregisters and registers again.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tests.real_blender_support import MARKS, ROOT, VERSIONS_PY
from tools import real_blender

pytestmark = MARKS + [pytest.mark.skipif(not real_blender.is_lts_provisioned(),
                                         reason=f"no Blender {real_blender.LTS['bpy']} module in the chroot: run "
                                                "'python3 build.py blender'")]
LTS_END = {"blender": (5, 2), "python": (3, 13), "numpy": (2, 5)}
SCENES = ROOT / "blend_scenes"


def _result(completed, what: str) -> dict:
    output = completed.stdout + completed.stderr
    assert completed.returncode == 0, f"{what}: exit code {completed.returncode}:\n{output[-6000:]}"
    lines = [line for line in completed.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, f"{what} printed no RESULT line:\n{output[-6000:]}"
    return json.loads(lines[-1][len("RESULT "):])


def run_lts(script, args=(), binds=(), env=None, timeout=300) -> dict:
    completed = real_blender.run_lts_python([script, *map(str, args)], binds=[str(ROOT), *map(str, binds)],
                                            env={"PYTHONPATH": str(ROOT), **(env or {})}, timeout=timeout, cwd=ROOT)
    return _result(completed, f"Blender {real_blender.LTS['bpy']} {script}")


def run_pip(script, args=(), timeout=300) -> dict:
    completed = subprocess.run([sys.executable, str(script), *map(str, args)], cwd=ROOT, capture_output=True,
                               text=True, timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT)})
    return _result(completed, f"pip bpy {script}")


def _assert_lts(versions: dict) -> None:
    assert tuple(versions["blender"][:2]) == LTS_END["blender"], versions
    assert tuple(versions["python"][:2]) == LTS_END["python"], versions
    assert tuple(int(x) for x in versions["numpy"].split(".")[:2]) == LTS_END["numpy"], versions


@pytest.fixture(scope="module")
def scenes():
    from blend_scenes import generate

    return {p.stem: p for p in generate.ensure_scenes(["demo", "suzanne_sunset", "selected_to_active", "udim_strip"])}


CLI = VERSIONS_PY + """
import runpy, sys, json
sys.argv = ["addon.batch", *sys.argv[1:]]
try:
    runpy.run_module("addon.batch", run_name="__main__")
except SystemExit as done:
    assert not done.code, done.code
print("RESULT " + json.dumps({"versions": VERSIONS}))
"""


@pytest.mark.parametrize("scene, target", [("demo", "Suzanne"), ("suzanne_sunset", "Suzanne")])
def test_cli_bakes_the_same_files(scenes, tmp_path, report_figure, scene, target):
    from addon import exr

    script = tmp_path / "cli.py"
    script.write_text(CLI)
    arguments = [scenes[scene], "--objects", target, "--outputs", "ao,irradiance,bent_normal", "--size", "48",
                 "--resolution", "16", "--threads", "2"]
    lts = run_lts(script, [*arguments, "--out", tmp_path / "lts"], binds=[tmp_path])
    _assert_lts(lts["versions"])
    run_pip(script, [*arguments, "--out", tmp_path / "pip"])
    report = json.loads((tmp_path / "lts" / "report.json").read_text())
    assert report["versions"]["blender"].startswith(real_blender.LTS["bpy"])
    worst = 0.0
    for output in ("ao", "irradiance", "bent_normal"):
        a, channels = exr.read_exr(tmp_path / "lts" / f"{target}.{output}.exr")
        b, _ = exr.read_exr(tmp_path / "pip" / f"{target}.{output}.exr")
        np.testing.assert_array_equal(a[..., -1], b[..., -1])  # the same texels
        worst = max(worst, float(np.abs(a - b).max()))
    report_figure(f"Blender {real_blender.LTS['bpy']} CLI, {scene}/{target} (AO, irradiance, bent normal): "
                  f"largest difference from bpy 5.0.1 {worst:.1e}")
    assert worst <= 1e-5


API = VERSIONS_PY + """
import json, sys
import numpy as np
import bpy
import addon
from addon.blender import bake as engine
from addon.blender import images
from addon.settings import BakeSettings

scenes, out = json.loads(sys.argv[1]), sys.argv[2]
addon.register()
found = {}

def pixels(name):
    image = bpy.data.images[name]
    if image.source == "TILED":
        return np.concatenate([p.ravel() for _, p in sorted(images.tile_pixels(image).items())])
    data = np.empty(len(image.pixels), np.float32)
    image.pixels.foreach_get(data)
    return data

bpy.ops.wm.open_mainfile(filepath=scenes["selected_to_active"])
report = engine.bake(bpy.context.scene, BakeSettings(outputs=("ao",), quality="DRAFT", width=64, height=64,
                     use_selected_to_active=True, cage_extrusion=0.08, max_ray_distance=0.3), targets=["Low"],
                     sources=["High"])
found["selected_to_active"] = pixels("Low_ao")
found["misses"] = np.array(report.misses["Low"], float)
bpy.ops.wm.open_mainfile(filepath=scenes["udim_strip"])
engine.bake(bpy.context.scene, BakeSettings(outputs=("ao",), quality="DRAFT", image_source="ACTIVE_NODE"),
            targets=["Strip"])
found["udim"] = pixels("StripTiles")
bpy.ops.wm.open_mainfile(filepath=scenes["demo"])
engine.bake(bpy.context.scene, BakeSettings(outputs=("bent_normal",), quality="DRAFT", width=48, height=48,
                                            bent_normal_space="TANGENT"), targets=["Torus"])
found["tangent"] = pixels("Torus_bent_normal")
addon.unregister()
np.savez(out, **found)
print("RESULT " + json.dumps({"versions": VERSIONS, "registered": hasattr(bpy.types.Scene, "silhouette_bake")}))
"""


def test_python_api_bakes_alike(scenes, tmp_path):
    script = tmp_path / "api.py"
    script.write_text(API)
    paths = json.dumps({k: str(v) for k, v in scenes.items()})
    lts = run_lts(script, [paths, tmp_path / "lts.npz"], binds=[tmp_path])
    _assert_lts(lts["versions"])
    pip = run_pip(script, [paths, tmp_path / "pip.npz"])
    assert lts["registered"] is pip["registered"] is False  # unregister removed the properties
    a, b = np.load(tmp_path / "lts.npz"), np.load(tmp_path / "pip.npz")
    assert sorted(a.files) == sorted(b.files)
    for key in a.files:
        np.testing.assert_allclose(a[key], b[key], atol=1e-5, err_msg=key)
    assert a["misses"][0] > 0


EXTENSION = VERSIONS_PY + """
import json, sys
import bpy, addon_utils
module = "bl_ext.user_default.silhouette_bake"
steps = {}
assert bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default",
                                                enable_on_install=True) == {"FINISHED"}
steps["installed"] = [addon_utils.check(module)[1], hasattr(bpy.types.Scene, "silhouette_bake"),
                      hasattr(bpy.ops.silhouette_bake, "preview")]
bpy.ops.wm.open_mainfile(filepath=sys.argv[2])
props = bpy.context.scene.silhouette_bake
props.width = props.height = 32
props.quality = "DRAFT"
steps["bake"] = sorted(bpy.ops.silhouette_bake.bake())
image = bpy.data.images["Suzanne_ao"]
steps["image"] = [list(image.size), image.is_float]
bpy.ops.preferences.addon_disable(module=module)
steps["disabled"] = [addon_utils.check(module)[1], hasattr(bpy.types.Scene, "silhouette_bake")]
bpy.ops.preferences.addon_enable(module=module)
steps["enabled"] = [addon_utils.check(module)[1], hasattr(bpy.types.Scene, "silhouette_bake")]
print("RESULT " + json.dumps({"versions": VERSIONS, "steps": steps}))
"""


def test_extension_installs_registers_and_unregisters(rb_package, scenes, tmp_path):
    script = tmp_path / "extension.py"
    script.write_text(EXTENSION)
    user = tmp_path / "user"
    user.mkdir()
    result = run_lts(script, [rb_package, scenes["demo"]], binds=[tmp_path, rb_package.parent],
                     env={"BLENDER_USER_RESOURCES": str(user)})
    _assert_lts(result["versions"])
    steps = result["steps"]
    assert steps["installed"] == [True, True, True]
    assert steps["bake"] == ["FINISHED"] and steps["image"] == [[32, 32], True]
    assert steps["disabled"] == [False, False]
    assert steps["enabled"] == [True, True]
    assert (user / "extensions" / "user_default" / "silhouette_bake" / "blender_manifest.toml").is_file()
