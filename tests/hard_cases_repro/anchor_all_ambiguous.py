"""All eight anchoring rays ambiguous: the last count is used although it missed a face.

Scene: one quad roof (two triangles) 1 unit above the point along its normal, triangulated so
that its diagonal lies in the plane of the anchor line v = 0 (the plane through the normal and
the tangent frame's x axis). Point (0.2, -0.1, 0.3), normal (0.1, 0.2, 1). The diagonal is an
interior edge (both faces front-facing), so it is no contour.

Expected (stratified ray casting): AO = 0.1531. Got 0.8469, anchor_attempts = 8,
inconsistent = 1.

Diagnosis: every candidate ray passes through the diagonal; count_crossings marks both faces
'near zero' and skips them (ambiguous, not counted), so the count is 0 where W = 1. The last
candidate's count is used anyway. Fix idea: count a ray through an edge or vertex once per
group of faces it enters (or perturb the anchor u off the fixed candidate list until the ray is
unambiguous), and never use an ambiguous count silently.
"""
import math

import numpy as np

from _common import report

from addon.core import Scene
from tests.reference import reference_ao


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
centre = point + normal
vertices = np.array([centre - 3 * R[0], centre - 3 * R[1], centre + 3 * R[0], centre + 3 * R[1]])
faces = np.array([[0, 1, 2], [0, 2, 3]])  # the diagonal 0-2 runs along the frame's x axis
res = Scene(vertices, faces).integrate([point], [normal], resolution=128, return_stats=True)
print("stats:", {k: int(v[0]) for k, v in res["stats"].items()})
report([("AO under a roof whose diagonal lies in the anchor plane", reference_ao(vertices, faces, point, normal, 256),
         float(res["ao"][0]))], 3e-3)
