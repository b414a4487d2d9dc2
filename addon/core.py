"""Python API of the Silhouette Bake core (numpy and ctypes only: importable without bpy).

    from addon.core import Scene
    scene = Scene(vertices, triangles)           # world-space float (N, 3), int (M, 3)
    res = scene.integrate(points, normals, outputs=("ao", "irradiance"), resolution=256,
                          environment=None, max_distance=None, lights=None, threads=None, progress=None)
    hits = scene.closest_hits(origins, directions, max_distance=None)   # closest face along rays
    points, moved = scene.clear_lifts(surface_points, lifted_points)    # lifts kept off other surfaces

Outputs (Q shade points):
    ao                 (Q,)      (1/pi) * integral of V H cos over the sphere, in [0, 1]
    bent_normal        (Q, 3)    unit direction of the integral of V H omega
    irradiance         (Q, 3)    E/pi per RGB channel (Cycles' Diffuse bake, pass_filter {'DIRECT'})
    vector_irradiance  (Q, 3, 3) [channel, xyz] = integral of L V H omega
    sh1                (Q, 3, 4) [channel, (L00, L1-1, L10, L11)] of L V H, real SH in Sloan's order
    transfer           (Q, N^2)  integral of V H Y_lm, bands l = 0 .. N-1 (N = sh_bands), Sloan's order
    transfer_cosine    (Q, N^2)  integral of V H cos Y_lm
    sh                 (Q, 3, N^2) integral of L V H Y_lm per channel (sh_bands=2 is sh1 bit for bit)
    glossy             (Q, 3)    what Cycles' Glossy bake (direct, no colour) writes for a white GGX
                                 Glossy BSDF of ``roughness`` (addon/glossy.py), from the SH of the
                                 bands that roughness needs

Real SH of any band (addon/spherical_harmonics.py): orthonormal, Condon-Shortley phase, world axes;
the core integrates bands 2 and up exactly along each isoline, like bands 0 and 1. transfer,
transfer_cosine and sh of 3 bands or more under a uniform world are exact in u as well (all their
bands: the exact strip rule, native/src/exact_strips.h); the band-1 outputs, and sh of 2 bands,
keep the default strip rule bit for bit, also beside them in one call.

`environment` is None (uniform white), an RGB triple (uniform colour) or an (H, W, 3) float array of
equirectangular radiance: row 0 looks up (+Z), the centre column looks along +X, and the column index
grows with decreasing azimuth atan2(y, x), which is how Blender's Environment Texture reads an image
file (row 0 of the file at the top).

`lights` is None (no lamps) or a sequence of lamps from :mod:`addon.lights` (``Sun``,
``PointLight``, ``SpotLight``, ``AreaLight``, ``EmissivePolygon``, in Blender's settings and Cycles'
units). Lamps are radiance too: irradiance, vector irradiance and SH include them (so E(n) = n . v
still holds), each lamp with soft shadows from its own extent and no noise; AO and bent normals
ignore them. An occluder shadows a lamp only where it lies between the point and the lamp.

Visibility V is binary; H is the hemisphere of the (normalised) normal. `max_distance` bounds it for
AO and bent normal only (Cycles' AO distance): a direction is occluded when a face lies along it
within that distance (None or inf: at any distance). Irradiance, vector irradiance and SH are always
unbounded (Cycles' Diffuse bake is).

Points on the surface (texels and vertex samples lie on their faces): a point within rounding of a
face (32 units of 2^-52 of its and the scene's coordinates, relative to the scene's size) is
integrated from the side of that face its normal points to. Where it lies on two surfaces at once
(a box resting on a floor, a face flush against a wall, coplanar faces) it is fully occluded, as in
Cycles, whose rays meet the other surface at t = 0: every output is 0, the bent normal is the
normal. native/src/surface_point.h states the rule. A point lifted off its face (the shadow
terminator offset) is integrated where ``clear_lifts`` leaves it: short of any face the lift would
pass through, so a point a hair above a floor is never carried through it.

Bad input raises ValueError naming the argument; a progress callback that returns False raises
Cancelled. Results are identical for any thread count.
"""
from __future__ import annotations

import ctypes
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import outputs as registry
from . import sh_layouts, sh_moments
from .core_arguments import cpu_count as _cpu_count
from .core_arguments import distance_argument as _distance
from .core_arguments import environment_argument as _environment
from .core_arguments import float_array as _float_array
from .core_arguments import index_array as _index_array
from .core_arguments import native_light_arrays as _native_lights
from .core_arguments import normalised_outputs as _normalise_outputs
from .core_arguments import resolution_argument as _resolution
from .core_arguments import thread_count as _threads
from .core_library import CoreLibraryError, library_path, library_version
from .core_library import SceneInfo as _SceneInfo
from .core_library import Status as _Status
from .core_library import check as _check
from .core_library import load_library as _load_library
from .core_library import ptr as _ptr
from .core_library import thread_pool as _pool
from .native_pass import SAMPLE_BLOCK, Cancelled, coherent_order
from .native_pass import NativePass as _NativePass
from .outputs import SH_Y00, SH_Y1
from .pass_results import fill_radiance_moments, place_moments, place_outputs

