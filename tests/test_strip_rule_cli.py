"""``--strip-rule`` reaches the core (issue 29): one small bake of PRT transfer (order 3) of a ground
under a box, through the real command line, once per rule. Centre's transfer is the core's under
``strip_rule="centre"``, exact's the core's default; the two differ where the box's contour cuts
the strips. A bad value is refused with one line naming the choices.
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
from tests.addon_support import box_on_ground, ensure_registered, uniform_world  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def cli(*args):
    return subprocess.run([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def saved_scene(tmp_path_factory):
    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    box_on_ground()
    uniform_world()
    path = tmp_path_factory.mktemp("strip_rule") / "strip_rule.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return path


def test_the_flag_reaches_the_core_and_bad_values_are_refused(saved_scene, tmp_path):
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
