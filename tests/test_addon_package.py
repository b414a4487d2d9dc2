"""The packaged extension installs and bakes with nothing else: build.py's zip, installed with
``bpy.ops.extensions.package_install_files`` into a throw-away user folder (BLENDER_USER_RESOURCES)
by a fresh Python that has neither the repository nor the built library on its paths."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("bpy")

ROOT = Path(__file__).resolve().parent.parent

INSTALL_AND_BAKE = r"""
import json, sys
import bpy
result = {"install": sorted(bpy.ops.extensions.package_install_files(
    filepath=sys.argv[1], repo="user_default", enable_on_install=True))}
package = sys.modules["bl_ext.user_default.silhouette_bake"]
result["package"] = package.__file__
bpy.ops.wm.read_homefile(use_empty=True, app_template="")
bpy.ops.mesh.primitive_plane_add(size=4.0)
ground = bpy.context.active_object
bpy.ops.mesh.primitive_cube_add(location=(0.0, 0.0, 0.5))
for ob in bpy.context.view_layer.objects:
    ob.select_set(ob == ground)
bpy.context.view_layer.objects.active = ground
props = bpy.context.scene.silhouette_bake
props.width = props.height = 16
result["bake"] = sorted(bpy.ops.silhouette_bake.bake())
pixels = bpy.data.images["Plane_ao"].pixels[:]
result["ao_range"] = [min(pixels[0::4]), max(pixels[0::4])]
result["library"] = sys.modules["bl_ext.user_default.silhouette_bake.core"].library_path()
print("RESULT " + json.dumps(result))
"""


@pytest.fixture(scope="module")
def package():
    sys.path.insert(0, str(ROOT))
    try:
        import build
    finally:
        sys.path.remove(str(ROOT))
    return build.build_package()


def test_zip_layout(package):
    names = set(zipfile.ZipFile(package).namelist())
    assert {"blender_manifest.toml", "__init__.py", "core.py", "quality_presets.json", "blender/bake.py",
            "lib/libsilhouette_core.so", "wheels/filelock-4.2.11-py3-none-any.whl"} <= names
    assert not any("__pycache__" in n or n.endswith((".pyc", ".tmp")) for n in names)
    assert package.name == "silhouette_bake-0.1.0-linux_x64.zip"  # Blender's split-platform name


def test_installed_extension_bakes(package, tmp_path):
    environment = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SILHOUETTE_CORE_LIBRARY")}
    environment["BLENDER_USER_RESOURCES"] = str(tmp_path / "user")
    script = tmp_path / "install_and_bake.py"
    script.write_text(INSTALL_AND_BAKE)
    run = subprocess.run([sys.executable, str(script), str(package)], capture_output=True, text=True,
                         cwd=str(tmp_path), env=environment, timeout=120)
    lines = [line for line in run.stdout.splitlines() if line.startswith("RESULT ")]
    assert run.returncode == 0 and lines, run.stdout[-2000:] + run.stderr[-2000:]
    result = json.loads(lines[-1][len("RESULT "):])
    installed = tmp_path / "user" / "extensions" / "user_default" / "silhouette_bake"
    assert result["install"] == ["FINISHED"] and result["bake"] == ["FINISHED"]
    assert Path(result["package"]).parent == installed
    assert Path(result["library"]) == installed / "lib" / "libsilhouette_core.so"
    low, high = result["ao_range"]
    assert low == 0.0 and 0.9 < high < 1.0  # the cube covers the middle and shades the rest


def test_manifest_wheels_are_the_pinned_requirements():
    """The wheels the package bundles are the versions the development venv pins (requirements.txt),
    so the suite tests the add-on with the dependencies its users get."""
    import tomllib

    manifest = tomllib.loads((ROOT / "addon" / "blender_manifest.toml").read_text())
    pins = dict(line.split("==") for line in (ROOT / "requirements.txt").read_text().splitlines()
                if "==" in line and not line.startswith("#"))
    for wheel in manifest["wheels"]:
        name, version = Path(wheel).name.split("-")[:2]
        assert pins.get(name) == version, (wheel, pins.get(name))
        assert Path(wheel).name.endswith("-py3-none-any.whl")  # one wheel serves every platform
