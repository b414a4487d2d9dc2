"""Raw vertex-bake points (no surface offset) at the inside corners of a room.

1. Closed room (inward-wound box 4 x 3 x 2.5), points exactly at its 8 corners, normals toward
   the centre and along the diagonal. Expected AO = 0 (inside a closed box). Got 1 for half.
2. Open-top room (no ceiling), floor corner (0, 0, 0) and (0, 3, 0) with the floor's normal
   (0, 0, 1). Expected (Lambert's polygon formula at the point moved 1e-9 inside; the faces'
   projections do not overlap from inside a convex room): AO ~ 0.174. Got ~0.826, the complement.

Diagnosis: the point lies in the planes of three faces, so every anchoring ray is ambiguous;
the last candidate (u = -0.457 in the tangent frame, 40 degrees off the normal) points out of the
room's quadrant, where the contour sweep has W = 1 but the ray count ignores the faces through
its origin and says 0.
"""
import numpy as np

from _common import report

from addon.core import Scene
from tests.hard_reference import mesh_cosine_fraction  # Lambert's polygon formula, clipped to the hemisphere

lo, hi = np.zeros(3), np.array([4, 3, 2.5])
corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
vertices = lo + corners * (hi - lo)
quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
faces = np.array([[a, c, b] for a, b, c, d in quads] + [[a, d, c] for a, b, c, d in quads])  # inward
centre = (lo + hi) / 2
rows = []
closed = Scene(vertices, faces)
for normal_kind, normals in (("to centre", centre - vertices), ("diagonal", np.sign(centre - vertices))):
    res = closed.integrate(vertices, normals, outputs=("ao",), resolution=64)
    for v, got in zip(vertices, res["ao"]):
        rows.append((f"closed room corner {v.tolist()} normal {normal_kind}", 0.0, float(got)))

open_faces = faces[~np.all(vertices[faces][:, :, 2] == 2.5, axis=1)]
open_room = Scene(vertices, open_faces)


for corner in ([0.0, 0, 0], [0.0, 3, 0]):
    p = np.array(corner)
    inside = p + 1e-9 * np.sign(centre - p)  # the front side of the three faces through p
    # Faces through the point see it edge-on; evaluate at the point moved 1e-9 inside.
    expected = 1 - mesh_cosine_fraction(inside, [0, 0, 1.0], vertices, open_faces)
    got = open_room.integrate([p], [[0, 0, 1]], outputs=("ao",), resolution=256)["ao"][0]
    rows.append((f"open room floor corner {corner} normal (0,0,1)", expected, float(got)))
report(rows, 2e-3)
