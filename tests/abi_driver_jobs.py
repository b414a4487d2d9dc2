"""Jobs for native/tests/abi_driver.cpp, the C-ABI client that tests/test_platform_builds.py runs on
Linux and, built for Windows, under wine: the closed-form and hard cases of the Python suite (open
sky, a sphere over a plane, enclosures, Howell's rectangle, a wall through the point, contact, huge
and tiny scales, bounded distance, a textured world, lamps, closest hits, bad input), each with
what it must give, computed independently (tests/reference.py, hard_reference.py,
lamp_reference.py).

A job is a dict of named arrays (the file format is in abi_driver.cpp's header); ``write_jobs``
and ``read_results`` speak it.  The results are the core's raw moments (per point: the integral
of V H and of V H omega; the world's radiance moments; the lamps' moments), which is what every
output of addon.core is derived from.
"""
from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from addon.lights import AreaLight, PointLight, native_lights
from tests import hard_reference as hr
from tests import lamp_reference as lr
from tests import reference as ref

JOBS_MAGIC, RESULTS_MAGIC = b"SBJOBS01", b"SBRSLT01"
_TYPES = {"d": np.float64, "f": np.float32, "q": np.int64, "i": np.int32, "s": np.uint8}


@dataclass
class Case:
    """One driver job and what its results must be."""

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    resolution: int = 64
    threads: int = 2
    max_distance: float = math.inf
    environment: np.ndarray | None = None     # (H, W, 3) float32 map, or None (uniform white)
    lights: list = field(default_factory=list)
    origins: np.ndarray | None = None         # closest_hits instead of integrate
    directions: np.ndarray | None = None
    expected_ao: np.ndarray | None = None     # AO = n . (integral of V H omega) / pi
    expected_irradiance: np.ndarray | None = None  # E / pi of channel 0, world and lamps together
    expected_radiance_solid_angle: np.ndarray | None = None  # the map's channel-0 moment of L V H
    expected_hit_distance: np.ndarray | None = None
    expected_contact: np.ndarray | None = None  # per point 0 free, 1 on a face, 2 where two surfaces meet
    expected_scene_error: str | None = None   # a word the scene's error message must hold
    tolerance: float = 1e-12

    def job(self) -> dict:
        arrays = {"name": self.name.encode(), "vertices": np.asarray(self.vertices, np.float64),
                  "triangles": np.asarray(self.triangles, np.int64), "threads": np.int32(self.threads)}
        if self.origins is not None:
            return arrays | {"operation": b"closest_hits", "origins": np.asarray(self.origins, np.float64),
                             "directions": np.asarray(self.directions, np.float64),
                             "max_distance": np.float64(0.0)}
        arrays |= {"operation": b"integrate", "points": np.asarray(self.points, np.float64),
                   "normals": unit_rows(self.normals), "resolution": np.int32(self.resolution),
                   "max_distance": np.float64(self.max_distance)}
        if self.environment is not None:
            arrays |= {"environment": np.ascontiguousarray(self.environment, np.float32),
                       "environment_shape": np.array(self.environment.shape[:2], np.int32)}
        if self.lights:
            arrays |= {"lit": np.int32(1)} | lamp_arrays(self.lights)
        return arrays


