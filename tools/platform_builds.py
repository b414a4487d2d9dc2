"""The native core built for every platform the extension ships for, from this Linux machine, and
what can be checked of each build here (standard library only: build.py imports it before any
virtual environment exists).

    from tools import platform_builds as pb
    library = pb.build("windows-x64", python=".venv/bin/python")   # build/platforms/windows-x64/
    facts = pb.inspect("windows-x64", library)                     # format, architecture, exports, ...

Toolchains (native/cmake/), all with the flags of native/CMakeLists.txt (no fast-math, no
contraction of a * b + c into FMA, IEEE semantics):

- windows-x64: Debian's mingw-w64 GCC 12 (posix threads), the C++ runtime and winpthreads linked
  into the DLL, which then needs only KERNEL32.dll and msvcrt.dll.
- macos-arm64, macos-x64: zig (the ziglang package of requirements.txt): clang with its own libc++
  linked statically, against Apple's libSystem (stubs, no SDK needed), macOS 11.0 and later.
- linux-x64: zig again, against glibc 2.28 (every Linux that Blender 4.2 supports), so the package
  does not depend on this machine's newer glibc.  The development build (build/native, what the
  test suite loads) is the host compiler's.

The Windows build runs here under wine (tests/test_platform_builds.py); the macOS builds cannot
run here and are checked as files (``inspect``): Mach-O architecture, minimum macOS version,
exported symbols and that every undefined symbol is bound to libSystem.
"""
from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "native"
TOOLCHAINS = NATIVE / "cmake"
BUILD_ROOT = ROOT / "build" / "platforms"

#: zig's target per platform built with zig: architecture, OS and its oldest supported version.
ZIG_TARGETS = {
    "linux-x64": "x86_64-linux-gnu.2.28",
    "macos-arm64": "aarch64-macos.11.0",
    "macos-x64": "x86_64-macos.11.0",
}
MINGW_COMPILER = "x86_64-w64-mingw32-g++-posix"
#: What each platform's build says of itself (README, build.py's log).
COMPILERS = {
    "linux-x64": "zig's clang, libc++ static, for glibc 2.28",
    "macos-arm64": "zig's clang, libc++ static",
    "macos-x64": "zig's clang, libc++ static",
    "windows-x64": "mingw-w64 GCC (posix threads, runtime static)",
}
#: Symbols a Mach-O build exports beside the C ABI: the linker's image header and DSO handle, and
#: the global operator new and delete of the libc++ that zig links in (Note: Mach-O coalesces
#: such weak C++ definitions across images, as with any library that carries its own libc++).
MACHO_RUNTIME_EXPORTS = re.compile(r"^(__mh_dylib_header|___dso_handle|__Znwm.*|__Znam.*|__ZdlPv.*|__ZdaPv.*)$")


class PlatformBuildError(RuntimeError):
    """A platform's build or check failed; the message says what to install or do."""


def library_file(platform_name: str) -> str:
    from addon import platforms  # stdlib only

    return platforms.library_file(platform_name)


def build_dir(platform_name: str) -> Path:
    """Where a platform's CMake build lives (outside addon/: the package step copies from here)."""
    return BUILD_ROOT / platform_name


