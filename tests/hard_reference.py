"""Independent references and shared checks for the hard-case suites (tests/test_hard_*.py).

Nothing here calls the core's numerics: the closed forms are written from geometry, and the
checks only read the core's outputs. Complements tests/reference.py (ray casting, meshes).

- Lambert's polygon formula: the cosine-weighted solid angle of a polygon seen from a point,
  (1/pi) * integral over the polygon's directions of (n . w) dw = (1/2pi) sum_edges theta_e (n . g_e),
  with theta_e the angle the edge subtends and g_e the unit normal of the plane through the point
  and the edge. Clipping the polygon to the half-space (x - p) . n >= 0 first makes it the
  hemisphere-masked integral, i.e. exactly the AO deficit of one polygon (for polygons whose
  projections do not overlap, the deficits add).
- Howell's catalogue, configurations B-3 and B-4 (differential area to a rectangle).
"""
from __future__ import annotations

import math

import numpy as np

from addon.core import Scene

# --------------------------------------------------------------------------- closed forms


def clip_polygon(polygon, point, normal):
    """Sutherland-Hodgman: the part of a planar polygon (K, 3) in the half-space (x - p) . n >= 0."""
    polygon = np.asarray(polygon, float)
    p, n = np.asarray(point, float), np.asarray(normal, float)
    heights = (polygon - p) @ n
    out = []
    for i in range(len(polygon)):
        a, b = polygon[i], polygon[(i + 1) % len(polygon)]
        ha, hb = heights[i], heights[(i + 1) % len(polygon)]
        if ha >= 0:
            out.append(a)
        if (ha > 0 > hb) or (ha < 0 < hb):
            out.append(a + (ha / (ha - hb)) * (b - a))
    return np.array(out).reshape(-1, 3)


def polygon_cosine_fraction(point, normal, polygon):
    """(1/pi) * integral of (n . w) over the directions of the polygon above the tangent plane of
    `point`: the AO deficit that the polygon alone causes (Lambert's formula, any winding)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    clipped = clip_polygon(polygon, point, n)
    if len(clipped) < 3:
        return 0.0
    v = clipped - np.asarray(point, float)
    total = 0.0
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        g = np.cross(a, b)
        length = np.linalg.norm(g)
        if length == 0.0:
            continue
        theta = math.atan2(length, float(a @ b))
        total += theta * float(g @ n) / length
    return abs(total) / (2.0 * math.pi)


def howell_b3(a, b, c):
    """Howell B-3: differential element to a parallel a x b rectangle at distance c whose corner
    lies on the element's normal."""
    x, y = a / c, b / c
    return (x / math.sqrt(1 + x * x) * math.atan(y / math.sqrt(1 + x * x))
            + y / math.sqrt(1 + y * y) * math.atan(x / math.sqrt(1 + y * y))) / (2 * math.pi)


def howell_b4(a, b, c):
    """Howell B-4: differential element to an a (height) x b (width) rectangle in a perpendicular
    plane at distance c, with one b-edge in the element's plane and the element in front of that
    edge's end (the foot of the perpendicular from the element is a corner of the rectangle)."""
    x, y = a / b, c / b
    r = math.sqrt(x * x + y * y)
    return (math.atan(1 / y) - y / r * math.atan(1 / r)) / (2 * math.pi)


def rectangle(corner, edge1, edge2):
    """The four corners of corner + s edge1 + t edge2 (for the polygon formula)."""
    c, e1, e2 = (np.asarray(x, float) for x in (corner, edge1, edge2))
    return np.array([c, c + e1, c + e1 + e2, c + e2])