def unit_rows(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def lamp_arrays(lights) -> dict:
    """One array per field of addon.lights.NativeLight (the driver fills sb_light from them)."""
    lamps = native_lights(lights)
    arrays = {}
    for spec in dataclasses.fields(lamps[0]):
        values = [getattr(lamp, spec.name) for lamp in lamps]
        if spec.name == "vertices":
            arrays["light.vertex_count"] = np.array([len(v) for v in values], np.int64)
            arrays["light.vertices"] = np.concatenate([np.asarray(v, np.float64).reshape(-1, 3) for v in values])
        elif spec.name in ("kind", "flags"):
            arrays[f"light.{spec.name}"] = np.array(values, np.int32)
        else:
            arrays[f"light.{spec.name}"] = np.concatenate([np.asarray(v, np.float64).reshape(-1) for v in values])
    return arrays


# --------------------------------------------------------------------------- the file format

def _write_arrays(handle, arrays: dict) -> None:
    handle.write(struct.pack("<q", len(arrays)))
    for name, value in arrays.items():
        if isinstance(value, bytes):
            kind, data, count = "s", value, len(value)
        else:
            value = np.ascontiguousarray(value)
            kind = {np.dtype(t): k for k, t in _TYPES.items()}[value.dtype]
            data, count = value.tobytes(), value.size
        encoded = name.encode()
        handle.write(struct.pack("<I", len(encoded)) + encoded + kind.encode() + struct.pack("<q", count) + data)


def write_jobs(path: Path, cases: list[Case]) -> None:
    with open(path, "wb") as handle:
        handle.write(JOBS_MAGIC + struct.pack("<q", len(cases)))
        for case in cases:
            _write_arrays(handle, case.job())


def read_results(path: Path) -> list[dict]:
    """The driver's results: per job a dict of numpy arrays (strings for names and messages)."""
    data = Path(path).read_bytes()
    if data[:8] != RESULTS_MAGIC:
        raise ValueError(f"{path} is not a results file")
    (count,), offset = struct.unpack_from("<q", data, 8), 16
    results = []
    for _ in range(count):
        (arrays,) = struct.unpack_from("<q", data, offset)
        offset += 8
        record = {}
        for _ in range(arrays):
            (length,) = struct.unpack_from("<I", data, offset)
            name = data[offset + 4:offset + 4 + length].decode()
            kind = chr(data[offset + 4 + length])
            (elements,) = struct.unpack_from("<q", data, offset + 5 + length)
            offset += 13 + length
            dtype = np.dtype(_TYPES[kind])
            raw = data[offset:offset + elements * dtype.itemsize]
            offset += elements * dtype.itemsize
            record[name] = raw.decode(errors="replace") if kind == "s" else np.frombuffer(raw, dtype).copy()
        results.append(record)
    return results


def raw_ao(result: dict, case: Case) -> np.ndarray:
    """AO from the driver's moments, as addon.core derives it."""
    first_moment = result["geometry"].reshape(-1, 4)[:, 1:4]
    return np.clip(np.einsum("ij,ij->i", unit_rows(case.normals), first_moment) / math.pi, 0.0, 1.0)


def irradiance(result: dict, case: Case) -> np.ndarray:
    """Channel 0 of E / pi: the (white, uniform) world's part plus the lamps'."""
    n = unit_rows(case.normals)
    world = np.einsum("ij,ij->i", n, result["geometry"].reshape(-1, 4)[:, 1:4]) / math.pi
    lamps = result["lights"].reshape(-1, 12)[:, 1:4] if "lights" in result else np.zeros_like(n)
    return world + np.einsum("ij,ij->i", n, lamps) / math.pi


# --------------------------------------------------------------------------- the cases

def _random_unit(rng, count):
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def cases() -> list[Case]:
    rng = np.random.default_rng(28)
    out = []

    # Open sky (test_core_closed_forms): AO 1 and the first moment pi n, to rounding.
    ground = ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0])
    normals = _random_unit(rng, 24)
    normals[:, 2] = np.abs(normals[:, 2]) + 0.5
    points = rng.uniform(-1, 1, (24, 3))
    for threads in (1, 3):
        out.append(Case(f"open sky ({threads} threads)", *ground, points, normals, 64, threads,
                        expected_ao=np.ones(24), expected_contact=np.zeros(24, np.int32)))

    # A sphere over a plane (closed form of the cap; 256 x 128 facets and K = 256: 3e-4).
    sphere = ref.uv_sphere(1.0, [0, 0, 2.0], segments=128, rings=64)
    x = np.linspace(0.0, 4.0, 9)
    out.append(Case("sphere over a plane", *sphere, np.stack([x, 0.3 * x, 0 * x], 1), np.tile([0, 0, 1.0], (9, 1)),
                    256, expected_ao=ref.sphere_over_plane_ao(1.0, 2.0, np.hypot(x, 0.3 * x)), tolerance=1e-3))

    # Enclosures, both windings (test_hard_enclosures): nothing is visible.
    inside = rng.uniform([-0.9, -1.9, -0.9], [2.9, 0.9, 1.9], (16, 3))
    for inward in (False, True):
        out.append(Case(f"inside a closed box ({'inward' if inward else 'outward'} winding)",
                        *ref.box([-1, -2, -1], [3, 1, 2], inward=inward), inside, _random_unit(rng, 16), 64,
                        expected_ao=np.zeros(16), tolerance=0.0))

    # Howell B-3: a rectangle with one corner on the normal line (test_hard_closed_forms).
    for a, b, c in ((1.0, 1.0, 1.0), (0.3, 3.0, 0.7)):
        out.append(Case(f"Howell B-3 rectangle {a} x {b} at {c}", *ref.quad([0, 0, c], [a, 0, 0], [0, b, 0]),
                        np.zeros((1, 3)), np.array([[0, 0, 1.0]]), 256,
                        expected_ao=np.array([1 - hr.howell_b3(a, b, c)]), tolerance=1e-4))

    # A huge wall through the normal line occludes half of the cosine-weighted hemisphere.
    out.append(Case("infinite wall", *ref.quad([0.0, -1e4, -1e4], [0, 2e4, 0], [0, 0, 2e4]),
                    np.array([[-1e-9, 0, 0]]), np.array([[0, 0, 1.0]]), 512, expected_ao=np.array([0.5]),
                    tolerance=2e-3))

    # Contact: the bottom face of a box resting on a floor is fully dark (Cycles' convention), and
    # points on the floor's edges, corners and the box's creases stay finite and in range. The
    # bottom face and its corner on the floor lie where two surfaces meet (contact 2), the rest on
    # one surface (1).
    floor = ref.quad([-2, -2, 0], [4, 0, 0], [0, 4, 0])
    scene = ref.merge(floor, ref.box([-0.5, -0.5, 0], [0.5, 0.5, 1]))
    on_surface = np.array([[0.1, 0.2, 0.0], [0.5, 0.0, 0.5], [0.5, 0.5, 0.5], [0.5, 0.5, 0.0], [-2, -2, 0],
                           [2, 0, 0], [0.7, 0.0, 0.0]])
    normals = np.array([[0, 0, -1.0], [1, 0, 0], [1, 1, 0], [1, 1, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1]])
    out.append(Case("contact, creases, edges and corners", *scene, on_surface, normals, 128,
                    expected_ao=np.array([0.0, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan]), tolerance=0.0,
                    expected_contact=np.array([2, 1, 1, 2, 1, 1, 1], np.int32)))

    # Huge and tiny scales: the same scene moved far away and shrunk gives the same AO.
    base = ref.merge(ref.quad([-1, -1, 0.0], [2, 0, 0], [0, 2, 0]), ref.box([-0.3, -0.3, 0.2], [0.3, 0.3, 0.6]))
    probe = np.array([[0.0, 0.0, 0.0], [0.5, 0.1, 0.0], [0.9, -0.8, 0.0]])
    up = np.tile([0, 0, 1.0], (3, 1))
    unscaled = Case("scale 1 at the origin", *base, probe, up, 128)
    out.append(unscaled)
    for scale, offset in ((1e-6, 1e-3), (1e4, 1e7)):
        out.append(Case(f"scale {scale:g} at {offset:g}", base[0] * scale + offset, base[1], probe * scale + offset,
                        up, 128, expected_ao=None))

    # Bounded distance: an occluder beyond the distance does not count; the sphere's cap within it does.
    out.append(Case("AO distance beyond the sphere", *sphere, np.zeros((1, 3)), np.array([[0, 0, 1.0]]), 128,
                    max_distance=0.5, expected_ao=np.ones(1), tolerance=1e-12))

    # A uniform map through the textured (world-frame) path: the open sky's solid angle 2 pi times
    # its radiance (the world frame's isolines cut the horizon: 1.3e-4 at K = 64 here).
    out.append(Case("textured world, open sky", *ground, points[:6], normals[:6] * 0 + [0, 0, 1.0], 64,
                    environment=np.full((16, 32, 3), 0.5, np.float32),
                    expected_radiance_solid_angle=np.full(6, 0.5 * 2 * math.pi), tolerance=5e-4))

    # Lamps (test_core_lights): a point lamp over a floor, P cos / (4 pi^2 d^2) plus the white sky
    # (AO 1); a rectangle lamp, Lambert's formula.
    floor_points = np.c_[rng.uniform(-3, 3, 8), rng.uniform(-3, 3, 8), np.zeros(8)]
    lamp = np.array([0.3, -0.2, 1.7])
    d = lamp - floor_points
    distance = np.linalg.norm(d, axis=1)
    out.append(Case("point lamp over a floor", *ref.quad((-5, -5, 0), (10, 0, 0), (0, 10, 0)), floor_points,
                    np.tile([0, 0, 1.0], (8, 1)), 64, lights=[PointLight(tuple(lamp), power=100.0)],
                    expected_irradiance=1.0 + 100.0 * (d[:, 2] / distance) / (4 * math.pi ** 2 * distance ** 2),
                    tolerance=1e-9))
    corners = np.array([[-0.5, -0.5, 2.0], [0.5, -0.5, 2.0], [0.5, 0.5, 2.0], [-0.5, 0.5, 2.0]])
    lit_points = np.array([[0.2, 0.1, 0.0], [1.5, -0.5, 0.3]])
    lit_normals = unit_rows([[0, 0, 1.0], [-0.3, 0.2, 1.0]])
    radiance = 100.0 / math.pi
    expected = [1.0 + radiance * (lr.polygon_moments(corners, p, n)[1] @ n) / math.pi
                for p, n in zip(lit_points, lit_normals)]
    out.append(Case("rectangle lamp", *ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]), lit_points, lit_normals, 256,
                    lights=[AreaLight(position=(0, 0, 2.0), power=100.0, shape="SQUARE", size=1.0)],
                    expected_irradiance=np.array(expected), tolerance=1e-9))

    # Closest hits on a box (test_core_closest_hits): distances to its faces.
    origins = np.array([[0, 0, 5.0], [3, 0.2, 0.1], [0, 0, 0.0], [5, 5, 5.0]])
    directions = np.array([[0, 0, -1.0], [-2, 0, 0], [0, 1, 0], [1, 0, 0]])
    out.append(Case("closest hits on a box", *ref.box([-1, -1, -1], [1, 1, 1]), origins=origins,
                    directions=directions, expected_hit_distance=np.array([4.0, 2.0, 1.0, 0.0])))

    # Bad input: an index out of range is refused with a message, on every platform alike.
    out.append(Case("index out of range", np.zeros((3, 3)), np.array([[0, 1, 7]]), np.zeros((1, 3)),
                    np.array([[0, 0, 1.0]]), expected_scene_error="7"))
    return out
