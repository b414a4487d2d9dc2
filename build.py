#!/usr/bin/env python3
"""Silhouette Bake: the one entry point.

    python3 build.py demo         set up, build, generate the default scene and bake it (the main job)
    python3 build.py test         set up, build and run the test suite
    python3 build.py lint         check the Python sources with ruff (the rules in ruff.toml)
    python3 build.py setup        create .venv with the pinned requirements (done by every command)
    python3 build.py build        build native/ (CMake, Release) and put the library into addon/
    python3 build.py bench [accuracy|lamps|farm]   benchmarks: core speed, error against time beside
                                  Cycles and Embree, what a lamp costs, or sharded bakes of the demo
                                  (fixed part against integration per shard)
    python3 build.py package      write dist/silhouette_bake-<version>.zip, the installable extension
    python3 build.py scenes       (re)generate the scenes in blend_scenes/
    python3 build.py references   bake the Cycles reference images into blend_scenes/references/
    python3 build.py blender      provision a real Blender 4.3 (Debian trixie chroot) outside the repository,
                                  with the Blender 5.2 LTS bpy module in a venv inside it

Every command bootstraps what it needs, so a fresh clone needs only Python 3.11, CMake and a C++17
compiler.  This file uses the standard library only: it runs before the virtual environment exists.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
REQUIREMENTS = ROOT / "requirements.txt"
NATIVE = ROOT / "native"
BUILD_DIR = ROOT / "build" / "native"
ADDON = ROOT / "addon"
LIB_DIR = ADDON / "lib"
LIB_NAME = {"win32": "silhouette_core.dll", "darwin": "libsilhouette_core.dylib"}.get(
    sys.platform, "libsilhouette_core.so")
PYTHON_VERSION = (3, 11)  # the bpy 5.0.1 wheel exists for CPython 3.11 only


class BuildError(RuntimeError):
    """A step failed; the message says what to do about it."""


def log(message: str) -> None:
    print(f"[build.py] {message}", flush=True)


def run(cmd: list[str], **kwargs) -> None:
    log("$ " + " ".join(str(c) for c in cmd))
    result = subprocess.run(cmd, **kwargs)
    if result.returncode != 0:
        raise BuildError(f"command failed with exit code {result.returncode}: {' '.join(map(str, cmd))}")


def require_tool(name: str, hint: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise BuildError(f"'{name}' was not found on PATH. {hint}")
    return path


# --------------------------------------------------------------------------- environment

def venv_python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def find_base_python() -> str:
    """A CPython 3.11 interpreter to create the venv with."""
    if sys.version_info[:2] == PYTHON_VERSION:
        return sys.executable
    wanted = "python{}.{}".format(*PYTHON_VERSION)
    path = shutil.which(wanted)
    if path is None:
        raise BuildError(
            f"Python {PYTHON_VERSION[0]}.{PYTHON_VERSION[1]} is needed (the bpy 5.0.1 wheel is built for it), "
            f"but this is Python {sys.version.split()[0]} and '{wanted}' is not on PATH. "
            f"Install Python 3.11 (e.g. 'apt-get install python3.11-venv' or pyenv) and run build.py again.")
    return path


def requirements_stamp() -> str:
    return hashlib.sha256(REQUIREMENTS.read_bytes()).hexdigest()


def ensure_venv() -> Path:
    """Create .venv with the pinned requirements unless it is already up to date."""
    stamp_file = VENV / ".requirements.sha256"
    python = venv_python()
    if python.exists() and stamp_file.exists() and stamp_file.read_text().strip() == requirements_stamp():
        return python
    started = time.time()
    if not python.exists():
        base = find_base_python()
        log(f"creating {VENV} with {base}")
        run([base, "-m", "venv", str(VENV)])
    run([str(python), "-m", "pip", "install", "--disable-pip-version-check", "-q", "-r", str(REQUIREMENTS)])
    stamp_file.write_text(requirements_stamp())
    log(f"virtual environment ready in {time.time() - started:.0f} s")
    return python


# --------------------------------------------------------------------------- native build

def build_native() -> Path:
    """Configure and build native/ in Release, then copy the library into addon/lib/."""
    require_tool("cmake", "Install CMake 3.16 or newer (e.g. 'apt-get install cmake').")
    if not (shutil.which("c++") or shutil.which("g++") or shutil.which("clang++")):
        raise BuildError("No C++17 compiler found (c++, g++ or clang++). Install one, e.g. 'apt-get install g++'.")
    generator = ["-G", "Ninja"] if shutil.which("ninja") else []
    if not (BUILD_DIR / "CMakeCache.txt").exists():
        BUILD_DIR.mkdir(parents=True, exist_ok=True)
        run(["cmake", "-S", str(NATIVE), "-B", str(BUILD_DIR), "-DCMAKE_BUILD_TYPE=Release", *generator])
    run(["cmake", "--build", str(BUILD_DIR), "--config", "Release", "--parallel", str(os.cpu_count() or 2)])
    built = next((p for p in BUILD_DIR.rglob(LIB_NAME) if p.is_file()), None)
    if built is None:
        raise BuildError(f"the build finished but {LIB_NAME} was not found under {BUILD_DIR}")
    LIB_DIR.mkdir(exist_ok=True)
    target = LIB_DIR / LIB_NAME
    # Copy to a temporary name and rename, so a running process never loads half a file.
    tmp = target.with_suffix(target.suffix + ".tmp")
    shutil.copy2(built, tmp)
    os.replace(tmp, target)
    log(f"native library: {target}")
    return target


def ensure_scenes(python: Path) -> None:
    """Generate the scenes in blend_scenes/ whose .blend files are missing (a few seconds)."""
    run([str(python), "-m", "blend_scenes.generate", "--missing"], cwd=ROOT)


def prepare(scenes: bool = True) -> Path:
    python = ensure_venv()
    build_native()
    if scenes:
        ensure_scenes(python)
    return python


# --------------------------------------------------------------------------- commands

def cmd_setup(args) -> None:
    ensure_venv()


def cmd_build(args) -> None:
    prepare(scenes=False)


def cmd_scenes(args) -> None:
    python = ensure_venv()
    run([str(python), "-m", "blend_scenes.generate", *args.scene_args], cwd=ROOT)


def cmd_references(args) -> None:
    python = prepare()
    run([str(python), "-m", "blend_scenes.references", *args.reference_args], cwd=ROOT)


def cmd_test(args) -> None:
    python = prepare()
    run([str(python), "-m", "pytest", "-q", *args.pytest_args], cwd=ROOT)


def cmd_lint(args) -> None:
    python = ensure_venv()
    run([str(python), "-m", "ruff", "check", *(args.lint_args or ["."])], cwd=ROOT)


def cmd_blender(args) -> None:
    sys.path.insert(0, str(ROOT))
    from tools import real_blender  # stdlib only, like this file
    try:
        root = real_blender.provision()
        info = real_blender.provision_info(root)
    except real_blender.RealBlenderError as error:
        raise BuildError(str(error)) from None
    log(f"Blender {info['blender_version']} (Python {info['python_version']}, numpy {info['numpy_version']}) "
        f"in {root}")
    log(f"provisioned {info['provisioned_at']} in {info['seconds']:.0f} s, {info['disk_bytes'] / 2**30:.2f} GiB")
    # The current LTS as the bpy module beside it; its wheels are downloaded with the venv's pip.
    try:
        lts = real_blender.provision_lts(pip_python=str(ensure_venv()))
    except (real_blender.RealBlenderError, OSError, subprocess.SubprocessError) as error:
        raise BuildError(f"the Blender {real_blender.LTS['bpy']} module could not be installed: {error}") from None
    log(f"Blender {lts['blender_version']} module (Python {lts['python_version']}, numpy {lts['numpy_version']}) "
        f"in {root}{lts['venv']}, {lts['disk_bytes'] / 2**30:.2f} GiB; run the tests that need them with: "
        "python3 build.py test tests -m real_blender")


BENCHMARKS = {
    "speed": ROOT / "tests" / "benchmarks" / "core_speed.py",
    "shade-points": ROOT / "tests" / "benchmarks" / "shade_points.py",
    "accuracy": ROOT / "tests" / "benchmarks" / "accuracy.py",
    "lamps": ROOT / "tests" / "benchmarks" / "lamp_speed.py",
    "farm": ROOT / "tests" / "benchmarks" / "farm_shards.py",
    "production": ROOT / "tests" / "benchmarks" / "production.py",
}


# The demo: the default scene's target (Suzanne) at 1024 x 1024, High quality (K = 64): about
# 12 s of baking on 2 cores (K = 32 costs about as much here; the error is 3x smaller at 64).
DEMO_SCENE = ROOT / "blend_scenes" / "demo.blend"
DEMO_OUT = ROOT / "out" / "demo"
DEMO_BAKE = ["--outputs", "ao,irradiance", "--size", "1024", "--resolution", "high", "--previews"]


def cmd_demo(args) -> None:
    """Set up, build, generate blend_scenes/demo.blend and bake it with the batch CLI, as a user would."""
    import json

    started = time.time()
    python = prepare(scenes=False)
    run([str(python), "-m", "blend_scenes.generate", "--only", "demo"], cwd=ROOT)
    baking = time.time()
    run([str(python), "-m", "addon.batch", str(DEMO_SCENE), *DEMO_BAKE, "--out", str(DEMO_OUT)], cwd=ROOT)
    finished = time.time()
    try:
        report = json.loads((DEMO_OUT / "report.json").read_text())
    except (OSError, ValueError) as error:
        raise BuildError(f"the bake finished but its report {DEMO_OUT / 'report.json'} is unreadable: "
                         f"{error}") from None
    log(f"demo: {DEMO_SCENE.relative_to(ROOT)} -> {DEMO_OUT}")
    for target in report["objects"]:
        log(f"  {target['name']}: {target['shade_points']:,} shade points, core {target['core_seconds']:.1f} s")
        for output in target["outputs"]:
            error = output["expected_error"]
            basis = error.get("measured_for", output["output"])  # e.g. irradiance in a uniform world: AO's
            basis = "" if basis == output["output"] else f", {basis}"
            log(f"    {output['label']}: {DEMO_OUT / output['file']} (preview {output['preview']}; expected "
                f"{error['metric']} {error['value']:.1e}{basis})")
    log(f"  report: {DEMO_OUT / 'report.json'}")
    log(f"demo done in {finished - started:.1f} s: setup and scene {baking - started:.1f} s, bake (CLI process) "
        f"{finished - baking:.1f} s; K = {report['settings']['resolution']} on {report['plan']['threads']} threads")


def cmd_bench(args) -> None:
    python = prepare()
    script = BENCHMARKS.get(args.which)
    if script is None:
        raise BuildError(f"unknown benchmark {args.which!r}; choose from {', '.join(BENCHMARKS)}")
    run([str(python), str(script), *args.bench_args], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})


def addon_version() -> str:
    import tomllib

    with open(ADDON / "blender_manifest.toml", "rb") as f:
        return tomllib.load(f)["version"]


# What goes into the extension: the package's Python files, its data and the native library.
PACKAGE_SUFFIXES = {".py", ".toml", ".json"}


def package_files() -> list[Path]:
    files = [p for p in ADDON.rglob("*") if p.is_file() and p.suffix in PACKAGE_SUFFIXES
             and "__pycache__" not in p.parts and not p.name.startswith(".")]
    return sorted(files) + [LIB_DIR / LIB_NAME]


def build_package() -> Path:
    """dist/silhouette_bake-<version>.zip: the manifest at the zip's root (what Blender's
    'Install from Disk' and extensions.package_install_files expect), the native library in lib/."""
    import zipfile

    build_native()
    DIST = ROOT / "dist"
    DIST.mkdir(exist_ok=True)
    target = DIST / f"silhouette_bake-{addon_version()}.zip"
    tmp = target.with_suffix(".zip.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in package_files():
            archive.write(path, path.relative_to(ADDON).as_posix())
    os.replace(tmp, target)
    log(f"extension package: {target} ({target.stat().st_size / 1024:.0f} KiB)")
    return target


def cmd_package(args) -> None:
    ensure_venv()
    build_package()


COMMANDS = {
    "demo": cmd_demo,
    "setup": cmd_setup,
    "build": cmd_build,
    "test": cmd_test,
    "lint": cmd_lint,
    "bench": cmd_bench,
    "scenes": cmd_scenes,
    "references": cmd_references,
    "blender": cmd_blender,
    "package": cmd_package,
}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="set up, build, generate the demo scene and bake AO and irradiance with the batch CLI")
    sub.add_parser("setup", help="create .venv with the pinned requirements")
    sub.add_parser("build", help="build native/ and copy the library into addon/lib")
    sub.add_parser("test", help="build and run the test suite; further arguments go to pytest")
    sub.add_parser("lint", help="check the Python sources with ruff (ruff.toml); further arguments go to 'ruff check'")
    p_bench = sub.add_parser("bench", help="benchmarks that print figures: speed (default), shade-points, accuracy, "
                                         "lamps, farm")
    p_bench.add_argument("which", nargs="?", default="speed", help="which benchmark")
    p_bench.add_argument("bench_args", nargs=argparse.REMAINDER, help="arguments for the benchmark script")
    p_scenes = sub.add_parser("scenes", help="(re)generate the scenes in blend_scenes/ (all, or --only NAME ...)")
    p_scenes.add_argument("scene_args", nargs=argparse.REMAINDER, help="arguments for blend_scenes.generate")
    p_refs = sub.add_parser("references", help="bake the Cycles references into blend_scenes/references/ (minutes)")
    p_refs.add_argument("reference_args", nargs=argparse.REMAINDER, help="arguments for blend_scenes.references")
    sub.add_parser("package", help="build and write dist/silhouette_bake-<version>.zip, the installable extension")
    sub.add_parser("blender", help="provision a real Blender (Debian trixie chroot) outside the repository; "
                                   "set $SILHOUETTE_BAKE_BLENDER_ROOT to choose where")
    # Everything after 'test', 'lint', 'scenes' and 'references' belongs to the tool they run (options
    # included, which argparse's REMAINDER would reject first), so it is split off first.
    passthrough = []
    if argv and argv[0] in ("test", "lint", "scenes", "references"):
        argv, passthrough = argv[:1], argv[1:]
    args = parser.parse_args(argv)
    args.pytest_args = args.lint_args = args.scene_args = args.reference_args = passthrough
    try:
        COMMANDS[args.command](args)
    except BuildError as error:
        print(f"build.py {args.command}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"build.py {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
