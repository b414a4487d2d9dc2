"""Independent references for lamps: Lambert's formula on exact visible polygons, one-dimensional
quadratures of caps, and bounded ray casting. Nothing here calls the core or shares its code.

- :func:`polygon_moments`: the integral of (1, omega) over a spherical polygon (the solid angle by
  Van Oosterom and Strackee's triangle formula, the first moment by Lambert's edge sum, Arvo's
  vector irradiance), after clipping it to a hemisphere.
- :func:`clip_polygon` and :func:`box_shadow`: the part of a planar lamp a convex box hides from a
  point is the lamp clipped to the box's shadow, which is the convex hull of its corners projected
  from the point onto the lamp's plane; what is visible is the lamp minus that, so its moments are
  the lamp's minus the clipped polygon's.
- :func:`cap_cosine_integral`: the integral of max(n . omega, 0) over a cap, in closed form in the
  azimuth and by Gauss-Legendre in the polar angle.
- :func:`visible_before`: ray casting that counts only hits in front of a per-ray distance.
"""
from __future__ import annotations

import math

import numpy as np


def polygon_moments(polygon, point=(0.0, 0.0, 0.0), normal=None):
    """(solid angle, first moment (3,)) of the spherical polygon whose vertices (N, 3) are seen
    from `point`, clipped to the hemisphere of `normal` if given. Convex, any winding."""
    v = np.asarray(polygon, float) - np.asarray(point, float)
    if normal is not None:
        v = clip_polygon(v, np.asarray(normal, float), 0.0)
    if len(v) < 3:
        return 0.0, np.zeros(3)
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    centre = u.sum(axis=0)
    solid = 0.0
    first = np.zeros(3)
    for i in range(len(u)):
        a, b = u[i], u[(i + 1) % len(u)]
        # Triangle (centre direction, a, b): Van Oosterom-Strackee.
        c = centre / np.linalg.norm(centre)
        numerator = np.dot(c, np.cross(a, b))
        denominator = 1 + np.dot(c, a) + np.dot(a, b) + np.dot(b, c)
        solid += 2 * math.atan2(numerator, denominator)
        cross = np.cross(a, b)
        norm = np.linalg.norm(cross)
        if norm > 0:
            first += 0.5 * math.atan2(norm, np.dot(a, b)) * cross / norm
    if solid < 0:
        solid, first = -solid, -first
    return solid, first


def clip_polygon(polygon, plane_normal, offset):
    """The part of a convex polygon (N, 3) with plane_normal . x >= offset."""
    out = []
    v = np.asarray(polygon, float)
    for i in range(len(v)):
        a, b = v[i], v[(i + 1) % len(v)]
        fa, fb = plane_normal @ a - offset, plane_normal @ b - offset
        if fa >= 0:
            out.append(a)
        if (fa >= 0) != (fb >= 0):
            out.append(a + fa / (fa - fb) * (b - a))
    return np.array(out).reshape(-1, 3)


def _hull_2d(points):
    pts = sorted(map(tuple, points))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def box_shadow(box_lo, box_hi, point, plane_point, plane_normal):
    """The shadow a box casts from `point` on a plane: a convex polygon (N, 3) in the plane (all
    corners must lie between the point and the plane)."""
    lo, hi, p = (np.asarray(x, float) for x in (box_lo, box_hi, point))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    n = np.asarray(plane_normal, float)
    t = (n @ (np.asarray(plane_point, float) - p)) / ((corners - p) @ n)
    if np.any(t <= 1):
        raise ValueError("the box is not between the point and the plane")
    projected = p + t[:, None] * (corners - p)
    e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    origin = np.asarray(plane_point, float)
    flat = np.c_[(projected - origin) @ e1, (projected - origin) @ e2]
    hull = _hull_2d(flat)
    return origin + hull[:, :1] * e1 + hull[:, 1:2] * e2


