"""Smoke tests of the real Blender (tools/real_blender.py): headless, its Python, and the UI.

Skipped unless 'python3 build.py blender' has provisioned the chroot (and we are root on Linux).
"""
import json
import os
import sys
import time

import pytest

from tools import real_blender

pytestmark = [
    pytest.mark.real_blender,
    pytest.mark.skipif(not real_blender.is_provisioned(),
                       reason=f"no real Blender at {real_blender.chroot_dir()}: run 'python3 build.py blender'"),
    pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                       reason="the real-Blender chroot needs root on Linux"),
]

_VERSIONS_EXPR = ("import bpy, json, sys, numpy; print('VERSIONS=' + json.dumps({'blender': bpy.app.version, "
                  "'python': sys.version_info[:2], 'numpy': numpy.__version__}))")


def test_background_blender_reports_its_versions():
    result = real_blender.run_blender_background(python_expr=_VERSIONS_EXPR, timeout=120)
    assert result.returncode == 0, result.stderr
    line = next(text for text in result.stdout.splitlines() if text.startswith("VERSIONS="))
    versions = json.loads(line.removeprefix("VERSIONS="))
    assert tuple(versions["blender"][:2]) >= (4, 2)
    assert tuple(versions["python"]) == (3, 13)
    assert versions["numpy"].split(".")[0] == "2"


def test_background_python_error_is_an_exit_code():
    result = real_blender.run_blender_background(python_expr="1 / 0", timeout=120)
    assert result.returncode == 1
    assert "ZeroDivisionError" in result.stderr + result.stdout


def test_project_is_bound_at_its_own_path(tmp_path):
    script = tmp_path / "write.py"
    out = tmp_path / "out.txt"
    script.write_text("import sys\nopen(sys.argv[sys.argv.index('--') + 1], 'w').write('from blender')\n")
    result = real_blender.run_blender_background(None, script, [str(out)], timeout=120)
    assert result.returncode == 0, result.stderr
    assert out.read_text() == "from blender"


def test_ui_starts_under_xvfb_and_draws(tmp_path):
    with real_blender.BlenderUI() as ui:
        assert ui.ready["gpu"]["backend"] == "OPENGL"
        assert "Blender" in ui.xdotool("getwindowname", ui.window_id)
        shot = ui.screenshot(tmp_path / "ui.png")
        assert real_blender.count_colours(shot) > 500  # a blank or half-drawn screen has a handful
        # The pointer picks the area that gets the key: 'n' opens the sidebar of the 3D viewport.
        view = ui.area("VIEW_3D")
        ui.move(view["x"] + view["width"] // 2, view["y"] + view["height"] // 2)
        started = time.monotonic()  # a move to where the pointer is: xdotool --sync would wait 15 s
        ui.move(view["x"] + view["width"] // 2, view["y"] + view["height"] // 2)
        ui.move(view["x"] + view["width"] // 2 + 2, view["y"] + view["height"] // 2, steps=8)
        assert time.monotonic() - started < 3
        assert ui.pointer() == (view["x"] + view["width"] // 2 + 2, view["y"] + view["height"] // 2)
        ui.key("n")
        sidebar = ("next(a for a in bpy.context.window_manager.windows[0].screen.areas"
                   " if a.type == 'VIEW_3D').spaces.active.show_region_ui")
        deadline = time.monotonic() + 10
        while not ui.exec_python(sidebar) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert ui.exec_python(sidebar) is True
    assert not ui.alive
