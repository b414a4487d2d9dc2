"""The Silhouette Bake core's C library: finding and loading it for this platform, its function
signatures and ABI structs (ctypes mirrors of native/include/silhouette/silhouette.h), and its error
statuses turned into Python exceptions. addon.core builds the Python API on it."""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from pathlib import Path

import numpy as np

from . import platforms
from .core_arguments import thread_count
from .lights import SbLight

ABI_VERSION = 12  # SB_ABI_VERSION of native/include/silhouette/silhouette.h this binding speaks


class CoreLibraryError(ImportError):
    """The native library could not be found or loaded."""


class Status(ctypes.Structure):
    _fields_ = [("code", ctypes.c_int32), ("message", ctypes.c_char * 1024)]


class SceneInfo(ctypes.Structure):
    _fields_ = [(name, ctypes.c_int64) for name in (
        "input_vertices", "input_faces", "welded_vertices", "faces", "degenerate_faces", "edges",
        "dual_edges", "boundary_edges", "nonmanifold_edges", "miswound_edges", "dual_bvh_nodes",
        "ray_bvh_nodes")] + [("centre", ctypes.c_double * 3), ("scale", ctypes.c_double)]


#: The C ABI's structs and their ctypes mirrors, by C name (tests/test_abi_layout.py checks each
#: layout against native/include/silhouette/silhouette.h).
ABI_STRUCTS = {"sb_status": Status, "sb_scene_info": SceneInfo, "sb_light": SbLight}

# The library, loaded once per process (a ctypes handle: the core itself keeps no global state).
_library = None


def library_candidates() -> list[Path]:
    """Where this platform's library may be: $SILHOUETTE_CORE_LIBRARY, the package's lib/ (the
    extension package of this platform holds it there), a source tree's build folder."""
    name = platforms.library_file(platforms.current())
    candidates = []
    override = os.environ.get("SILHOUETTE_CORE_LIBRARY")
    if override:
        candidates.append(Path(override))
    here = Path(__file__).resolve().parent
    candidates.append(here / "lib" / name)
    candidates.append(here.parent / "build" / "native" / name)
    return candidates


def missing_library_advice() -> str:
    """What to do when no candidate loaded: which platform's build was looked for, and where it
    comes from."""
    this = platforms.current()
    if this not in platforms.PLATFORMS:
        return (f"This is {this} (Python on {sys.platform}); Silhouette Bake is built for "
                f"{', '.join(platforms.PLATFORMS)} only.")
    return (f"This is {this}: the extension package for it is silhouette_bake-<version>-"
            f"{platforms.package_suffix(this)}.zip, with lib/{platforms.library_file(this)} inside. In a "
            "source tree, build it with 'python3 build.py build' from the project root.")