def clip_convex(subject, clip, plane_normal):
    """subject (convex polygon in a plane) clipped to the convex polygon clip in the same plane."""
    clip = np.asarray(clip, float)
    out = np.asarray(subject, float)
    centre = clip.mean(axis=0)
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        inward = np.cross(plane_normal, b - a)
        if inward @ (centre - a) < 0:
            inward = -inward
        out = clip_polygon(out, inward, inward @ a)
        if len(out) < 3:
            return np.zeros((0, 3))
    return out


def cap_cosine_integral(axis, cos_angle, normal, nodes: int = 400):
    """Integral over the cap of directions within acos(cos_angle) of `axis` of max(normal . w, 0)."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    alpha = math.acos(np.clip(cos_angle, -1, 1))
    c = float(np.clip(axis @ normal, -1, 1))
    s = math.sqrt(max(0.0, 1 - c * c))
    # Split where the cap's rings start to cross the horizon (the integrand kinks there).
    kink = abs(math.pi / 2 - math.acos(c))
    edges = sorted({0.0, alpha, *([kink] if 0 < kink < alpha else [])})
    total = 0.0
    x, w = np.polynomial.legendre.leggauss(nodes)
    for lo, hi in zip(edges[:-1], edges[1:]):
        theta = 0.5 * (hi - lo) * (x + 1) + lo
        weight = 0.5 * (hi - lo) * w
        a = np.cos(theta) * c  # normal . w = a + b cos(phi)
        b = np.sin(theta) * s
        ring = np.where(a >= b, 2 * math.pi * a, 0.0)
        part = (a < b) & (a > -b)
        phi0 = np.arccos(np.clip(-a[part] / np.where(b[part] > 0, b[part], 1), -1, 1))
        ring[part] = 2 * (a[part] * phi0 + b[part] * np.sin(phi0))
        total += float((ring * np.sin(theta) * weight).sum())
    return total


def visible_before(vertices, faces, origin, dirs, t_max, chunk: int = 2048):
    """Boolean per direction: no triangle hit at 0 < t < t_max (per direction, in units of |d|)."""
    o = np.asarray(origin, float)
    a = vertices[faces[:, 0]] - o
    b = vertices[faces[:, 1]] - o
    c = vertices[faces[:, 2]] - o
    orientation = np.sign(np.einsum("fk,fk->f", np.cross(a, b), c))
    keep = orientation != 0
    planes = [np.cross(a, b)[keep], np.cross(b, c)[keep], np.cross(c, a)[keep]]
    face_normal = np.cross(b - a, c - a)[keep]
    offset = np.einsum("fk,fk->f", face_normal, a[keep])
    orientation = orientation[keep]
    t_max = np.broadcast_to(np.asarray(t_max, float), (len(dirs),))
    hit = np.zeros(len(dirs), bool)
    for start in range(0, len(dirs), chunk):
        d = dirs[start:start + chunk]
        inside = np.ones((len(d), len(orientation)), bool)
        for plane in planes:
            inside &= (d @ plane.T) * orientation > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = offset[None, :] / (d @ face_normal.T)
        inside &= (t > 0) & (t < t_max[start:start + chunk, None])
        hit[start:start + chunk] = inside.any(axis=1)
    return ~hit


def cap_directions(axis, cos_angle, rings: int, sectors: int):
    """Directions uniform in solid angle over a cap (midpoints of rings x sectors cells) and the
    solid angle of each."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    t = np.cross(helper, axis)
    t /= np.linalg.norm(t)
    b = np.cross(axis, t)
    i, j = np.meshgrid(np.arange(rings), np.arange(sectors), indexing="ij")
    z = 1 - (1 - cos_angle) * (i.ravel() + 0.5) / rings
    phi = 2 * math.pi * (j.ravel() + 0.5) / sectors
    r = np.sqrt(np.maximum(0.0, 1 - z * z))
    dirs = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + z[:, None] * axis
    return dirs, 2 * math.pi * (1 - cos_angle) / (rings * sectors)