def hemisphere_below_plane(normal, plane_normal):
    """AO deficit of an infinite plane through the point (on its front side): the cosine-weighted
    part of the hemisphere of `normal` behind the plane, (1 - cos t) / 2, t = angle(n, plane normal)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    m = np.asarray(plane_normal, float) / np.linalg.norm(plane_normal)
    return (1.0 - float(n @ m)) / 2.0


def triangles_of(vertices, faces):
    """(M, 3, 3) corner positions (for the polygon formula over a mesh)."""
    return np.asarray(vertices, float)[np.asarray(faces)]


def mesh_cosine_fraction(point, normal, vertices, faces):
    """Sum of polygon_cosine_fraction over the triangles: the AO deficit of a mesh whose triangles'
    projections do not overlap (e.g. the walls of a convex room seen from inside it)."""
    return sum(polygon_cosine_fraction(point, normal, t) for t in triangles_of(vertices, faces))


# --------------------------------------------------------------------------- checks

ALL = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")
THREAD_COUNTS = (1, 2, 3)
RANGE_SLACK = 1e-12  # the closed forms add positive pieces: out of [0, 1] only by rounding


def random_unit(rng, count):
    v = rng.normal(size=(count, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def raw_ao(result, normals):
    """AO before the binding clips it to [0, 1]: n . (integral of V H w) / pi, read from the
    first channel of vector_irradiance (a white world), so a range violation cannot hide."""
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    return np.einsum("qj,qj->q", result["vector_irradiance"][:, 0, :], n) / math.pi


def integrate_checked(scene: Scene, points, normals, outputs=ALL, resolution=128, environment=None,
                      threads=THREAD_COUNTS, **kwargs):
    """Integrates with every thread count in `threads` and checks the contract on the way:
    identical results bit for bit, every output finite, raw AO in [0, 1] and raw irradiance >= 0
    (both up to RANGE_SLACK). Returns the result of the first run, plus "raw_ao"."""
    outputs = tuple(dict.fromkeys(tuple(outputs) + ("vector_irradiance", "ao", "irradiance")))
    runs = [scene.integrate(points, normals, outputs=outputs, resolution=resolution, environment=environment,
                            threads=t, **kwargs) for t in threads]
    first = runs[0]
    for t, other in zip(threads[1:], runs[1:]):
        for name in outputs:
            assert np.array_equal(first[name], other[name], equal_nan=False), \
                f"{name} differs between threads={threads[0]} and threads={t}"
    for name in outputs:
        assert np.all(np.isfinite(first[name])), f"{name} is not finite"
    raw = None
    if environment is None:
        # A white world: vector irradiance is the integral of V H w itself, so raw AO is exact.
        raw = raw_ao(first, normals)
        assert np.all(raw >= -RANGE_SLACK) and np.all(raw <= 1 + RANGE_SLACK), \
            f"raw AO out of [0, 1]: min {raw.min()!r}, max {raw.max()!r}"
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    raw_irradiance = np.einsum("qcj,qj->qc", first["vector_irradiance"], n) / math.pi
    assert np.all(raw_irradiance >= -RANGE_SLACK * max(1.0, np.abs(raw_irradiance).max())), \
        f"raw irradiance negative: {raw_irradiance.min()!r}"
    assert np.all((first["ao"] >= 0) & (first["ao"] <= 1))
    result = dict(first)
    result["raw_ao"] = raw
    return result


def describe_mismatch(points, normals, got, expected, tolerance, limit=5):
    """A readable list of the worst offenders, for assertion messages."""
    got, expected = np.asarray(got, float), np.asarray(expected, float)
    error = np.abs(got - expected)
    bad = np.nonzero(error > tolerance)[0]
    worst = bad[np.argsort(-error[bad])][:limit]
    lines = [f"{len(bad)} of {len(got)} points off by more than {tolerance:g}"]
    for i in worst:
        lines.append(f"  point {np.asarray(points)[i].tolist()} normal {np.round(np.asarray(normals)[i], 6).tolist()}: "
                     f"got {got[i]:.6f}, expected {expected[i]:.6f}")
    return "\n".join(lines)


def assert_close(points, normals, got, expected, tolerance):
    error = np.abs(np.asarray(got, float) - np.asarray(expected, float))
    assert np.all(error <= tolerance), describe_mismatch(points, normals, got, expected, tolerance)
