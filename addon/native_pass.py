"""One pass of the core over sets of points: its native thread pool and integrator, made once, and
the run that feeds it chunks of neighbours along a Morton curve, reports progress and takes a
cancellation between chunks."""
from __future__ import annotations

import ctypes
import math
import time

import numpy as np

from .core_arguments import cpu_count
from .core_library import Status, check, ptr

SAMPLE_BLOCK = 256  # points per run of neighbours the core shares work among (and Scene.estimate samples)


class Cancelled(RuntimeError):
    """The progress callback asked to stop; no result was produced."""


class NativePass:
    """One pass's native thread pool and integrator, made once and run over any number of point sets."""

    def __init__(self, lib, scene_handle, K, env_map, max_distance, thread_count, brute_force, lamp_setup,
                 sh_bands: int = 2):
        self.lib, self.thread_count = lib, thread_count
        # The lamps' ctypes arrays stay alive as long as the integrator made from them.
        self.lamp_setup = lamp_setup
        status = Status()
        self.pool = lib.sb_pool_create(thread_count, ctypes.byref(status))
        check(status, "threads")
        self.integrator = None
        try:
            status = Status()
            started = time.perf_counter()
            env_args = ((ptr(env_map, ctypes.c_float), env_map.shape[0], env_map.shape[1]) if env_map is not None
                        else (None, 0, 0))
            if lamp_setup.count or sh_bands > 2:
                # Lamps and the SH bands beyond 1 light the radiance outputs, in an unbounded pass (see _job).
                assert max_distance == math.inf
                vertices = lamp_setup.vertices
                self.integrator = lib.sb_integrator_create_lit(
                    scene_handle, K, *env_args, int(brute_force), lamp_setup.lamps, lamp_setup.count,
                    ptr(vertices, ctypes.c_double) if vertices is not None and len(vertices) else None,
                    0 if vertices is None else len(vertices), int(lamp_setup.integrate_world), lamp_setup.lines,
                    sh_bands, self.pool, ctypes.byref(status))
                check(status, "lights")
            else:
                self.integrator = lib.sb_integrator_create(scene_handle, K, *env_args, int(brute_force), max_distance,
                                                           self.pool, ctypes.byref(status))
            check(status, "integrate")
            #: Seconds spent setting up (tables).
            self.setup_seconds = time.perf_counter() - started
        except BaseException:
            self.close()
            raise

    def run(self, points, normals, geometry, radiance, stats, progress, lamp_moments=None, sh=None,
            contact=None) -> None:
        """Integrates the points into the output arrays (their moments, counters; `sh`, a
        sh_moments.ShArrays or None, the SH bands beyond 1; `contact`, (Q,) int32 or None, the
        points' contact flags, which cost nothing more, unlike the counters)."""
        lib = self.lib
        count = points.shape[0]
        # Visit the points along a Morton curve, so each chunk holds neighbours: the core
        # shares one contour search among nearby points (results do not depend on the order).
        order = coherent_order(points)
        points, normals = points[order], normals[order]
        out_geometry = np.empty_like(geometry)
        out_radiance = None if radiance is None else np.empty_like(radiance)
        out_stats = None if stats is None else np.empty_like(stats)
        out_contact = None if contact is None else np.empty_like(contact)
        out_lamps = None if lamp_moments is None else np.empty_like(lamp_moments)
        out_sh = [None if a is None else np.empty_like(a) for a in
                  ((sh.geometry, sh.radiance, sh.lights, sh.exact) if sh is not None else (None,) * 4)]
        done = 0
        # Each call gets runs of neighbours enough for four per thread (the core shares work
        # among up to SAMPLE_BLOCK neighbours); beyond that, chunks grow or shrink to report
        # progress (and take a cancellation) about every target_seconds.
        smallest = 4 * SAMPLE_BLOCK * (self.thread_count or cpu_count())
        chunk = smallest
        target_seconds = 0.15
        if progress is not None and cancelled(progress(0, count)):
            raise Cancelled("cancelled before the first point")
        while done < count:
            end = min(count, done + chunk)
            t0 = time.perf_counter()
            status = Status()
            arguments = (self.integrator, self.pool, end - done,
                         ptr(points[done:end], ctypes.c_double), ptr(normals[done:end], ctypes.c_double),
                         ptr(out_geometry[done:end], ctypes.c_double),
                         None if out_radiance is None else ptr(out_radiance[done:end], ctypes.c_double))
            tail = (None if out_contact is None else ptr(out_contact[done:end], ctypes.c_int32),
                    None if out_stats is None else ptr(out_stats[done:end], ctypes.c_int32), ctypes.byref(status))
            lamps_out = None if out_lamps is None else ptr(out_lamps[done:end], ctypes.c_double)
            sh_out = [None if a is None else ptr(a[done:end], ctypes.c_double) for a in out_sh]
            lib.sb_integrate_exact(*arguments, lamps_out, *sh_out, *tail)
            check(status, "integrate")
            seconds = time.perf_counter() - t0
            done = end
            # Chunks only change how often we report; results do not depend on them.
            chunk = int(np.clip(chunk * target_seconds / max(seconds, 1e-6), smallest, 1 << 20))
            if progress is not None and cancelled(progress(done, count)):
                raise Cancelled(f"cancelled after {done} of {count} points")
        geometry[order] = out_geometry
        if radiance is not None:
            radiance[order] = out_radiance
        if stats is not None:
            stats[order] = out_stats
        if contact is not None:
            contact[order] = out_contact
        if lamp_moments is not None:
            lamp_moments[order] = out_lamps
        if sh is not None:
            for whole, part in zip((sh.geometry, sh.radiance, sh.lights, sh.exact), out_sh, strict=True):
                if whole is not None:
                    whole[order] = part

    def close(self) -> None:
        if self.integrator:
            self.lib.sb_integrator_destroy(self.integrator)
            self.integrator = None
        if self.pool:
            self.lib.sb_pool_destroy(self.pool)
            self.pool = None


def _spread_bits(cells: np.ndarray) -> np.ndarray:
    """Spreads the low 10 bits of each value so that bit i moves to bit 3 i."""
    x = cells.astype(np.uint64) & np.uint64(0x3FF)
    for shift, mask in ((16, 0x30000FF), (8, 0x300F00F), (4, 0x30C30C3), (2, 0x9249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def coherent_order(points: np.ndarray) -> np.ndarray:
    """A permutation that visits the points along a Morton curve through their bounding box."""
    if len(points) < 2:
        return np.arange(len(points))
    lo = points.min(axis=0)
    span = float((points.max(axis=0) - lo).max())
    if not span > 0:
        return np.arange(len(points))
    cells = np.clip(((points - lo) * (1023.0 / span)).astype(np.int64), 0, 1023)
    key = (_spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << np.uint64(1))
           | (_spread_bits(cells[:, 2]) << np.uint64(2)))
    return np.argsort(key, kind="stable")


def cancelled(answer) -> bool:
    """A callback cancels by returning False (None, e.g. a callback without return, continues)."""
    return answer is not None and not answer
