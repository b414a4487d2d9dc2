"""Unit tests of the C++ core that have their own executables (native/src/*_test.cpp), built with
CMake into the project's build folder and run here: distance_bound_test checks the geometry of
visibility within a distance (segment clipping, the arcs where faces cross the sphere, their
isoline crossings) against brute force; surface_point_test checks where a shade point lifted off its
face stops against a segment-triangle test over every face; sh_basis_test the SH basis (Sloan's
closed forms, orthonormality), its rotation matrices and its meridian integrals against quadrature;
bvh_builder_test that the BVH builder gives the same, well-formed tree on 1 to 4 threads."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build" / "native"   # where build.py configures native/


@pytest.mark.skipif(shutil.which("cmake") is None or not (BUILD / "CMakeCache.txt").is_file(),
                    reason="native/ is not configured (python3 build.py build)")
@pytest.mark.parametrize("target", ["distance_bound_test", "unresolved_arrays_test", "surface_point_test",
                                    "sh_basis_test", "bvh_builder_test"])
def test_native_unit_tests_pass(target):
    build = subprocess.run(["cmake", "--build", str(BUILD), "--target", target], capture_output=True, text=True,
                           timeout=600)
    assert build.returncode == 0, build.stdout[-4000:] + build.stderr[-4000:]
    executable = next(p for p in BUILD.rglob(target) if p.is_file())
    run = subprocess.run([str(executable)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-4000:]
    assert "all checks passed" in run.stdout
