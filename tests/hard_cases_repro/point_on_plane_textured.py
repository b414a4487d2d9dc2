"""A point exactly on a single-sided wall (x = 0, facing +x), shading normal = face normal, in a
constant textured environment (the world-frame path).

Expected: nothing in front of the wall, so irradiance = the constant radiance (1.0), AO = 1.
Got: 0. The world-frame anchoring ray has a fixed world direction (about (-0.55, 0.22, 0.81)),
which goes behind the wall; every candidate is ambiguous (the wall passes through the origin) and
the last count (0) disagrees with the contour sweep ('zero counts as front'), so W = -1 on the
visible side. The same point with the uniform world (tangent frame) gives 1.
"""
import numpy as np

from _common import report

from addon.core import Scene

vertices = np.array([[0, -10, -10], [0, 10, -10], [0, 10, 10], [0, -10, 10]], float)
scene = Scene(vertices, np.array([[0, 1, 2], [0, 2, 3]]))  # face normal +x
env = np.ones((16, 32, 3), np.float32)
rows = []
for normal in ([1, 0, 0], [1, 0.5, 0.2]):
    textured = scene.integrate([[0, 0.3, 0.2]], [normal], outputs=("ao", "irradiance"), environment=env,
                               resolution=128)
    uniform = scene.integrate([[0, 0.3, 0.2]], [normal], outputs=("ao", "irradiance"), resolution=128)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    expected = (1 + n[0]) / 2  # the wall hides the part of the hemisphere behind it
    rows.append((f"normal {normal} textured irradiance", expected, float(textured["irradiance"][0, 0])))
    rows.append((f"normal {normal} uniform irradiance", expected, float(uniform["irradiance"][0, 0])))
report(rows, 2e-3)
