"""The native core for every platform, built here (tools/platform_builds.py) and checked as far as
this Linux machine can check it.

- windows-x64 (mingw-w64): the native unit tests and the C-ABI driver (native/tests/abi_driver.cpp,
  the jobs of tests/abi_driver_jobs.py) run under wine; every result must match the Linux build's
  within 1e-12 (relative above 1), and the summary line says how many values are bit-identical.
- linux-x64 package build (zig, glibc 2.28): the same driver, natively; compared the same way. It is
  built with the compiler and runtime the macOS builds use, so it is the nearest thing to running
  them here.
- macos-arm64, macos-x64 (zig): the files: architecture, minimum macOS version, the exported C ABI,
  every undefined symbol bound to libSystem, nothing else loaded.
- Both toolchains are reproducible: built again in another folder, the library is byte-identical.

Skipped (with the reason) where mingw-w64, wine or LLVM's tools are missing; .ci/run installs them.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from addon.core import Scene
from tests import abi_driver_jobs as jobs

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from tools import platform_builds as pb  # noqa: E402

HOST_BUILD = ROOT / "build" / "native"
WINE_PREFIX = Path(os.environ.get("SILHOUETTE_BAKE_WINEPREFIX") or Path.home() / ".cache" / "silhouette-bake" / "wine")
UNIT_TESTS = ("distance_bound_test", "unresolved_arrays_test", "surface_point_test", "sh_basis_test")
PYTHON = sys.executable  # the venv's, with ziglang
CASES = jobs.cases()


def wine() -> str | None:
    return shutil.which("wine64") or next((p for p in ("/usr/lib/wine/wine64",) if os.access(p, os.X_OK)), None) \
        or shutil.which("wine")


needs_llvm = pytest.mark.skipif(shutil.which("llvm-readobj") is None or shutil.which("llvm-nm") is None,
                                reason="LLVM's tools are missing (apt-get install llvm)")
needs_mingw = pytest.mark.skipif(shutil.which(pb.MINGW_COMPILER) is None,
                                 reason="no mingw-w64 cross compiler (apt-get install mingw-w64)")
needs_wine = pytest.mark.skipif(wine() is None, reason="no wine (apt-get install wine64)")


def run_on_windows(executable: Path, *args, timeout=600) -> subprocess.CompletedProcess:
    """Run a Windows executable under wine, in a prefix kept outside the repository."""
    WINE_PREFIX.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "WINEPREFIX": str(WINE_PREFIX), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
    return subprocess.run([wine(), str(executable), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          env=env, cwd=executable.parent)


@pytest.fixture(scope="module")
def windows_build() -> Path:
    pb.build("windows-x64", PYTHON, targets=("silhouette_core", "abi_driver", *UNIT_TESTS))
    return pb.build_dir("windows-x64")


@pytest.fixture(scope="module")
def job_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("abi") / "jobs.bin"
    jobs.write_jobs(path, CASES)
    return path


def _host_driver() -> Path:
    build = subprocess.run(["cmake", "--build", str(HOST_BUILD), "--target", "abi_driver"], capture_output=True,
                           text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return HOST_BUILD / "abi_driver"


def _replay(command: list, results: Path, runner=None) -> list[dict]:
    run = (runner or (lambda *a: subprocess.run(list(map(str, a)), capture_output=True, text=True, timeout=600)))(
        *command, results)
    assert run.returncode == 0 and "replayed every job" in run.stdout, run.stdout[-3000:] + run.stderr[-3000:]
    return jobs.read_results(results)


@pytest.fixture(scope="module")
def linux_results(job_file) -> list[dict]:
    """The development build's (this machine's compiler, build/native): the reference."""
    if not (HOST_BUILD / "CMakeCache.txt").is_file():
        pytest.skip("native/ is not configured (python3 build.py build)")
    return _replay([_host_driver(), job_file], job_file.with_name("linux.bin"))


@pytest.fixture(scope="module")
def windows_results(windows_build, job_file) -> list[dict]:
    return _replay([windows_build / "abi_driver.exe", job_file], job_file.with_name("windows.bin"), run_on_windows)


@pytest.fixture(scope="module")
def zig_linux_results(job_file) -> list[dict]:
    pb.build("linux-x64", PYTHON, targets=("silhouette_core", "abi_driver"))
    return _replay([pb.build_dir("linux-x64") / "abi_driver", job_file], job_file.with_name("zig.bin"))


# --------------------------------------------------------------------------- the results themselves

def check_case(case: jobs.Case, result: dict) -> None:
    """What the case must give, computed independently of the core."""
    assert result["name"] == case.name
    if case.expected_scene_error is not None:
        assert int(result["scene_status"][0]) == 1 and case.expected_scene_error in result["scene_message"], result
        return
    assert int(result["scene_status"][0]) == 0, result.get("scene_message")
    if case.origins is not None:
        assert int(result["hits_status"][0]) == 0, result["hits_message"]
        np.testing.assert_allclose(result["distance"], case.expected_hit_distance, atol=1e-12)
        assert (result["triangle"] >= 0).tolist() == (case.expected_hit_distance > 0).tolist()
        return
    assert int(result["integrate_status"][0]) == 0, result["integrate_message"]
    assert int(result["threads"][0]) == case.threads
    geometry = result["geometry"].reshape(-1, 4)
    assert np.all(np.isfinite(geometry))
    ao = jobs.raw_ao(result, case)
    assert np.all((ao >= 0) & (ao <= 1))
    if case.expected_ao is not None:
        known = ~np.isnan(case.expected_ao)
        np.testing.assert_allclose(ao[known], case.expected_ao[known], atol=case.tolerance, rtol=0)
    if case.expected_irradiance is not None:
        np.testing.assert_allclose(jobs.irradiance(result, case), case.expected_irradiance, rtol=case.tolerance)
    if case.expected_radiance_solid_angle is not None:
        np.testing.assert_allclose(result["radiance"].reshape(-1, 12)[:, 0], case.expected_radiance_solid_angle,
                                   rtol=case.tolerance)
    # The contact flags alone (contact_out, no counters): the counters' moved_off_face, and the
    # same moments bit for bit.
    assert int(result["contact_status"][0]) == 0, result["contact_message"]
    np.testing.assert_array_equal(result["contact"], result["stats"].reshape(-1, 10)[:, 6])
    if case.expected_contact is not None:
        np.testing.assert_array_equal(result["contact"], case.expected_contact)
    for name in ("geometry", "radiance", "lights"):
        if name in result:
            assert result[f"contact_{name}"].tobytes() == result[name].tobytes(), (case.name, name)


def check_all(results: list[dict]) -> None:
    assert len(results) == len(CASES)
    for case, result in zip(CASES, results):
        check_case(case, result)
    by_name = {r["name"]: r for r in results}
    # 1 and 3 threads: the same numbers; moving and scaling the scene: the same AO.
    np.testing.assert_array_equal(by_name["open sky (1 threads)"]["geometry"],
                                  by_name["open sky (3 threads)"]["geometry"])
    unscaled = next(c for c in CASES if c.name == "scale 1 at the origin")
    for name in ("scale 1e-06 at 0.001", "scale 10000 at 1e+07"):
        np.testing.assert_allclose(jobs.raw_ao(by_name[name], unscaled), jobs.raw_ao(by_name[unscaled.name], unscaled),
                                   atol=1e-9)


def test_linux_driver_results_are_the_closed_forms(linux_results):
    check_all(linux_results)


def test_linux_driver_gives_what_the_python_binding_gives(linux_results):
    """The driver calls the C ABI as addon/core.py does: the same AO, bit for bit."""
    for case, result in zip(CASES, linux_results):
        if case.origins is not None or case.expected_scene_error or case.lights or case.environment is not None:
            continue
        got = Scene(case.vertices, case.triangles).integrate(case.points, case.normals, resolution=case.resolution,
                                                             max_distance=case.max_distance, threads=case.threads)
        np.testing.assert_array_equal(got["ao"], jobs.raw_ao(result, case), err_msg=case.name)


def compare(reference: list[dict], other: list[dict]) -> dict:
    """Every number of `other` against `reference`: integers equal, floats within 1e-12 (relative
    above 1). Returns the counts and the largest difference."""
    values = identical = 0
    largest = 0.0
    for ref_result, result in zip(reference, other):
        assert sorted(ref_result) == sorted(result), ref_result["name"]
        for key, expected in ref_result.items():
            got = result[key]
            if isinstance(expected, str):
                assert got == expected, (ref_result["name"], key)
                continue
            assert got.shape == expected.shape, (ref_result["name"], key)
            if expected.dtype.kind in "iu" or key == "stats":
                np.testing.assert_array_equal(got, expected, err_msg=f"{ref_result['name']}: {key}")
                continue
            difference = np.abs(got - expected) / np.maximum(1.0, np.abs(expected))
            assert np.all(difference <= 1e-12), (ref_result["name"], key, float(difference.max()))
            values += expected.size
            identical += int(np.sum(got.view(np.int64) == expected.view(np.int64)))
            largest = max(largest, float(difference.max(initial=0.0)))
    return {"values": values, "identical": identical, "largest": largest}


def _summary(what: str, figures: dict) -> str:
    return (f"{what}: {figures['values']} floating-point results, {figures['identical']} bit-identical, largest "
            f"difference {figures['largest']:.1e}")


@needs_mingw
@needs_wine
def test_windows_driver_under_wine_matches_linux(windows_results, linux_results, report_figure):
    check_all(windows_results)
    report_figure(_summary("windows-x64 under wine against linux-x64", compare(linux_results, windows_results)))


def test_zig_linux_build_matches_the_development_build(zig_linux_results, linux_results, report_figure):
    check_all(zig_linux_results)
    report_figure(_summary("linux-x64 package build (zig) against the development build",
                           compare(linux_results, zig_linux_results)))


@needs_mingw
@needs_wine
@pytest.mark.parametrize("target", UNIT_TESTS)
def test_native_unit_tests_pass_under_wine(windows_build, target):
    """The unit tests' report (its counts included) is the Linux build's, line for line."""
    run = run_on_windows(windows_build / f"{target}.exe")
    assert run.returncode == 0 and "all checks passed" in run.stdout, run.stdout[-3000:] + run.stderr[-3000:]
    build = subprocess.run(["cmake", "--build", str(HOST_BUILD), "--target", target], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    linux = subprocess.run([str(HOST_BUILD / target)], capture_output=True, text=True, timeout=300)
    assert run.stdout.replace("\r\n", "\n") == linux.stdout


# --------------------------------------------------------------------------- the files

@needs_llvm
@pytest.mark.parametrize("platform, architecture", [("macos-arm64", "aarch64"), ("macos-x64", "x86_64")])
def test_macos_builds_are_what_macos_loads(platform, architecture):
    facts = pb.inspect(platform, pb.build(platform, PYTHON))
    assert facts.file_format.startswith("Mach-O") and facts.architecture == architecture
    assert facts.minimum_os == "macOS 11.0"
    assert facts.c_abi_exports() == pb.declared_c_abi()
    assert [e for e in facts.exports if not e.startswith("_sb_") and not pb.MACHO_RUNTIME_EXPORTS.match(e)] == []
    assert facts.unbound == [], "undefined symbols bound to no library"
    assert facts.dependencies == ["/usr/lib/libSystem.B.dylib"]


@needs_llvm
@needs_mingw
def test_windows_dll_exports_the_c_abi_and_needs_only_windows(windows_build):
    facts = pb.inspect("windows-x64", windows_build / "silhouette_core.dll")
    assert facts.file_format == "COFF-x86-64"
    assert facts.exports == pb.declared_c_abi()
    assert sorted(facts.dependencies) == ["KERNEL32.dll", "msvcrt.dll"]


@needs_llvm
def test_linux_package_library_loads_on_glibc_2_28():
    facts = pb.inspect("linux-x64", pb.build("linux-x64", PYTHON))
    assert facts.file_format == "elf64-x86-64" and facts.exports == pb.declared_c_abi()
    version = tuple(int(p) for p in facts.minimum_os.split()[1].split("."))
    assert version <= (2, 28), facts.minimum_os
    assert not any("c++" in d or "stdc++" in d for d in facts.dependencies), facts.dependencies


@needs_mingw
@pytest.mark.parametrize("platform", ["windows-x64", "macos-arm64"])
def test_builds_are_reproducible(platform, tmp_path):
    """Built again from scratch in another folder, the library is byte-identical: both toolchains
    (linux-x64 and macos-x64 are zig's too, as macos-arm64; a minute each saved)."""
    first = pb.build(platform, PYTHON)
    again = pb.build(platform, PYTHON, directory=tmp_path / "elsewhere" / platform)
    assert again.read_bytes() == first.read_bytes()

