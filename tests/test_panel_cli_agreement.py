"""The panel and the command line bake one .blend alike: the same file names (``<object>.<output>.exr``),
the same default quality, the same threads (Blender's Performance > Threads, honoured by both), and
the same pixels, bit for bit.

The .blend sets only what a user would set in the panel (outputs, size, margin, Write OpenEXR and
its folder) and leaves the quality at its default; Blender's render threads are fixed at 1.  It is
baked by the Bake operator (the panel's button; in the pip ``bpy`` module it runs synchronously,
the twin of the modal path) and by ``python3 -m addon.batch`` in another process with no flag but
``--out``.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import exr  # noqa: E402
from tests.addon_support import blank, box_on_ground, select_only, uniform_world  # noqa: E402

__all__ = ["blank"]

ROOT = Path(__file__).resolve().parent.parent


def test_the_panel_and_the_command_line_write_the_same_files(blank, tmp_path):
    pytest.importorskip("OpenImageIO")
    scene = bpy.context.scene
    ground, cube = box_on_ground()
    uniform_world((0.9, 0.8, 0.7))
    select_only(ground, cube)
    props = scene.silhouette_bake
    props.use_ao = props.use_irradiance = props.use_sh1 = True
    props.width = props.height = 32
    props.margin = 2
    props.write_exr = True
    props.exr_directory = str(tmp_path / "panel")
    scene.render.threads_mode, scene.render.threads = "FIXED", 1
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), check_existing=False)

    assert bpy.ops.silhouette_bake.bake() == {"FINISHED"}
    panel_plan = bpy.context.window_manager.silhouette_bake.plan_text
    cli = subprocess.run([sys.executable, "-m", "addon.batch", str(blend), "--out", str(tmp_path / "cli")], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr

    panel_files = sorted(p.name for p in (tmp_path / "panel").iterdir())
    cli_files = sorted(p.name for p in (tmp_path / "cli").iterdir() if p.name != "report.json")
    expected = sorted(f"{o}.{k}.exr" for o in ("Cube", "Ground") for k in ("ao", "irradiance", "sh1"))
    assert panel_files == cli_files == expected
    for name in expected:
        ours, channels = exr.read_exr(tmp_path / "panel" / name)
        theirs, their_channels = exr.read_exr(tmp_path / "cli" / name)
        assert channels == their_channels and ours.dtype == theirs.dtype == np.float32
        assert ours.tobytes() == theirs.tobytes(), f"{name}: the panel's pixels differ from the command line's"
    # One default quality, and the threads of Blender's Performance panel in both.
    report = json.loads((tmp_path / "cli" / "report.json").read_text())
    assert (report["settings"]["quality"], report["settings"]["resolution"]) == ("HIGH", 64)
    assert report["settings"]["quality_source"] == "default (High)"
    assert "Quality: High (K = 64)" in panel_plan
    assert report["settings"]["threads"] == report["plan"]["threads"] == 1
    assert " on 1 thread " in panel_plan and any(" on 1 thread " in line for line in report["plan"]["lines"])
