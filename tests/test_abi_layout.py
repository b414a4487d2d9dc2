"""The Python binding's ctypes structs have the C header's layout.

native/src/c_abi_layout.cpp, compiled against native/include/silhouette/silhouette.h, prints each
struct's size and each field's offset and size; the ctypes mirrors (sb_light: ``addon.lights.SbLight``,
made from NativeLight's fields; sb_status and sb_scene_info: in ``addon/core_library.py``; all in
``core_library.ABI_STRUCTS``) must match them
field by field, in order, with the same total size (a field added on one side only changes it).
"""
from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import pytest

from addon import core_library

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build" / "native"   # where build.py configures native/

@pytest.fixture(scope="module")
def c_layout() -> dict:
    if shutil.which("cmake") is None or not (BUILD / "CMakeCache.txt").is_file():
        pytest.skip("native/ is not configured (python3 build.py build)")
    build = subprocess.run(["cmake", "--build", str(BUILD), "--target", "c_abi_layout"], capture_output=True,
                           text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-4000:] + build.stderr[-4000:]
    executable = next(p for p in BUILD.rglob("c_abi_layout*") if p.is_file() and p.suffix in ("", ".exe"))
    run = subprocess.run([str(executable)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_every_struct_of_the_header_has_a_mirror(c_layout):
    assert sorted(core_library.ABI_STRUCTS) == sorted(c_layout)


@pytest.mark.parametrize("struct", sorted(core_library.ABI_STRUCTS))
def test_ctypes_mirror_has_the_headers_layout(c_layout, struct):
    mirror = core_library.ABI_STRUCTS[struct]
    expected = c_layout[struct]
    ours = {name: [getattr(mirror, name).offset, getattr(mirror, name).size] for name, _ in mirror._fields_}
    assert list(ours) == list(expected["fields"]), f"{struct}: fields (in order) differ from the header's"
    assert ours == expected["fields"], f"{struct}: offsets or sizes differ from the header's"
    assert ctypes.sizeof(mirror) == expected["size"]

