#!/usr/bin/env python3
"""Silhouette Bake: the one entry point.

    python3 build.py demo         set up, build, generate the default scene and bake it (the main job)
    python3 build.py test         set up, build and run the test suite
    python3 build.py lint         check the Python sources with ruff (the rules in ruff.toml)
    python3 build.py setup        create .venv with the pinned requirements (done by every command)
    python3 build.py build        build native/ (CMake, Release) and put the library into addon/
    python3 build.py bench [accuracy|lamps|farm|antialiasing|sh|glossy|sculpt]   benchmarks: core speed,
                                  error against time beside Cycles and Embree, what a lamp costs, sharded
                                  bakes of the demo (fixed part against integration per shard), adaptive
                                  anti-aliasing, each SH order's cost, the glossy output's error at each
                                  order, or a 1.6M-triangle sculpt baked onto its decimation, ours beside
                                  Cycles through both command lines; bench compare OLD_TREE: an older
                                  checkout's core against this one (speed, results, memory)
    python3 build.py package [--platform P|all]   write dist/silhouette_bake-<version>-<platform>.zip, the
                                  installable extension of this platform (or P: linux-x64, macos-arm64,
                                  macos-x64, windows-x64), cross-compiled here (tools/platform_builds.py)
    python3 build.py fuzz [--seeds N] [--first S]   seeded defects injected into the real meshes and the
                                  demo scene, each baked by the add-on and by Cycles (a few seconds a seed)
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
from pathlib import Path, PurePosixPath

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
from addon import platforms  # noqa: E402  (standard library only, like this file)

VENV = ROOT / ".venv"
REQUIREMENTS = ROOT / "requirements.txt"
NATIVE = ROOT / "native"
BUILD_DIR = ROOT / "build" / "native"
ADDON = ROOT / "addon"
LIB_DIR = ADDON / "lib"
LIB_NAME = platforms.library_file(platforms.current())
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
    place_wheels(python)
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
    "compare": ROOT / "tests" / "benchmarks" / "core_compare.py",
    "shade-points": ROOT / "tests" / "benchmarks" / "shade_points.py",
    "accuracy": ROOT / "tests" / "benchmarks" / "accuracy.py",
    "lamps": ROOT / "tests" / "benchmarks" / "lamp_speed.py",
    "farm": ROOT / "tests" / "benchmarks" / "farm_shards.py",
    "antialiasing": ROOT / "tests" / "benchmarks" / "antialiasing.py",
    "sh": ROOT / "tests" / "benchmarks" / "sh_cost.py",
    "glossy": ROOT / "tests" / "benchmarks" / "glossy_orders.py",
    "sculpt": ROOT / "tests" / "benchmarks" / "sculpt_bake.py",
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


def cmd_fuzz(args) -> None:
    """Many seeds of tests/defect_fuzz.py (the test suite runs a few): one line per scene, a summary,
    and exit status 1 if any scene broke an invariant."""
    python = prepare()
    run([str(python), str(ROOT / "tests" / "defect_fuzz.py"), *args.fuzz_args], cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)})


def addon_version() -> str:
    import tomllib

    with open(ADDON / "blender_manifest.toml", "rb") as f:
        return tomllib.load(f)["version"]


# What goes into the extension: the package's Python files, its data, the wheels its manifest names
# and one platform's native library.
PACKAGE_SUFFIXES = {".py", ".toml", ".json"}
MANIFEST = "blender_manifest.toml"
#: Wheels the manifest names, downloaded once (from pip's default index) and kept outside the tree.
WHEEL_CACHE = Path(os.environ.get("SILHOUETTE_BAKE_WHEEL_CACHE")
                   or Path.home() / ".cache" / "silhouette-bake" / "wheels" / "extension")


def package_files() -> list[Path]:
    """The add-on's own files (not lib/ or wheels/, which each platform's package gets its own)."""
    return sorted(p for p in ADDON.rglob("*") if p.is_file() and p.suffix in PACKAGE_SUFFIXES
                  and "__pycache__" not in p.parts and not p.name.startswith(".")
                  and p.relative_to(ADDON).parts[0] not in ("lib", "wheels"))


def manifest_wheels() -> list[str]:
    """The manifest's ``wheels`` entries (paths relative to the package root)."""
    import tomllib

    with open(ADDON / MANIFEST, "rb") as f:
        return list(tomllib.load(f).get("wheels", []))


