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
        centre = (view["x"] + view["width"] // 2, view["y"] + view["height"] // 2)
        ui.move(*centre)
        # A move to where the pointer is: 'xdotool mousemove --sync' would wait 15 s for a motion
        # event that never comes, so move() must not issue one (counted, not timed), and a stepped
        # move issues one per distinct position.
        issued, xdotool = [], ui.xdotool
        ui.xdotool = lambda *args: (issued.append(args), xdotool(*args))[1]
        started = time.monotonic()
        ui.move(*centre)
        assert [a for a in issued if a[0] == "mousemove"] == []
        ui.move(centre[0] + 2, centre[1], steps=8)
        moves = [tuple(map(int, a[2:])) for a in issued if a[0] == "mousemove"]
        assert moves and moves[-1] == (centre[0] + 2, centre[1]) and len(set(moves)) == len(moves), moves
        del ui.xdotool
        print(f"pointer moves: {time.monotonic() - started:.2f} s for {len(moves)} mousemove calls")
        assert ui.pointer() == (centre[0] + 2, centre[1])
        ui.key("n")
        sidebar = ("next(a for a in bpy.context.window_manager.windows[0].screen.areas"
                   " if a.type == 'VIEW_3D').spaces.active.show_region_ui")
        deadline = time.monotonic() + 10
        while not ui.exec_python(sidebar) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert ui.exec_python(sidebar) is True
    assert not ui.alive