__all__ = ["Scene", "Cancelled", "CoreLibraryError", "OUTPUTS", "library_version", "library_path", "SH_Y00",
           "SH_Y1"]

#: The outputs (``addon/outputs.py``'s registry, which says how each is derived from the moments).
OUTPUTS = registry.names()

_POINT_STATS_FIELDS = 10
_RADIANCE_MOMENTS = 12
_LIGHT_MOMENTS = 12
_STATS_NAMES = ("contour_edges", "nodes_visited", "edges_tested", "crossings", "anchor_attempts", "inconsistent",
                "moved_off_face", "cluster_points", "edges_projected", "sphere_faces")


class _LampSetup(NamedTuple):
    """The lamps of one integration pass, as the C ABI takes them."""

    lamps: object          # ctypes array of lights.SbLight, or None
    vertices: object       # (V, 3) float64 polygon vertices, or None
    count: int
    integrate_world: bool  # False: the world is black and only lamps light the points
    lines: int             # lines per piece of a lamp's region (0: the core's default)


_NO_LAMPS = _LampSetup(None, None, 0, True, 0)


@dataclass
class _Pass:
    """One pass of the core over the points (or over the subset ``rows`` of them)."""

    outputs: tuple[str, ...]
    bound: float            # AO distance (inf: unbounded)
    textured: bool          # the world-frame tables are needed
    lamps: _LampSetup
    sh_bands: int = 2       # SH bands the core integrates (2: the moments alone)
    rows: np.ndarray | None = None  # the points of this pass (None: all)


@dataclass
class _Job:
    """integrate()'s (and estimate()'s) arguments, checked and normalised, and its passes."""

    points: np.ndarray
    unit_normals: np.ndarray
    wanted: tuple[str, ...]
    resolution: int
    threads: int
    kind: str               # "uniform" or "map"
    environment: np.ndarray
    passes: list
    sh_bands: int = 2                       # the order asked for (transfer, transfer_cosine, sh)
    roughness: np.ndarray | None = None     # (Q,) with the glossy output
    glossy_bands: np.ndarray | None = None  # (Q,) each point's glossy bands
    sh_layout: str = "SLOAN"                # how "sh" is stored (addon/sh_layouts.py)
    strip_rule: str = "exact"               # transfer / sh >= 3 under a uniform world (sh_moments.STRIP_RULES)




# --------------------------------------------------------------------------- the scene

