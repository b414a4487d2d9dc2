"""The Python layer on Windows and macOS, as far as Linux can show it: every module of addon/
imported and exercised in a fresh interpreter whose POSIX-only modules are gone (fcntl, termios,
pwd, grp, resource, posix, ...) and whose os.name, sys.platform, platform.system()/machine(),
signal module and os functions are Windows' (or macOS'), and Windows paths (ntpath) through the
command line's parsing and file names and the farm's path mapping (tests/test_farm_platforms.py
renders the job template for a Windows worker).

What cannot be faked on Linux is left as it is and said so: pathlib picks its Windows flavour from
os.name, which cannot be instantiated here, so paths stay POSIX ones in the faked interpreter (the
Windows paths are checked with PureWindowsPath and ntpath instead); and filelock, the maintained
library that staging locks with, is imported as this machine's (its Windows lock is its own,
LockFileEx, tested on Windows by its project).
"""
from __future__ import annotations

import json
import ntpath
import os
import subprocess
import sys
from pathlib import Path, PureWindowsPath

import pytest

from addon import platforms

ROOT = Path(__file__).resolve().parent.parent
LIBRARY = ROOT / "addon" / "lib" / platforms.library_file(platforms.current())

#: Runs in a fresh interpreter: fakes the platform, imports every addon module, exercises them and
#: prints RESULT <json>.
FAKE = r'''
import importlib, json, os, pkgutil, platform, signal, sys, tempfile, time, types
# What addon/ and its imports need, imported before the platform changes (as Python on that
# platform would have them): the standard library, numpy, bpy, filelock.
import argparse, contextlib, ctypes, dataclasses, errno, hashlib, math, pathlib, re, secrets, shutil, struct
import subprocess, threading, tomllib, zipfile, zlib
import numpy, bpy, filelock, OpenImageIO
TEMPORARY = pathlib.Path(tempfile.mkdtemp())  # before the platform changes: Windows' would be the cwd here
TARGET = sys.argv[1]
HIDDEN = ["fcntl", "termios", "tty", "pty", "pwd", "grp", "resource", "posix", "syslog", "readline", "_posixshmem"]
for name in HIDDEN:
    sys.modules[name] = None          # "import fcntl" now raises ImportError
if TARGET == "windows":
    os.name, sys.platform = "nt", "win32"
    platform.system, platform.machine = (lambda: "Windows"), (lambda: "AMD64")
    for name in ("SIGHUP", "SIGKILL", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGCHLD", "SIGPIPE", "SIGCONT",
                 "SIGSTOP", "SIGTSTP", "pthread_sigmask", "pthread_kill", "setitimer", "alarm", "siginterrupt"):
        if hasattr(signal, name):
            delattr(signal, name)
    signal.SIGBREAK, signal.CTRL_C_EVENT, signal.CTRL_BREAK_EVENT = 21, 0, 1
    for name in ("fork", "getuid", "geteuid", "getpgid", "killpg", "setsid", "sched_getaffinity", "uname",
                 "statvfs", "getloadavg", "sync"):
        if hasattr(os, name):
            delattr(os, name)
    # pathlib would make WindowsPath objects, which Linux cannot instantiate: stay POSIX (Python
    # 3.11's pathlib, the venv's).
    pathlib.Path.__new__ = lambda cls, *args, **kwargs: (
        pathlib.PosixPath if cls is pathlib.Path else cls)._from_parts(args)
else:
    sys.platform = "darwin"
    platform.system, platform.machine = (lambda: "Darwin"), (lambda: "arm64")
    if hasattr(os, "sched_getaffinity"):
        del os.sched_getaffinity       # macOS has none
for name in [m for m in sys.modules if m == "addon" or m.startswith("addon.")]:
    del sys.modules[name]
sys.path.insert(0, os.getcwd())
import addon
modules = sorted(info.name for info in pkgutil.walk_packages(addon.__path__, "addon."))
for name in modules:
    importlib.import_module(name)
out = {"modules": modules, "hidden_imported": [n for n in HIDDEN if sys.modules.get(n) is not None]}

from addon import core, core_library, platforms, staging
out["platform"] = platforms.current()
out["candidates"] = [p.name for p in core_library.library_candidates()]
os.environ.pop("SILHOUETTE_CORE_LIBRARY", None)
core_library._library = None
try:
    core_library.load_library()
except core.CoreLibraryError as error:
    out["missing_library"] = str(error)
# The core itself, through the override: this machine's build, loaded by ctypes with this
# machine's loader (ctypes.CDLL takes the Windows branch under os.name "nt").
os.environ["SILHOUETTE_CORE_LIBRARY"] = sys.argv[2]
core_library._library = None
faked_name, os.name = os.name, "posix"
core_library.load_library()
os.name = faked_name
quad = numpy.array([[-1, -1, -50], [1, -1, -50], [1, 1, -50], [-1, 1, -50.0]])
scene = core.Scene(quad, [[0, 1, 2], [0, 2, 3]])
out["ao"] = scene.integrate([[0, 0, 0]], [[0, 0, 1]], resolution=16, threads=2)["ao"].tolist()

from addon.cli import signals as cli_signals
out["signals"] = sorted(n for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGBREAK")
                        if getattr(signal, n, None) in cli_signals.HANDLED_SIGNALS)
handler = cli_signals.Signals()
handler.install()
handler.restore()

# Staging: a commit; a destination another program holds for a moment; one it holds for good.
folder = TEMPORARY
area = staging.Staging(folder)
out["staged"] = sorted(p.name for p in area.folder.iterdir())
area.path("a.exr").write_text("new a")
area.path("b.exr").write_text("new b")
(folder / "b.exr").write_text("old b")
real_replace, refusals = os.replace, {"count": 0}
def held_for_a_moment(source, destination):
    if pathlib.Path(destination).name == "b.exr" and refusals["count"] < 3:
        refusals["count"] += 1
        raise PermissionError(13, "Access is denied")
    real_replace(source, destination)
if TARGET == "windows":  # POSIX renames over open files: nothing to wait for there
    os.replace = held_for_a_moment
area.commit([(area.path("a.exr"), folder / "a.exr"), (area.path("b.exr"), folder / "b.exr")])
os.replace = real_replace
out["after_commit"] = sorted(p.name for p in folder.iterdir())
out["refusals"] = refusals["count"]
area = staging.Staging(folder)
for name in ("a.exr", "b.exr"):
    area.path(name).write_text("newer " + name)
if TARGET != "windows":
    area.discard()
    shutil.rmtree(folder)
    print("RESULT " + json.dumps(out))
    sys.exit(0)
def held_for_good(source, destination):
    if pathlib.Path(destination).name == "b.exr":
        raise PermissionError(13, "Access is denied")
    real_replace(source, destination)
os.replace = held_for_good
staging.REPLACE_PATIENCE_SECONDS = 0.2
try:
    area.commit([(area.path("a.exr"), folder / "a.exr"), (area.path("b.exr"), folder / "b.exr")])
except PermissionError as error:
    out["held_error"] = str(error)
area.discard()                          # what the CLI does on failure: the journal must stay
os.replace = real_replace
out["left_for_recovery"] = area.folder.is_dir() and (area.folder / staging.JOURNAL).is_file()
out["recovered"] = staging.recover(folder)
out["finally"] = {p.name: p.read_text() for p in sorted(folder.iterdir())}
shutil.rmtree(folder)

from addon import batch
out["batch_help"] = batch.main(["--help"], stdout=open(os.devnull, "w"), stderr=open(os.devnull, "w"))
print("RESULT " + json.dumps(out))
'''


