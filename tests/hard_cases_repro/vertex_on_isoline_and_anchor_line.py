"""One triangle whose tip vertex X projects exactly onto (u_10, 0) of the tangent frame for
K = 16 (isoline 10 at u = 0.3125 and the anchor line v = 0 at once), seen from the origin with
normal +z. A degenerate triangle at (+-8, +-8, +-8) fixes the normalisation (centre 0, scale 8).

Expected: AO is continuous in the geometry. Moving the three vertices by 1e-10 (down, along the
frame's -y) and 1e-13 (left, -x) changes AO by < 1e-9; the core gives 0.99319 there
(Lambert's exact value is 0.98456; K = 16 is coarse, and the strip that touches the tip switches
from its exact open-strip integral to the midpoint rule). Got at the exact position: 0.87374,
i.e. the whole isoline 10 (its strip weighs 0.1195) is lost.

Diagnosis: edge B -> X is bucketed on isoline 10 with v interpolated from B's end:
v0 + (u_10 - u0) * slope = +1.4e-17 instead of X's exact 0, so its loop parameter is s = v (just
above the isoline start) instead of s = 4w (just below, as the v = 0 crossing table, which uses
X's exact coordinates, assumes: side = +1, not before the isoline). The depth starts at 0, the
upward sweep meets this crossing at once and the downward sweep misses it: W != 0 on the whole
isoline. Fix idea: when u_i equals a piece end's u exactly, take that end's v (never
interpolate), so the bucket and the v = 0 table classify the crossing from the same numbers.
"""
import numpy as np

from _common import report

from addon.core import Scene

B = [0.8553824567755745, 0.9478221398069577, 1.5160323928724206]
X = [0.5237408049251229, 0.34105801450249557, 1.3750000000000002]
C = [1.2993783892552373, 0.2494810644847929, 1.375]
vertices = np.array([B, X, C, [-8, -8, -8], [8, 8, 8]], float)
faces = np.array([[0, 1, 2], [3, 3, 4]])  # B before X: the edge is oriented B -> X
point, normal = [[0.0, 0, 0]], [[0.0, 0, 1]]

exact = Scene(vertices, faces).integrate(point, normal, resolution=16, return_stats=True)
# The tangent frame of +z (the core's: Duff basis rotated by the Euler-Mascheroni angle).
g = 0.5772156649015329
row0 = np.array([np.cos(g), -np.sin(g), 0.0])
row1 = np.array([np.sin(g), np.cos(g), 0.0])
moved = vertices.copy()
moved[:3] += -1e-10 * row1 - 1e-13 * row0
limit = Scene(moved, faces).integrate(point, normal, resolution=16)
print("stats at the exact position:", {k: int(v[0]) for k, v in exact["stats"].items()})
report([("AO with X exactly on (u_10, 0) vs. the limit 1e-10 away", float(limit["ao"][0]), float(exact["ao"][0]))],
       1e-9)