def extension_wheels(python: Path) -> list[Path]:
    """The wheel files the manifest names, from the cache or downloaded into it with the venv's pip
    (its default index, by name and version, no dependencies: the manifest lists them all)."""
    found = []
    for entry in manifest_wheels():
        filename = Path(entry).name
        cached = WHEEL_CACHE / filename
        if not cached.is_file():
            name, version = filename.split("-")[:2]
            WHEEL_CACHE.mkdir(parents=True, exist_ok=True)
            download = WHEEL_CACHE / f".download-{os.getpid()}"
            shutil.rmtree(download, ignore_errors=True)
            try:
                run([str(python), "-m", "pip", "download", "--disable-pip-version-check", "-q", "--no-deps",
                     "--only-binary=:all:", "--dest", str(download), f"{name}=={version}"])
                if not (download / filename).is_file():
                    got = ", ".join(p.name for p in download.iterdir()) or "nothing"
                    raise BuildError(f"the manifest names {entry} but pip downloaded {got}: make the manifest's "
                                     f"wheels entry the file name of {name} {version}")
                os.replace(download / filename, cached)
            finally:
                shutil.rmtree(download, ignore_errors=True)
        found.append(cached)
    return found


def place_wheels(python: Path) -> None:
    """Put the manifest's wheels into addon/wheels/, as in the package, so a real Blender running
    this checkout imports them from there (addon/dependencies.py)."""
    folder = ADDON / "wheels"
    wanted = extension_wheels(python)
    folder.mkdir(exist_ok=True)
    for stale in folder.glob("*.whl"):
        if stale.name not in {w.name for w in wanted}:
            stale.unlink()
    for wheel in wanted:
        if not (folder / wheel.name).is_file():
            shutil.copy2(wheel, folder / f".{wheel.name}.tmp")
            os.replace(folder / f".{wheel.name}.tmp", folder / wheel.name)


def generated_manifest(platform: str) -> bytes:
    """The manifest of one platform's package: the source manifest with the ``[build.generated]``
    table that Blender's ``extension build --split-platforms`` appends (its platform, its wheels)."""
    def quoted(text: str) -> str:
        return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'

    return (ADDON / MANIFEST).read_bytes() + (
        "\n\n# BEGIN GENERATED CONTENT.\n# This must not be included in source manifests.\n[build.generated]\n"
        f"platforms = [{quoted(platform)}]\nwheels = [{', '.join(quoted(w) for w in manifest_wheels())}]\n"
        "# END GENERATED CONTENT.\n").encode()