def run_faked(target: str) -> dict:
    if not LIBRARY.is_file():
        pytest.skip(f"{LIBRARY} is not built (python3 build.py build)")
    result = subprocess.run([sys.executable, "-c", FAKE, target, str(LIBRARY)], capture_output=True, text=True,
                            cwd=ROOT, timeout=300, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    lines = [line for line in result.stdout.splitlines() if line.startswith("RESULT ")]
    assert result.returncode == 0 and lines, result.stdout[-3000:] + result.stderr[-6000:]
    return json.loads(lines[-1][len("RESULT "):])


def every_addon_module() -> list[str]:
    names = []
    for path in (ROOT / "addon").rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return sorted(names)


def test_every_module_imports_and_works_on_faked_windows():
    out = run_faked("windows")
    assert out["modules"] == [m for m in every_addon_module() if m != "addon"]
    assert out["hidden_imported"] == []
    assert out["platform"] == "windows-x64"
    assert out["candidates"][-2:] == ["silhouette_core.dll", "silhouette_core.dll"]
    message = out["missing_library"]
    assert "not built for windows-x64" in message and "silhouette_core.dll" in message
    assert "silhouette_bake-<version>-windows_x64.zip" in message
    assert out["ao"] == [1.0]
    assert out["signals"] == ["SIGBREAK", "SIGINT", "SIGTERM"]
    assert out["staged"] == ["lock"]
    assert out["after_commit"] == ["a.exr", "b.exr"] and out["refusals"] == 3
    assert "another program has it open" in out["held_error"] and "b.exr" in out["held_error"]
    assert out["left_for_recovery"] is True
    assert len(out["recovered"]) == 1 and out["recovered"][0].startswith("finished the interrupted commit")
    assert out["finally"] == {"a.exr": "newer a.exr", "b.exr": "newer b.exr"}
    assert out["batch_help"] == 0


def test_every_module_imports_and_works_on_faked_macos():
    out = run_faked("macos")
    assert out["platform"] == "macos-arm64" and out["hidden_imported"] == []
    assert out["candidates"][-1] == "libsilhouette_core.dylib"
    assert "not built for macos-arm64" in out["missing_library"]
    assert "silhouette_bake-<version>-macos_arm64.zip" in out["missing_library"]
    assert out["ao"] == [1.0] and out["signals"] == ["SIGHUP", "SIGINT", "SIGTERM"]


# --------------------------------------------------------------------------- Windows paths

WINDOWS_ARGUMENTS = [r"P:\projects\shot 010\scene.blend", "--out", r"\\farm\renders\shot 010\bake",
                     "--save-blend", r"D:\bakes\scene.baked.blend", "--shard", "3/16", "--objects", "Rock:LOD0,CON"]


def test_windows_paths_pass_through_the_command_line_intact():
    from addon.cli.arguments import parser

    options = parser().parse_args(WINDOWS_ARGUMENTS)
    assert options.blend == WINDOWS_ARGUMENTS[0]           # neither ':' nor '\\' is taken apart
    assert options.out == WINDOWS_ARGUMENTS[2] and options.save_blend == WINDOWS_ARGUMENTS[4]
    assert tuple(options.shard) == (3, 16)
    blend = PureWindowsPath(options.blend)
    assert blend.drive == "P:" and blend.stem == "scene" and blend.parent.name == "shot 010"
    assert PureWindowsPath(options.out).drive == r"\\farm\renders"


def test_file_names_are_valid_on_windows():
    """Object names become file names: no character Windows refuses, no device name."""
    from addon.output_files import file_stem

    for name in ("Rock:LOD0", 'a<b>c"d|e?f*g', "back\\slash/fwd", "CON", "nul", "Com1", "LPT9.high", " trailing. "):
        stem = file_stem(name)
        filename = f"{stem}.ao.exr"
        assert not set('<>:"/\\|?*') & set(filename), filename
        assert filename.split(".")[0].upper() not in {"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(10)),
                                                      *(f"LPT{i}" for i in range(10))}, filename
        assert PureWindowsPath(filename).name == filename and not filename.endswith((" ", "."))


def test_template_path_defaults_with_windows_paths(monkeypatch):
    """The job template's path defaults, with Windows' os.path: below the template's folder a
    relative default, on another drive or above it none (OpenJD then takes the path at submission)."""
    import types

    from addon.farm import openjd

    monkeypatch.setattr(openjd, "os", types.SimpleNamespace(path=ntpath, sep="\\"))
    folder = PureWindowsPath(r"P:\projects\shot 010")
    assert openjd._path_default(folder / "scene.blend", folder) == {"default": "scene.blend"}
    assert openjd._path_default(folder / "out" / "bake", folder) == {"default": r"out\bake"}
    assert openjd._path_default(PureWindowsPath(r"D:\elsewhere\scene.blend"), folder) == {}
    assert openjd._path_default(PureWindowsPath(r"P:\projects\other.blend"), folder) == {}