class Scene:
    """Occluder geometry (several meshes = one triangle soup), ready for integration."""

    def __init__(self, vertices, triangles, threads: int | None = None):
        """Builds the scene on `threads` threads (None: all cores); the scene is the same on any number."""
        lib = _load_library()
        thread_count = _threads(threads)
        vertices = _float_array(vertices, "vertices", 3)
        if vertices.shape[0] == 0:
            raise ValueError("vertices is empty: the scene needs at least one triangle")
        triangles = _index_array(triangles, "triangles", vertices.shape[0])
        if triangles.shape[0] == 0:
            raise ValueError("triangles is empty: the scene needs at least one triangle")
        status = _Status()
        handle = lib.sb_scene_create(_ptr(vertices, ctypes.c_double), vertices.shape[0],
                                     _ptr(triangles, ctypes.c_int64), triangles.shape[0], thread_count,
                                     ctypes.byref(status))
        _check(status, "Scene")
        self._lib = lib
        self._handle = handle
        info = _SceneInfo()
        status = _Status()
        lib.sb_scene_get_info(handle, ctypes.byref(info), ctypes.byref(status))
        _check(status, "Scene")
        self.info = {name: getattr(info, name) for name, _ in _SceneInfo._fields_[:-2]}
        self.info["centre"] = tuple(info.centre)
        self.info["scale"] = info.scale
        # The bounds of the referenced vertices, without a copy of every corner (a large scene's
        # corners would take more memory than the native scene itself).
        referenced = np.zeros(vertices.shape[0], bool)
        referenced[triangles.ravel()] = True
        used = vertices[referenced]
        self._bounds = (used.min(axis=0), used.max(axis=0))
        #: Timings and work counters of the last integrate() call.
        self.last_integration: dict = {}

    def close(self) -> None:
        """Frees the native scene now (it is also freed when the object is collected)."""
        if getattr(self, "_handle", None):
            self._lib.sb_scene_destroy(self._handle)
            self._handle = None

    def __del__(self):
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _require_open(self):
        if not self._handle:
            raise ValueError("this Scene has been closed")

    # ----------------------------------------------------------------------- queries for tests

    def contour_edges(self, point, normal=None, brute_force: bool = False, max_distance=None):
        """Contour edges seen from `point`: (pairs of input vertex indices (C, 2), depth changes (C,)).
        With `normal`, edges entirely below the tangent plane may be left out; with `max_distance`,
        exactly the edges that come within that distance of the point are kept."""
        self._require_open()
        p = _float_array(np.reshape(point, (1, 3)), "point", 3)[0].copy()
        n = None if normal is None else _float_array(np.reshape(normal, (1, 3)), "normal", 3)[0].copy()
        ball = _distance(max_distance, "max_distance")
        capacity = 256
        while True:
            pairs = np.zeros((capacity, 2), np.int64)
            changes = np.zeros(capacity, np.int32)
            status = _Status()
            total = self._lib.sb_scene_contour_edges(
                self._handle, _ptr(p, ctypes.c_double), None if n is None else _ptr(n, ctypes.c_double),
                int(bool(brute_force)), ball, _ptr(pairs, ctypes.c_int64), _ptr(changes, ctypes.c_int32), capacity,
                ctypes.byref(status))
            _check(status, "contour_edges")
            if total <= capacity:
                return pairs[:total], changes[:total]
            capacity = int(total)

    def count_ray_crossings(self, origin, direction, t_max=None):
        """Faces crossed by the ray origin + t direction, 0 < t <= t_max (None: any t > 0):
        (count, ambiguous)."""
        self._require_open()
        o = _float_array(np.reshape(origin, (1, 3)), "origin", 3)[0].copy()
        d = _float_array(np.reshape(direction, (1, 3)), "direction", 3)[0].copy()
        limit = _distance(t_max, "t_max")
        ambiguous = ctypes.c_int32(0)
        status = _Status()
        count = self._lib.sb_scene_count_ray_crossings(self._handle, _ptr(o, ctypes.c_double),
                                                       _ptr(d, ctypes.c_double), limit, ctypes.byref(ambiguous),
                                                       ctypes.byref(status))
        _check(status, "count_ray_crossings")
        return int(count), bool(ambiguous.value)

    def closest_hits(self, origins, directions, max_distance=None, threads: int | None = None) -> dict:
        """The closest triangle each ray origin + t direction hits, from either side, 0 <= t <=
        ``max_distance`` (None or 0: unbounded), t in world units along the unit direction.

        Returns {"triangle": (R,) int64 input triangle index, -1 where the ray hits nothing,
        "distance": (R,) float64 t (0 for a miss), "barycentric": (R, 3) float64 weights of the
        triangle's corners 0, 1, 2 at the hit (zeros for a miss)}.  Watertight: a ray through an edge
        or vertex that triangles share hits one of them (equal distances go to the lowest index).
        """
        self._require_open()
        origins = _float_array(origins, "origins", 3)
        directions = _float_array(directions, "directions", 3)
        if directions.shape[0] != origins.shape[0]:
            raise ValueError(f"directions has {directions.shape[0]} rows but origins has {origins.shape[0]}")
        zero = np.abs(directions).max(axis=1) == 0 if len(directions) else np.zeros(0, bool)
        if np.any(zero):
            raise ValueError(f"directions contains a zero vector (row {int(np.argmax(zero))})")
        if max_distance is None:
            limit = 0.0
        else:
            try:
                limit = float(max_distance)
            except (TypeError, ValueError):
                raise ValueError(f"max_distance must be None or a number >= 0, got {max_distance!r}") from None
            if not (limit >= 0.0):  # NaN too
                raise ValueError(f"max_distance must be None or a number >= 0, got {max_distance!r}")
        count = origins.shape[0]
        triangles = np.full(count, -1, np.int64)
        distances = np.zeros(count, np.float64)
        barycentric = np.zeros((count, 3), np.float64)
        with _pool(self._lib, threads) as pool:
            status = _Status()
            self._lib.sb_scene_closest_hits(self._handle, pool, count, _ptr(origins, ctypes.c_double),
                                            _ptr(directions, ctypes.c_double), limit, _ptr(triangles, ctypes.c_int64),
                                            _ptr(distances, ctypes.c_double), _ptr(barycentric, ctypes.c_double),
                                            ctypes.byref(status))
            _check(status, "closest_hits")
        return {"triangle": triangles, "distance": distances, "barycentric": barycentric}

    def clear_lifts(self, surface_points, points, threads: int | None = None) -> tuple[np.ndarray, int]:
        """Shade points lifted off their faces (the shadow terminator offset: ``points``, (Q, 3)), kept
        from passing through another surface: each point, unless a face other than those touching
        its ``surface_points`` row (the point on its face it was lifted from) lies between the two;
        then the point halfway to the first such face, or the surface point itself where another
        surface touches it.  Returns ((Q, 3) float64 points to integrate from, how many moved)."""
        self._require_open()
        surface_points = _float_array(surface_points, "surface_points", 3)
        points = _float_array(points, "points", 3)
        if surface_points.shape != points.shape:
            raise ValueError(f"surface_points has {surface_points.shape[0]} rows but points has {points.shape[0]}")
        out = np.empty_like(points)
        with _pool(self._lib, threads) as pool:
            status = _Status()
            moved = self._lib.sb_scene_clear_lifts(self._handle, pool, points.shape[0],
                                                   _ptr(surface_points, ctypes.c_double), _ptr(points, ctypes.c_double),
                                                   _ptr(out, ctypes.c_double), ctypes.byref(status))
            _check(status, "clear_lifts")
        return out, int(moved)

    # ----------------------------------------------------------------------- integration

    def integrate(self, points, normals, outputs=("ao",), resolution: int = 256, environment=None,
                  max_distance=None, threads: int | None = None, progress: Callable[[int, int], bool] | None = None,
                  contour_search: str = "bvh", return_stats: bool = False, lights=None,
                  light_lines: int | None = None, sh_bands: int = 2, roughness=None,
                  glossy_bands: int | None = None, sh_layout: str = "SLOAN", return_moments: bool = False,
                  strip_rule: str = "exact", return_contact: bool = False) -> dict:
        """Integrates the requested outputs at each shade point (see the module docstring).

        `max_distance` (world units; None or inf: unbounded) applies to "ao" and "bent_normal": a
        face farther than that along a direction does not occlude it (0: nothing occludes, as in
        Cycles). The radiance outputs stay
        unbounded, so a call that asks for both kinds with a finite distance makes two passes over
        the points (the bounded one in the tangent frame for AO and bent normal, an unbounded one for
        the rest) and costs about as much as two calls; a distance that holds the whole scene from
        every point is the same as None, and then one pass serves all.

        `contour_search` is "bvh" or "brute_force" (every edge tested; for benchmarks and tests).
        With `return_stats`, the result also has "stats": per-point work counters (dict of arrays)
        of the first pass (the bounded one, when there are two); "moved_off_face" is 0 for a point
        off the surface, 1 for one moved off its face(s), 2 for one where two surfaces meet. The
        search's counters (nodes_visited, edges_tested, cluster_points, edges_projected) follow how
        the call's points were cut into clusters, which depends on the call's size and thread count;
        the outputs and the contour-edge counts do not.  Asking for them costs time: the core then
        counts every contour edge (a second search for each point searched alone).

        With `return_contact`, the result also has "contact": (Q,) int32, each point's
        "moved_off_face" (0, 1, 2 as above) without the counters or their cost.

        `lights`: None or a sequence of lamps of :mod:`addon.lights` (Sun, PointLight, SpotLight,
        AreaLight, EmissivePolygon); their light adds to irradiance, vector irradiance and SH (not
        to AO or bent normals), in the unbounded pass. A lamp's region is integrated on lines of
        its own: `light_lines` per piece of region (None: K / 2 in [16, 256]); its error falls as
        that grows. A black world with lamps skips the world's integral where no AO or bent normal
        needs it (``last_integration["world_integrated"]``).

        `sh_bands` N (2 .. 16): the bands l = 0 .. N-1 of "transfer", "transfer_cosine" and "sh"
        (transfer_cosine integrates one band more). "glossy" takes `roughness` (a number in [0, 1]
        or one per point) and shades each point from the bands its roughness needs
        (``glossy.bands_for``), or `glossy_bands` for all; points of different orders are integrated
        in separate passes, so rough ones cost what irradiance costs (``last_integration["sh_passes"]``
        lists (bands, points) per pass). `sh_layout` stores "sh" in an engine's layout
        (addon/sh_layouts.py: "UNITY", "UNREAL" of order 3, "GODOT" of order 2). `strip_rule`:
        "exact" (transfer, transfer_cosine and sh of 3 bands or more under a uniform world are exact
        in u too; about 13x AO's time on an occluded scene) or "centre" (each strip's centre isoline,
        error O(1/K^2), about AO's time); the band-1 outputs are the same under either.

        With `return_moments`, the result also has "moments": {output: the ``addon.outputs.Moments``
        it was derived from} (outputs of one pass share one record; the lamps' part of the radiance
        moments is also kept apart in it; where glossy's orders split the points into passes, the
        record has no SH moments), for callers that combine passes before deriving
        (``addon/surface_integration.py``).
        """
        job = self._job(points, normals, outputs, resolution, environment, max_distance, threads, contour_search,
                        progress, lights, light_lines, sh_bands, roughness, glossy_bands, sh_layout,
                        strip_rule=strip_rule)
        natives = _NativePasses(self, contour_search == "brute_force")
        try:
            return self._integrate_job(job, natives, progress, return_stats, return_moments, return_contact)
        finally:
            natives.close()

    def session(self, outputs=("ao",), resolution: int = 256, environment=None, max_distance=None,
                threads: int | None = None, lights=None, light_lines: int | None = None,
                points_within=None, sh_bands: int = 2, glossy_bands: int | None = None,
                sh_layout: str = "SLOAN", strip_rule: str = "exact") -> Integration:
        """An integration set up once for many calls: ``session.integrate(points, normals,
        progress=None, return_stats=False, return_moments=False, roughness=None, return_contact=False)``
        returns what
        ``integrate`` returns for those points, bit for bit, but the thread pool, the environment's
        tables and the lamps are made once (a bake streams its tiles through one session; a 1k x 2k
        map's tables take about 0.2 s).  Glossy's per-point `roughness` is given per call; each SH
        order its points need opens its integrator once, on first use.

        The passes are planned once, for every point the session will see, which ``points_within``
        bounds: a box (lo, hi) holding all of them.  A finite `max_distance` that holds the whole
        scene from every point of the box bounds nothing (as integrate() decides from its points);
        otherwise the bounded outputs get their own pass.  Points outside the box raise ValueError.
        Close it (or use ``with``) to free the native side."""
        lo, hi = (np.zeros(3), np.zeros(3)) if points_within is None else points_within
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        arguments = {"outputs": outputs, "resolution": resolution, "environment": environment,
                     "max_distance": max_distance, "threads": threads, "lights": lights,
                     "light_lines": light_lines, "sh_bands": sh_bands, "glossy_bands": glossy_bands,
                     "sh_layout": sh_layout, "strip_rule": strip_rule}
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])],
                           np.float64)
        # Checks the arguments now (a session with bad ones is never made).
        self._job(corners, np.tile([0.0, 0.0, 1.0], (8, 1)), outputs, resolution, environment, max_distance, threads,
                  "bvh", None, lights, light_lines, sh_bands, np.full(8, 0.5) if "glossy" in outputs else None,
                  glossy_bands, sh_layout, strip_rule=strip_rule)
        return Integration(self, arguments, lo, hi, corners, _NativePasses(self, False))

    def _integrate_job(self, job, natives, progress, return_stats: bool, return_moments: bool = False,
                       return_contact: bool = False) -> dict:
        """Integrates ``job``'s points through its passes' open native integrators (``natives``, a
        _NativePasses that opens each on first use and may be kept for later jobs)."""
        points, unit_normals, wanted, passes = job.points, job.unit_normals, job.wanted, job.passes
        K, kind, env = job.resolution, job.kind, job.environment
        count = points.shape[0]
        result, paths, moments = {}, [], {}
        opened = {id(native): native for native in (natives.of(job, one) for one in passes)}
        setup = sum(native.setup_seconds for native in opened.values())
        started = time.perf_counter()
        world_integrated = True
        offsets = np.cumsum([0] + [count if one.rows is None else len(one.rows) for one in passes])
        for index, one in enumerate(passes):
            pass_outputs, pass_bound, textured, lamps = one.outputs, one.bound, one.textured, one.lamps
            rows = one.rows
            pass_points = points if rows is None else points[rows]
            pass_normals = unit_normals if rows is None else unit_normals[rows]
            size = len(pass_points)
            geometry = np.zeros((size, 4), np.float64)
            radiance = np.zeros((size, _RADIANCE_MOMENTS), np.float64) if textured else None
            lamp_moments = np.zeros((size, _LIGHT_MOMENTS), np.float64) if lamps.count else None
            sh = sh_moments.allocate(size, one.sh_bands, pass_outputs, textured, bool(lamps.count),
                                     pass_bound < math.inf, job.strip_rule)
            # The first pass's counters and contact flags (with glossy's orders, the first pass split
            # over the points).
            first = (one.outputs, one.bound) == (passes[0].outputs, passes[0].bound)
            stats = np.zeros((size, _POINT_STATS_FIELDS), np.int32) if first and return_stats else None
            contact = np.zeros(size, np.int32) if first and return_contact else None
            natives.of(job, one).run(pass_points, pass_normals, geometry, radiance, stats,
                                     _pass_progress(progress, int(offsets[index]), int(offsets[-1])), lamp_moments,
                                     sh, contact)
            pass_moments = self._moments(pass_outputs, pass_normals, geometry, radiance,
                                         env if kind == "uniform" else None, lamp_moments, sh, job, rows)
            derived = {name: registry.REGISTRY[name].derive(pass_moments) for name in pass_outputs}
            place_outputs(result, derived, rows, count)
            if return_moments:
                place_moments(moments, pass_outputs, pass_moments, rows, count)
            path = "world-frame tables" if textured else "tangent-frame closed form"
            within = f" within {pass_bound:g} ({', '.join(pass_outputs)})" if pass_bound < math.inf else ""
            if lamps.count:
                lit = f"{lamps.count} lamp{'s' if lamps.count > 1 else ''}"
                path = path + within + " + " + lit if lamps.integrate_world else lit
                within = ""
                world_integrated = lamps.integrate_world
            if one.sh_bands > 2:
                within += f", SH bands 0-{one.sh_bands - 1}" + (f" ({size} points)" if rows is not None else "")
            paths.append(path + within)
            if stats is not None:
                counters = {name: stats[:, i].copy() for i, name in enumerate(_STATS_NAMES)}
                if rows is None:
                    result["stats"] = counters
                else:
                    place_outputs(result.setdefault("stats", {}), counters, rows, count)
            if contact is not None:
                place_outputs(result, {"contact": contact}, rows, count)
        elapsed = time.perf_counter() - started
        result = {name: result[name] for name in wanted} | {name: result[name] for name in ("stats", "contact")
                                                            if name in result}
        if return_moments:
            result["moments"] = {name: moments[name] for name in wanted}
        bound = passes[0].bound
        self.last_integration = {
            "points": count, "resolution": K, "path": "; ".join(paths), "seconds": elapsed + setup,
            "setup_seconds": setup, "outputs": wanted, "max_distance": bound if bound < math.inf else None,
            "passes": len(passes), "lights": max(one.lamps.count for one in passes),
            "world_integrated": world_integrated,
            "sh_passes": [(one.sh_bands, count if one.rows is None else len(one.rows)) for one in passes],
        }
        return result

    def estimate(self, points, normals, outputs=("ao",), resolution: int = 256, environment=None,
                 max_distance=None, threads: int | None = None, fraction: float = 0.03, lights=None,
                 light_lines: int | None = None, sh_bands: int = 2, roughness=None,
                 glossy_bands: int | None = None, sh_layout: str = "SLOAN", strip_rule: str = "exact") -> dict:
        """How long integrate() with these arguments will take, from timing a sample of the points.

        The core's cost follows what each point sees (its contour edges) and how densely points
        lie (neighbours share work), so the sample is runs of neighbouring points (blocks of
        SAMPLE_BLOCK along the Morton curve integrate() visits) spread evenly over the whole set:
        about `fraction` of the points, at least 4 blocks per thread. It is integrated like the
        bake (every pass of it), on the same threads and under the same load. Returns {"seconds":
        estimated integrate() time, "setup_seconds": the part that does not grow with the points
        (tables), "sample_points", "sample_seconds"}. Raises ValueError for bad input, as
        integrate() does. `lights`, `light_lines`, `sh_bands`, `roughness`, `glossy_bands` and `strip_rule` as
        for integrate(): the sample integrates the lamps and the SH bands too.
        """
        job = self._job(points, normals, outputs, resolution, environment, max_distance, threads, "bvh", None,
                        lights, light_lines, sh_bands, roughness, glossy_bands, sh_layout, strip_rule=strip_rule)
        points, unit_normals, passes, thread_count = job.points, job.unit_normals, job.passes, job.threads
        count = points.shape[0]
        if count == 0:
            return {"seconds": 0.0, "setup_seconds": 0.0, "sample_points": 0, "sample_seconds": 0.0}
        order = coherent_order(points)
        blocks = -(-count // SAMPLE_BLOCK)
        workers = thread_count or _cpu_count()
        wanted_blocks = min(blocks, max(4 * workers, int(math.ceil(fraction * blocks))))
        chosen = np.unique(np.linspace(0, blocks - 1, wanted_blocks).round().astype(np.int64))
        sample = np.concatenate([order[b * SAMPLE_BLOCK:(b + 1) * SAMPLE_BLOCK] for b in chosen])
        setup = sample_seconds = predicted = 0.0
        for one in passes:
            textured, lamps = one.textured, one.lamps
            # A pass over part of the points: its share of the sample, scaled back up to its points.
            mine = sample if one.rows is None else np.intersect1d(sample, one.rows)
            if len(mine) == 0:
                continue
            scale = (count if one.rows is None else len(one.rows)) / len(mine)
            geometry = np.zeros((len(mine), 4), np.float64)
            radiance = np.zeros((len(mine), _RADIANCE_MOMENTS), np.float64) if textured else None
            lamp_moments = np.zeros((len(mine), _LIGHT_MOMENTS), np.float64) if lamps.count else None
            sh = sh_moments.allocate(len(mine), one.sh_bands, one.outputs, textured, bool(lamps.count),
                                     one.bound < math.inf, job.strip_rule)
            native = self._open_pass(job, one, False)
            try:
                started = time.perf_counter()
                native.run(points[mine], unit_normals[mine], geometry, radiance, None, None, lamp_moments, sh)
                seconds = time.perf_counter() - started
            finally:
                native.close()
            setup += native.setup_seconds
            sample_seconds += seconds
            predicted += seconds * scale
        return {"seconds": setup + predicted, "setup_seconds": setup,
                "sample_points": int(len(sample)), "sample_seconds": sample_seconds}

    def _job(self, points, normals, outputs, resolution, environment, max_distance, threads, contour_search,
             progress, lights=None, light_lines=None, sh_bands=2, roughness=None, glossy_bands=None,
             sh_layout="SLOAN", plan_points=None, strip_rule="exact"):
        """Checks and normalises integrate()'s arguments, and plans its passes (a _Job) for
        `plan_points` (default: the points; a session plans for the corners of its box)."""
        self._require_open()
        points = _float_array(points, "points", 3)
        normals = _float_array(normals, "normals", 3)
        if normals.shape[0] != points.shape[0]:
            raise ValueError(f"normals has {normals.shape[0]} rows but points has {points.shape[0]}")
        # Any finite non-zero length normalises, 1e-300 and 1e300 alike.
        largest = np.abs(normals).max(axis=1) if len(normals) else np.zeros(0)
        if np.any(largest == 0):
            raise ValueError(f"normals contains a zero vector (row {int(np.argmax(largest == 0))})")
        # Rescale only where the squares would under- or overflow, so ordinary normals keep the
        # plain n / |n| (whose rounding the core's frames are built from).
        extreme = (largest < 1e-150) | (largest > 1e150)
        scaled = np.where(extreme[:, None], normals / np.where(extreme, largest, 1.0)[:, None], normals)
        unit_normals = scaled / np.linalg.norm(scaled, axis=1, keepdims=True)
        wanted = _normalise_outputs(outputs)
        K = _resolution(resolution)
        thread_count = _threads(threads)
        if contour_search not in ("bvh", "brute_force"):
            raise ValueError(f"contour_search must be 'bvh' or 'brute_force', got {contour_search!r}")
        if progress is not None and not callable(progress):
            raise ValueError("progress must be callable (done, total) -> bool, or None")
        kind, env = _environment(environment)
        bound = _distance(max_distance, "max_distance", allow_zero=True)
        if light_lines is not None and (isinstance(light_lines, bool) or not isinstance(light_lines, (int, np.integer))
                                        or not 4 <= int(light_lines) <= 1024):
            raise ValueError(f"light_lines must be None or an integer in [4, 1024], got {light_lines!r}")
        count = points.shape[0]

        # Plan the passes: the bounded outputs in the tangent frame within `bound`, the others (and
        # all of them when nothing is bounded) as before: the textured (world-frame) path only when
        # a radiance output needs the map.
        bounded_outputs = tuple(o for o in wanted if registry.bounded([o]))
        planned_for = points if plan_points is None else plan_points
        if bound < math.inf and bounded_outputs and len(planned_for) and \
                np.all(self._farthest_corner(planned_for) * (1 + 1e-12) <= bound):
            bound = math.inf  # the ball holds the whole scene from every point: it bounds nothing
        if bound < math.inf and bounded_outputs:
            passes = [(bounded_outputs, bound)]
            rest = tuple(o for o in wanted if not registry.bounded([o]))
            if rest:
                passes.append((rest, math.inf))
        else:
            passes = [(wanted, math.inf)]
        # Lamps light the radiance outputs (AO and bent normals ignore them), in their unbounded pass;
        # that pass skips the world's integral when the world is black and it has no AO or bent normal.
        radiance_wanted = registry.radiance(wanted)
        lamps, lamp_vertices, lamp_count = _native_lights(lights) if radiance_wanted else (None, None, 0)
        black = kind == "uniform" and not np.any(env > 0)
        planned = []
        for o, b in passes:
            lamp_setup = _NO_LAMPS
            if lamp_count and registry.radiance(o):
                integrate_world = not (black and not registry.bounded(o))
                lamp_setup = _LampSetup(lamps, lamp_vertices, lamp_count, integrate_world, int(light_lines or 0))
            planned.append(_Pass(o, b, kind == "map" and registry.radiance(o), lamp_setup))
        bands = sh_moments.check_bands(sh_bands)
        if "transfer_cosine" in wanted and bands >= sh_moments.MAX_BANDS:
            raise ValueError(f"transfer_cosine integrates one band more than sh_bands: at most "
                             f"{sh_moments.MAX_BANDS - 1}, got {bands}")
        job = _Job(points, unit_normals, wanted, K, thread_count, kind, env, [], bands,
                   strip_rule=sh_moments.check_strip_rule(strip_rule))
        if "sh" in wanted:
            job.sh_layout = sh_layouts.check(sh_layout, bands)
        if "glossy" in wanted:
            job.roughness = sh_moments.check_roughness(roughness, count)
            if glossy_bands is not None:
                glossy_bands = sh_moments.check_bands(glossy_bands, "glossy_bands")
            job.glossy_bands = sh_moments.glossy_orders(job.roughness, glossy_bands)
        for one in planned:
            floor = sh_moments.pass_bands(one.outputs, bands)
            if "glossy" not in one.outputs:
                one.sh_bands = floor
                job.passes.append(one)
                continue
            groups = sh_moments.glossy_groups(job.glossy_bands, floor) or [(floor, np.zeros(0, np.int64))]
            for group_bands, rows in groups:
                job.passes.append(_Pass(one.outputs, one.bound, one.textured, one.lamps, group_bands,
                                        None if len(groups) == 1 else rows))
        return job

    def _farthest_corner(self, points) -> np.ndarray:
        """(Q,) distance from each point to the farthest corner of the occluders' bounding box."""
        lo, hi = self._bounds
        reach = np.maximum(np.abs(points - lo), np.abs(hi - points))
        return np.sqrt(np.einsum("qk,qk->q", reach, reach))

    def _open_pass(self, job, one, brute_force: bool) -> _NativePass:
        """The native pool and integrator of one pass of ``job`` (the environment's tables, the lamps,
        its SH bands)."""
        return _NativePass(self._lib, self._handle, job.resolution, job.environment if one.textured else None,
                           one.bound, job.threads, brute_force, one.lamps, one.sh_bands)

    @staticmethod
    def _moments(wanted, n, geometry, radiance, colour, lamps=None, sh=None, job=None, rows=None) -> registry.Moments:
        """The moments of one pass (integral of V H, of V H omega; and per channel with L, from the
        world and from the lamps; the SH bands beyond 1), from which the registry derives every output."""
        moments = registry.Moments(normal=n, solid_angle=geometry[:, 0], first_moment=geometry[:, 1:4])
        if registry.radiance(wanted):
            fill_radiance_moments(moments, radiance, colour, lamps)
        if job is not None:
            moments.sh_bands, moments.sh_layout = job.sh_bands, job.sh_layout
            moments.sh_visibility = sh_moments.visibility(moments, sh)
            if registry.radiance(wanted):
                moments.sh_radiance = sh_moments.radiance(moments, sh, colour)
            if job.roughness is not None:
                moments.roughness = job.roughness if rows is None else job.roughness[rows]
                moments.glossy_bands = job.glossy_bands if rows is None else job.glossy_bands[rows]
        return moments


class _NativePasses:
    """The open native integrators of a job's passes, by (outputs, bound, SH bands): glossy's orders
    open one each; a session keeps them for all its calls."""

    def __init__(self, scene: Scene, brute_force: bool):
        self.scene, self.brute_force = scene, brute_force
        self.natives: dict = {}

    def of(self, job, one) -> _NativePass:
        key = (one.outputs, one.bound, one.sh_bands)
        native = self.natives.get(key)
        if native is None:
            native = self.natives[key] = self.scene._open_pass(job, one, self.brute_force)
        return native

    def close(self) -> None:
        for native in self.natives.values():
            native.close()
        self.natives = {}


class Integration:
    """An integration set up once and run over many sets of points (``Scene.session``)."""

    def __init__(self, scene: Scene, arguments: dict, lo: np.ndarray, hi: np.ndarray, corners: np.ndarray,
                 natives: _NativePasses):
        self.scene, self.arguments, self.lo, self.hi, self.corners = scene, arguments, lo, hi, corners
        self.natives: _NativePasses | None = natives
        #: Timings and work counters of the last integrate() call (as Scene.last_integration).
        self.last_integration: dict = {}

    def integrate(self, points, normals, progress: Callable[[int, int], bool] | None = None,
                  return_stats: bool = False, return_moments: bool = False, roughness=None,
                  return_contact: bool = False) -> dict:
        """What ``Scene.integrate`` with the session's arguments returns for these points."""
        if self.natives is None:
            raise ValueError("this Integration has been closed")
        points = _float_array(points, "points", 3)
        if len(points) and (np.any(points < self.lo) or np.any(points > self.hi)):
            raise ValueError("points lie outside the session's points_within box")
        a = self.arguments
        job = self.scene._job(points, normals, a["outputs"], a["resolution"], a["environment"], a["max_distance"],
                              a["threads"], "bvh", progress, a["lights"], a["light_lines"], a["sh_bands"], roughness,
                              a["glossy_bands"], a["sh_layout"], plan_points=self.corners,
                              strip_rule=a["strip_rule"])
        result = self.scene._integrate_job(job, self.natives, progress, return_stats, return_moments,
                                           return_contact)
        self.last_integration = self.scene.last_integration
        return result

    def close(self) -> None:
        if self.natives is not None:
            self.natives.close()
            self.natives = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()


def _pass_progress(progress, offset: int, total: int):
    """The progress callback of one pass among several: (done, total) over all of them."""
    if progress is None:
        return None
    return lambda done, _count: progress(offset + done, total)