def _zip_time() -> tuple[int, int, int, int, int, int]:
    """One time stamp for every member ($SOURCE_DATE_EPOCH, else 1980-01-01), so that a package
    is byte-identical whenever its contents are."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if not epoch:
        return (1980, 1, 1, 0, 0, 0)
    return time.gmtime(max(int(epoch), 315532800))[:6]


def write_package(platform: str, library: Path, wheels: list[Path]) -> Path:
    """dist/silhouette_bake-<version>-<platform>.zip (Blender's split-platform name): the manifest
    at the zip's root (what 'Install from Disk' and extension install-file expect), the wheels in
    wheels/, this platform's native library in lib/."""
    import zipfile

    members = [(path.relative_to(ADDON).as_posix(), path) for path in package_files() if path.name != MANIFEST]
    members += [(f"lib/{platforms.library_file(platform)}", library)]
    members += [(PurePosixPath(entry).as_posix(), path) for entry, path in zip(manifest_wheels(), wheels)]
    dist = ROOT / "dist"
    dist.mkdir(exist_ok=True)
    target = dist / f"silhouette_bake-{addon_version()}-{platforms.package_suffix(platform)}.zip"
    tmp = target.with_name(f".{target.name}.tmp")
    stamp = _zip_time()
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
        for name, data in [(MANIFEST, generated_manifest(platform))] + sorted(
                (name, path.read_bytes()) for name, path in members):
            info = zipfile.ZipInfo(name, date_time=stamp)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(info, data, compresslevel=9)
    os.replace(tmp, target)
    return target


def build_packages(platforms_wanted: list[str]) -> list[Path]:
    """Build each platform's library (tools/platform_builds.py) and write its package."""
    from tools import platform_builds

    python = ensure_venv()
    wheels = extension_wheels(python)
    written = []
    for platform in platforms_wanted:
        try:
            library = platform_builds.build(platform, python, log=log)
            facts = platform_builds.inspect(platform, library)
        except platform_builds.PlatformBuildError as error:
            raise BuildError(str(error)) from None
        target = write_package(platform, library, wheels)
        requires = f", needs {facts.minimum_os} or later" if facts.minimum_os else ""
        log(f"extension package: {target} ({target.stat().st_size / 1024:.0f} KiB): {facts.file_format}, "
            f"{platform_builds.COMPILERS[platform]}{requires}; library sha256 {facts.sha256[:16]}")
        written.append(target)
    return written


def build_package(platform: str | None = None) -> Path:
    """The package of one platform (default: this machine's), as the tests install it."""
    return build_packages([platform or platforms.current()])[0]


def cmd_package(args) -> None:
    wanted = list(platforms.PLATFORMS) if args.platform == "all" else [args.platform]
    build_packages(wanted)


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
    "fuzz": cmd_fuzz,
}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("demo", help="set up, build, generate the demo scene and bake AO and irradiance with the batch CLI")
    sub.add_parser("setup", help="create .venv with the pinned requirements")
    sub.add_parser("build", help="build native/ and copy the library into addon/lib")
    sub.add_parser("test", help="build and run the test suite; further arguments go to pytest")
    sub.add_parser("lint", help="check the Python sources with ruff (ruff.toml); further arguments go to 'ruff check'")
    p_bench = sub.add_parser("bench", help="benchmarks that print figures: speed (default), compare, shade-points, "
                                         "accuracy, lamps, farm, antialiasing, sh, glossy, sculpt")
    p_bench.add_argument("which", nargs="?", default="speed", help="which benchmark")
    p_bench.add_argument("bench_args", nargs=argparse.REMAINDER, help="arguments for the benchmark script")
    p_scenes = sub.add_parser("scenes", help="(re)generate the scenes in blend_scenes/ (all, or --only NAME ...)")
    p_scenes.add_argument("scene_args", nargs=argparse.REMAINDER, help="arguments for blend_scenes.generate")
    p_refs = sub.add_parser("references", help="bake the Cycles references into blend_scenes/references/ (minutes)")
    p_refs.add_argument("reference_args", nargs=argparse.REMAINDER, help="arguments for blend_scenes.references")
    p_package = sub.add_parser("package", help="build and write dist/silhouette_bake-<version>-<platform>.zip, the "
                                               "installable extension of one platform (default: this one) or all")
    p_package.add_argument("--platform", default=platforms.current(), choices=[*platforms.PLATFORMS, "all"],
                           help="the platform to package for (Blender's name), or all of them")
    sub.add_parser("fuzz", help="seeded defects in real meshes and the demo scene, baked by the add-on and Cycles; "
                                "--seeds N (default 200), --first S")
    sub.add_parser("blender", help="provision a real Blender (Debian trixie chroot) outside the repository; "
                                   "set $SILHOUETTE_BAKE_BLENDER_ROOT to choose where")
    # Everything after 'test', 'lint', 'scenes' and 'references' belongs to the tool they run (options
    # included, which argparse's REMAINDER would reject first), so it is split off first.
    passthrough = []
    if argv and argv[0] in ("test", "lint", "scenes", "references", "fuzz"):
        argv, passthrough = argv[:1], argv[1:]
    args = parser.parse_args(argv)
    args.pytest_args = args.lint_args = args.scene_args = args.reference_args = args.fuzz_args = passthrough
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
