"""CI cannot be green with part of the suite missing (issue 30; tests/conftest.py): the real-Blender
tests, the real-mesh tests and the Open Job Description tests skip, with their reason, where a
machine lacks what they need, and fail with that reason when CI=true.

Each case runs one test of each part in a fresh pytest whose environment hides what it needs (a
Blender chroot, ../shared/models and openjd-cli that do not exist), once outside CI and once in it.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
ONE_OF_EACH = (
    "tests/test_real_blender_smoke.py::test_background_python_error_is_an_exit_code",
    "tests/test_core_contours.py::test_bvh_contours_on_a_real_mesh",
    "tests/test_farm.py::test_the_openjd_template_checks_and_runs_locally_as_the_one_shot_bake",
)
REASONS = ("no real Blender at", "real meshes not available", "openjd-cli is not installed")


def _run(tmp_path, ci: str):
    env = {**os.environ, "CI": ci, "SILHOUETTE_BAKE_BLENDER_ROOT": str(tmp_path / "no-blender"),
           "SILHOUETTE_BAKE_MODELS": str(tmp_path / "no-models"), "SILHOUETTE_BAKE_OPENJD": str(tmp_path / "no-openjd")}
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *ONE_OF_EACH], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=600)


def test_outside_ci_the_missing_parts_skip_with_their_reason(tmp_path):
    result = _run(tmp_path, "")
    assert result.returncode == 0, result.stdout[-4000:]
    assert "3 skipped" in result.stdout, result.stdout[-4000:]
    skipped = [line for line in result.stdout.splitlines() if line.startswith("SKIPPED")]
    for reason in REASONS:
        assert any(reason in line for line in skipped), (reason, result.stdout[-4000:])


@pytest.mark.parametrize("ci", ["true", "1"])
def test_in_ci_a_skip_of_a_required_part_fails_with_its_reason(tmp_path, ci):
    result = _run(tmp_path, ci)
    assert result.returncode == 1, result.stdout[-4000:]
    # A skip in a fixture or a skipif mark happens in setup, so pytest counts these as errors.
    assert "3 errors" in result.stdout and "passed" not in result.stdout, result.stdout[-4000:]
    summary = [line for line in result.stdout.splitlines() if line.startswith(("ERROR ", "FAILED "))]
    for part, reason in zip(("the real-Blender tests", "the real-mesh tests", "the Open Job Description tests"),
                            REASONS, strict=True):
        assert any(part in line and "must run in CI" in line and reason in line for line in summary), \
            (part, result.stdout[-4000:])
