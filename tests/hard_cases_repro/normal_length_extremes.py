"""Normals far from unit length ('normals need not be unit length').

Scene: a closed box [-1, 1]^3 over a ground quad at z = -2. Point (1.5, 0.2, 1.2), normal
(1, 1, 0.3) scaled by 1, 1e-160 and 1e160.

Expected: the same AO for every scale (0.908271 at K = 256).
Got: 0.908321 for 1e-160 (the squared length 2.1e-320 is a denormal with ~4 digits, so the
normalised normal is off by ~1e-4) and 0.0 for 1e160 (the squared length overflows to inf, the
normal becomes 0; bent normal and irradiance are garbage too, and numpy warns about overflow).
Both the binding (np.linalg.norm in core.py) and the core (normalize() in integrator.cpp and
c_api.cpp) compute the length as sqrt(x^2 + y^2 + z^2). Fix idea: divide by the largest
component first (as hypot does), in both places.
"""
import warnings

import numpy as np

from _common import report

from addon.core import Scene

corners = np.array([[x, y, z] for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)], float)
quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
faces = [[a, b, c] for a, b, c, d in quads] + [[a, c, d] for a, b, c, d in quads]
ground = np.array([[-5, -5, -2], [5, -5, -2], [5, 5, -2], [-5, 5, -2]], float)
vertices = np.vstack([corners, ground])
faces = np.array(faces + [[8, 9, 10], [8, 10, 11]])
scene = Scene(vertices, faces)
point, normal = [[1.5, 0.2, 1.2]], np.array([[1.0, 1.0, 0.3]])
expected = float(scene.integrate(point, normal)["ao"][0])
rows = []
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    for scale in (1e-100, 1e-160, 1e100, 1e160):
        got = float(scene.integrate(point, normal * scale)["ao"][0])
        rows.append((f"AO with the normal scaled by {scale:g}", expected, got))
report(rows, 1e-12)