def declare(lib) -> None:
    """argtypes and restype for every function, before the first call."""
    c_double_p = ctypes.POINTER(ctypes.c_double)
    c_int64_p = ctypes.POINTER(ctypes.c_int64)
    c_int32_p = ctypes.POINTER(ctypes.c_int32)
    c_float_p = ctypes.POINTER(ctypes.c_float)
    c_uint8_p = ctypes.POINTER(ctypes.c_uint8)
    status_p = ctypes.POINTER(Status)
    vp = ctypes.c_void_p
    signatures = {
        "sb_version": ([], ctypes.c_char_p),
        "sb_abi_version": ([], ctypes.c_int32),
        "sb_scene_create": ([c_double_p, ctypes.c_int64, c_int64_p, ctypes.c_int64, ctypes.c_int32, status_p], vp),
        "sb_scene_destroy": ([vp], None),
        "sb_scene_get_info": ([vp, ctypes.POINTER(SceneInfo), status_p], ctypes.c_int32),
        "sb_scene_contour_edges": ([vp, c_double_p, c_double_p, ctypes.c_int32, ctypes.c_double, c_int64_p,
                                    c_int32_p, ctypes.c_int64, status_p], ctypes.c_int64),
        "sb_scene_count_ray_crossings": ([vp, c_double_p, c_double_p, ctypes.c_double, c_int32_p, status_p],
                                         ctypes.c_int64),
        "sb_scene_closest_hits": ([vp, vp, ctypes.c_int64, c_double_p, c_double_p, ctypes.c_double, c_int64_p,
                                   c_double_p, c_double_p, status_p], ctypes.c_int64),
        "sb_scene_clear_lifts": ([vp, vp, ctypes.c_int64, c_double_p, c_double_p, c_double_p, status_p],
                                 ctypes.c_int64),
        "sb_pool_create": ([ctypes.c_int32, status_p], vp),
        "sb_pool_destroy": ([vp], None),
        "sb_pool_size": ([vp], ctypes.c_int32),
        "sb_integrator_create": ([vp, ctypes.c_int32, c_float_p, ctypes.c_int32, ctypes.c_int32, ctypes.c_int32,
                                  ctypes.c_double, vp, status_p], vp),
        "sb_integrator_destroy": ([vp], None),
        "sb_integrate": ([vp, vp, ctypes.c_int64, c_double_p, c_double_p, c_double_p, c_double_p, c_int32_p,
                          status_p], ctypes.c_int32),
        "sb_integrator_create_lit": ([vp, ctypes.c_int32, c_float_p, ctypes.c_int32, ctypes.c_int32, ctypes.c_int32,
                                      ctypes.POINTER(SbLight), ctypes.c_int64, c_double_p, ctypes.c_int64,
                                      ctypes.c_int32, ctypes.c_int32, ctypes.c_int32, vp, status_p], vp),
        "sb_integrate_lit": ([vp, vp, ctypes.c_int64, c_double_p, c_double_p, c_double_p, c_double_p, c_double_p,
                              c_int32_p, status_p], ctypes.c_int32),
        "sb_integrate_sh": ([vp, vp, ctypes.c_int64, c_double_p, c_double_p, c_double_p, c_double_p, c_double_p,
                             c_double_p, c_double_p, c_double_p, c_int32_p, status_p], ctypes.c_int32),
        "sb_integrate_exact": ([vp, vp, ctypes.c_int64, c_double_p, c_double_p, c_double_p, c_double_p, c_double_p,
                                c_double_p, c_double_p, c_double_p, c_double_p, c_int32_p, c_int32_p, status_p],
                               ctypes.c_int32),
        "sb_margin_walk": ([c_uint8_p, c_int32_p, ctypes.c_int32, ctypes.c_int32, ctypes.c_int32, c_uint8_p,
                            status_p], ctypes.c_int32),
    }
    for name, (argtypes, restype) in signatures.items():
        function = getattr(lib, name)
        function.argtypes = argtypes
        function.restype = restype


def load_library():
    """Loads the native library once; the error lists every path tried and how to build it."""
    global _library
    if _library is not None:
        return _library
    tried = []
    for path in library_candidates():
        if not path.is_file():
            tried.append(f"{path} (not found)")
            continue
        try:
            lib = ctypes.CDLL(str(path))
            declare(lib)
        except (OSError, AttributeError) as error:
            tried.append(f"{path} ({error})")
            continue
        if lib.sb_abi_version() != ABI_VERSION:
            tried.append(f"{path} (built from other sources: interface version {lib.sb_abi_version()}, "
                         f"this binding needs {ABI_VERSION})")
            continue
        _library = lib
        return lib
    raise CoreLibraryError(
        f"the Silhouette Bake core library is not built for {platforms.current()} (or does not load). "
        "Tried:\n  " + "\n  ".join(tried) + "\n" + missing_library_advice())


def library_version() -> str:
    """Version of the loaded native library."""
    return load_library().sb_version().decode()


def library_path() -> str:
    """The file the native library was loaded from."""
    return load_library()._name


def check(status: Status, what: str) -> None:
    """Raises the exception a failed call's status stands for: ValueError (bad input), MemoryError, or
    RuntimeError, with ``what`` and the core's message."""
    if status.code == 0:
        return
    message = status.message.decode(errors="replace")
    if status.code == 1:
        raise ValueError(f"{what}: {message}")
    if status.code == 2:
        raise MemoryError(f"{what}: {message}")
    raise RuntimeError(f"{what}: {message}")


def ptr(array: np.ndarray, ctype):
    """A ctypes pointer of type ``ctype`` to a contiguous array's first element."""
    return array.ctypes.data_as(ctypes.POINTER(ctype))


@contextlib.contextmanager
def thread_pool(lib, threads):
    """A native thread pool of ``threads`` (None: all cores) for one call, destroyed after it."""
    status = Status()
    pool = lib.sb_pool_create(thread_count(threads), ctypes.byref(status))
    check(status, "threads")
    try:
        yield pool
    finally:
        lib.sb_pool_destroy(pool)
