"""The platforms the extension is built for, in Blender's names, and the native library's file on
each (standard library only: build.py imports it before any virtual environment exists).

Blender names a platform ``<system>-<machine>`` (``platform_from_this_system`` of its extension
code): ``linux-x64``, ``macos-arm64``, ``macos-x64``, ``windows-x64``.  An extension package is
built for one of them (``silhouette_bake-<version>-<platform with _ for ->.zip``) and holds that
platform's library in ``lib/``.
"""
from __future__ import annotations

import platform

#: The platforms that packages are built for (python3 build.py package --platform all).
PLATFORMS = ("linux-x64", "macos-arm64", "macos-x64", "windows-x64")

#: The native library's file name per operating system (the first part of a platform's name).
LIBRARY_FILES = {"linux": "libsilhouette_core.so", "macos": "libsilhouette_core.dylib",
                 "windows": "silhouette_core.dll"}

_SYSTEMS = {"darwin": "macos"}
_MACHINES = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64", "aarch32": "arm32"}


def current(system: str | None = None, machine: str | None = None) -> str:
    """Blender's name of the platform this process runs on (of `system` and `machine` as
    ``platform.system()`` and ``platform.machine()`` spell them, where given): an x64 Blender
    under Rosetta on an Apple silicon Mac is ``macos-x64``, which is the build it loads."""
    system = (system if system is not None else platform.system()).lower()
    machine = (machine if machine is not None else platform.machine()).lower()
    return f"{_SYSTEMS.get(system, system)}-{_MACHINES.get(machine, machine)}"


def library_file(platform_name: str) -> str:
    """The native library's file name on `platform_name` (by its operating system; a platform
    that no package is built for gets its system's name, or the Linux one)."""
    return LIBRARY_FILES.get(platform_name.split("-")[0], LIBRARY_FILES["linux"])


def package_suffix(platform_name: str) -> str:
    """The part of a package's file name that names its platform, as Blender's
    ``extension build --split-platforms`` writes it: ``windows-x64`` -> ``windows_x64``."""
    return platform_name.replace("-", "_")