def zig_executable(python: str | os.PathLike) -> Path:
    """The zig binary of the ziglang package installed in `python`'s environment."""
    probe = subprocess.run([str(python), "-c", "import ziglang, pathlib; print(pathlib.Path(ziglang.__file__).parent)"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        raise PlatformBuildError(f"the ziglang package is not installed in {python} (it is in requirements.txt: "
                                 f"run 'python3 build.py setup'): {probe.stderr.strip()[-300:]}")
    zig = Path(probe.stdout.strip()) / ("zig.exe" if os.name == "nt" else "zig")
    if not zig.is_file():
        raise PlatformBuildError(f"the ziglang package in {python} has no {zig.name} at {zig}")
    return zig


def cmake_arguments(platform_name: str, python: str | os.PathLike) -> list[str]:
    """The CMake configure arguments that select `platform_name`'s toolchain."""
    if platform_name == "windows-x64":
        if shutil.which(MINGW_COMPILER) is None:
            raise PlatformBuildError(f"'{MINGW_COMPILER}' was not found: install Debian's cross compilers "
                                     "('apt-get install mingw-w64') to build for windows-x64")
        return [f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAINS / 'windows-x64-mingw.cmake'}"]
    if platform_name in ZIG_TARGETS:
        return [f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAINS / 'zig.cmake'}", f"-DSB_ZIG={zig_executable(python)}",
                f"-DSB_ZIG_TARGET={ZIG_TARGETS[platform_name]}"]
    raise PlatformBuildError(f"no toolchain for {platform_name!r}; the platforms are {', '.join(COMPILERS)}")


def _run(argv: list[str], what: str, log=None) -> None:
    if log:
        log("$ " + " ".join(argv))
    result = subprocess.run(argv, capture_output=True, text=True)
    if result.returncode != 0:
        raise PlatformBuildError(f"{what} failed (exit code {result.returncode}):\n"
                                 f"{(result.stdout + result.stderr)[-4000:]}")


def build(platform_name: str, python: str | os.PathLike, *, directory: Path | None = None,
          targets: tuple[str, ...] = ("silhouette_core",), log=None) -> Path:
    """Configure (once) and build `targets` for `platform_name` in `directory` (default
    build/platforms/<platform>/); returns the path of the built library."""
    directory = Path(directory) if directory is not None else build_dir(platform_name)
    if not (directory / "CMakeCache.txt").is_file():
        directory.mkdir(parents=True, exist_ok=True)
        generator = ["-G", "Ninja"] if shutil.which("ninja") else []
        _run(["cmake", "-S", str(NATIVE), "-B", str(directory), "-DCMAKE_BUILD_TYPE=Release", *generator,
              *cmake_arguments(platform_name, python)], f"configuring the {platform_name} build", log)
    _run(["cmake", "--build", str(directory), "--parallel", str(os.cpu_count() or 2), "--target", *targets],
         f"building {' '.join(targets)} for {platform_name}", log)
    library = directory / library_file(platform_name)
    if not library.is_file():
        raise PlatformBuildError(f"the {platform_name} build finished but {library} is missing")
    return library


# --------------------------------------------------------------------------- checks of the files

@dataclass
class LibraryFacts:
    """What a built library is, read from the file with LLVM's tools."""

    platform: str
    file_format: str                 # llvm-readobj's Format: elf64-x86-64, COFF-x86-64, Mach-O arm64, ...
    architecture: str                # x86_64 or aarch64
    exports: list[str]               # defined global symbols (the export table of a DLL)
    dependencies: list[str]          # NEEDED libraries, imported DLLs, LC_LOAD_DYLIB paths
    unbound: list[str] = field(default_factory=list)   # Mach-O: undefined symbols bound to no library
    minimum_os: str | None = None    # Mach-O: "macOS <LC_BUILD_VERSION minos>"; ELF: "glibc <newest GLIBC_ symbol>"
    sha256: str = ""

    def c_abi_exports(self) -> list[str]:
        """The exported sb_* functions, without the Mach-O leading underscore."""
        names = [name[1:] if self.file_format.startswith("Mach-O") else name for name in self.exports]
        return sorted(name for name in names if name.startswith("sb_"))


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise PlatformBuildError(f"'{name}' was not found: install LLVM's tools ('apt-get install llvm')")
    return path


def _output(argv: list[str]) -> str:
    result = subprocess.run(argv, capture_output=True, text=True)
    if result.returncode != 0:
        raise PlatformBuildError(f"{' '.join(argv)} failed: {result.stderr.strip()[-1000:]}")
    return result.stdout


def _version_key(version: str) -> tuple[int, ...]:
    return tuple(int(part) for part in version.split("."))


def inspect(platform_name: str, library: str | os.PathLike) -> LibraryFacts:
    """Reads `library` (built for `platform_name`) with llvm-readobj, llvm-readelf and llvm-nm."""
    path = str(library)
    headers = _output([_tool("llvm-readobj"), "--file-headers", path])
    file_format = re.search(r"^Format: (.+)$", headers, re.M).group(1).strip()
    architecture = re.search(r"^Arch: (.+)$", headers, re.M).group(1).strip()
    facts = LibraryFacts(platform_name, file_format, architecture, [], [],
                         sha256=hashlib.sha256(Path(path).read_bytes()).hexdigest())
    if file_format.startswith("COFF"):
        tables = _output([_tool("llvm-readobj"), "--coff-exports", "--coff-imports", path])
        facts.exports = sorted(re.findall(r"^Export \{\s*\n\s*Ordinal: \d+\s*\n\s*Name: (\S+)", tables, re.M))
        facts.dependencies = re.findall(r"^Import \{\s*\n\s*Name: (\S+)", tables, re.M)
    elif file_format.startswith("Mach-O"):
        symbols = _output([_tool("llvm-nm"), "-m", path]).splitlines()
        facts.exports = sorted(line.split()[-1] for line in symbols
                               if "(undefined)" not in line and " external " in line and "non-external" not in line)
        facts.unbound = sorted(line.split()[2] for line in symbols
                               if "(undefined)" in line and "(from " not in line)
        facts.dependencies = re.findall(r"^\s+(\S+) \(compatibility version",
                                        _output([_tool("llvm-objdump"), "--macho", "--dylibs-used", path]), re.M)[1:]
        load_commands = _output([_tool("llvm-objdump"), "--macho", "--private-headers", path])
        found = re.search(r"cmd LC_BUILD_VERSION.*?minos (\S+)", load_commands, re.S)
        facts.minimum_os = "macOS " + found.group(1) if found else None
    else:
        table = _output([_tool("llvm-readelf"), "--dyn-syms", "--wide", path]).splitlines()
        rows = [line.split() for line in table if re.match(r"^\s*\d+:", line)]
        facts.exports = sorted(row[7] for row in rows if len(row) >= 8 and row[6] != "UND"
                               and row[4] in ("GLOBAL", "WEAK", "UNIQUE") and row[5] == "DEFAULT")
        versions = {found for row in rows if len(row) >= 8 for found in re.findall(r"@+GLIBC_([\d.]+)", row[7])}
        facts.minimum_os = "glibc " + max(versions, key=_version_key) if versions else None
        needed = _output([_tool("llvm-readobj"), "--needed-libs", path])
        facts.dependencies = re.findall(r"^\s+(\S+\.so\S*)$", needed, re.M)
    return facts


def declared_c_abi() -> list[str]:
    """The functions silhouette.h declares (SB_API), sorted: what every build must export."""
    header = (NATIVE / "include" / "silhouette" / "silhouette.h").read_text()
    return sorted(set(re.findall(r"^SB_API\b[^(;]*?\b(sb_\w+)\s*\(", header, re.M)))
