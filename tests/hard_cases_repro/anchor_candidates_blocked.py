"""All eight anchor candidates unusable: W is then assumed 0 without casting any ray.

Scene: a roof (6 x 6 quad, 1 unit above the point along its normal) and eight slivers, each
with an edge crossing the anchor line v = 0 exactly at one anchor candidate u (0.0123456789,
-0.0234567891, ...), half a unit from the point. Point (0.2, -0.1, 0.3), normal (0.1, 0.2, 1).

Expected (stratified ray casting, 65,536 rays, error ~3e-4): AO = 0.0831 (the roof hides most of
the sky). Got 0.9169, the complement, with stats anchor_attempts = 0, inconsistent = 1.

Diagnosis: every candidate fails the 1e-9 clearance test, so the loop ends without casting a
ray and anchor_depth keeps its initial 0. Fix idea: when no candidate is clear, anchor in the
middle of the widest gap between the v = 0 crossings (or cast the ray anyway and accept the
ambiguity) rather than assume W = 0.

A second variant, anchor_all_ambiguous.py, reaches the same fallback through ambiguous rays.
"""
import math

import numpy as np

from _common import report

from addon.core import Scene
from tests.reference import reference_ao

CANDIDATES = [0.0123456789, -0.0234567891, 0.0345678912, -0.0456789123, 0.1234567891, -0.2345678912,
              0.3456789123, -0.4567891234]


def tangent_frame(n):
    """The core's tangent frame (Duff et al. basis rotated by the Euler-Mascheroni angle)."""
    x, y, z = n
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    t = np.array([1.0 + sign * x * x * a, sign * b, -sign * x])
    bt = np.array([b, sign + y * y * a, -y])
    c, s = math.cos(0.5772156649015329), math.sin(0.5772156649015329)
    return np.array([c * t + s * bt, c * bt - s * t, n])


point = np.array([0.2, -0.1, 0.3])
normal = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
R = tangent_frame(normal)
parts = [np.array([point + normal - 3 * R[0] - 3 * R[1], point + normal + 3 * R[0] - 3 * R[1],
                   point + normal + 3 * R[0] + 3 * R[1], point + normal - 3 * R[0] + 3 * R[1]])]
faces = [[0, 1, 2], [0, 2, 3]]
for c in CANDIDATES:
    m = R.T @ np.array([c, 0.0, 1 - abs(c)])  # the candidate's direction, on the line v = 0
    base = 4 + 3 * (len(parts) - 1)
    parts.append(point + 0.5 * np.array([m - 0.01 * R[1], m + 0.01 * R[1], m + 0.01 * R[1] + 2e-3 * R[0]]))
    faces.append([base, base + 1, base + 2])
vertices, faces = np.vstack(parts), np.array(faces)
res = Scene(vertices, faces).integrate([point], [normal], resolution=128, return_stats=True)
print("stats:", {k: int(v[0]) for k, v in res["stats"].items()})
report([("AO under a roof, all anchor candidates blocked", reference_ao(vertices, faces, point, normal, 256),
         float(res["ao"][0]))], 3e-3)
