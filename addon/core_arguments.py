"""Checks and normalisation of the core API's arguments: each bad value raises ValueError naming
the argument and what it must be."""
from __future__ import annotations

import math
import os

import numpy as np

from . import outputs as registry
from .lights import SbLight, native_lights

MAX_RESOLUTION = 8192


def float_array(value, name: str, columns: int) -> np.ndarray:
    if np.iscomplexobj(value):
        raise ValueError(f"{name} must be real numbers, got complex values")
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric array of shape (N, {columns}): {error}") from None
    if array.ndim != 2 or array.shape[1] != columns:
        raise ValueError(f"{name} must have shape (N, {columns}), got {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = int(np.argwhere(~np.isfinite(array))[0][0])
        raise ValueError(f"{name} contains NaN or Inf (row {bad})")
    return np.ascontiguousarray(array)


def index_array(value, name: str, vertex_count: int) -> np.ndarray:
    array = np.asarray(value)
    if array.ndim != 2 or array.shape[1] != 3:
        raise ValueError(f"{name} must have shape (M, 3), got {array.shape}")
    if array.size and not np.issubdtype(array.dtype, np.integer):
        if not (np.issubdtype(array.dtype, np.floating) and np.all(np.isfinite(array))
                and np.all(array == np.round(array))):
            raise ValueError(f"{name} must hold integer vertex indices, got dtype {array.dtype}")
    if array.size and array.dtype.kind == "u" and int(array.max()) >= vertex_count:
        raise ValueError(f"{name} holds index {int(array.max())}, outside [0, {vertex_count}) of the vertices")
    array = np.ascontiguousarray(array, dtype=np.int64)
    if array.size:
        low, high = int(array.min()), int(array.max())
        if low < 0 or high >= vertex_count:
            bad = low if low < 0 else high
            raise ValueError(f"{name} holds index {bad}, outside [0, {vertex_count}) of the vertices")
    return array


def normalised_outputs(outputs) -> tuple[str, ...]:
    known = registry.names()
    if isinstance(outputs, str):
        outputs = (outputs,)
    try:
        names = tuple(outputs)
    except TypeError:
        raise ValueError(f"outputs must be a name or a sequence of names from {known}") from None
    if not names:
        raise ValueError(f"outputs is empty: ask for at least one of {known}")
    for name in names:
        if name not in known:
            raise ValueError(f"outputs: unknown output {name!r}; choose from {known}")
    return tuple(dict.fromkeys(names))  # keep order, drop repeats


def environment_argument(environment):
    """Returns (kind, value): ('uniform', rgb (3,)) or ('map', float32 (H, W, 3))."""
    if environment is None:
        return "uniform", np.ones(3)
    array = np.asarray(environment, dtype=np.float64) if not isinstance(environment, np.ndarray) else environment
    if array.ndim == 1 or array.ndim == 0:
        array = np.asarray(array, dtype=np.float64).reshape(-1)
        if array.shape != (3,):
            raise ValueError(f"environment must be None, an RGB triple or an (H, W, 3) array, got shape {array.shape}")
        if not np.all(np.isfinite(array)) or np.any(array < 0):
            raise ValueError(f"environment colour must be finite and non-negative, got {array.tolist()}")
        return "uniform", array
    if array.ndim != 3 or array.shape[2] != 3 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"environment must be None, an RGB triple or an (H, W, 3) array, got shape {array.shape}")
    pixels = np.ascontiguousarray(array, dtype=np.float32)
    if not np.all(np.isfinite(pixels)):
        raise ValueError("environment contains NaN or Inf")
    if np.any(pixels < 0):
        raise ValueError("environment contains negative radiance")
    return "map", pixels


def native_light_arrays(lights):
    """(ctypes array of sb_light or None, float64 (V, 3) polygon vertices, count) for ``lights``."""
    converted = native_lights(lights)
    if not converted:
        return None, np.zeros((0, 3)), 0
    array = (SbLight * len(converted))()
    vertices = []
    first = 0
    for slot, light in zip(array, converted):
        slot.fill(light, first)
        if len(light.vertices):
            vertices.append(np.asarray(light.vertices, np.float64))
            first += len(light.vertices)
    vertex_array = np.ascontiguousarray(np.vstack(vertices)) if vertices else np.zeros((0, 3))
    return array, vertex_array, len(converted)


def resolution_argument(resolution) -> int:
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
        raise ValueError(f"resolution must be an integer, got {resolution!r}")
    if not 2 <= int(resolution) <= MAX_RESOLUTION:
        raise ValueError(f"resolution must be in [2, {MAX_RESOLUTION}], got {resolution}")
    return int(resolution)


def cpu_count() -> int:
    """Threads the core starts for threads=None (one per core it may run on)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def distance_argument(value, name: str, allow_zero: bool = False) -> float:
    """A maximum distance: None or inf = unbounded (returned as inf), else a finite number > 0 (or
    0 with allow_zero, returned as the smallest positive double: nothing is within reach)."""
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be None or a number > 0, got {value!r}")
    value = float(value)
    if value == 0.0 and allow_zero:
        return 5e-324
    if math.isnan(value) or value <= 0.0:
        raise ValueError(f"{name} must be None or a number > 0 (inf: unbounded), got {value!r}")
    return value


def thread_count(threads) -> int:
    if threads is None:
        return 0
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= int(threads) <= 1024:
        raise ValueError(f"threads must be None or an integer in [1, 1024], got {threads!r}")
    return int(threads)
