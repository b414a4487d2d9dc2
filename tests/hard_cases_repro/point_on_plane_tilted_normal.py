"""A point exactly on a single-sided floor quad (z = 0, 20 x 20), normal tilted 55..89 degrees.

Expected (closed form): the floor hides the part of the hemisphere below it, so
AO = (1 + cos t) / 2 for tilt t, independent of the azimuth (the floor is big enough to be
'infinite' to 1e-3). The core's contract treats a point in a face's plane as in front of it.

Got: for some azimuths the complement (1 - cos t) / 2: the anchoring ray is ambiguous for every
candidate (the floor passes through the ray origin), the last candidate's count (0) is used, and
that ray points below the floor where the contour sweep says W = 1. stats['inconsistent'] = 1.
"""
import math

import numpy as np

from _common import report

from addon.core import Scene

vertices = np.array([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0]], float)
scene = Scene(vertices, np.array([[0, 1, 2], [0, 2, 3]]))
rows = []
for tilt in (55, 70, 89):
    for azimuth in (0, 180, 210):
        t, a = math.radians(tilt), math.radians(azimuth)
        n = [math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), math.cos(t)]
        res = scene.integrate([[0.3, 0.2, 0.0]], [n], outputs=("ao",), resolution=128, return_stats=True)
        rows.append((f"tilt {tilt} azimuth {azimuth} (inconsistent={res['stats']['inconsistent'][0]})",
                     (1 + math.cos(t)) / 2, float(res["ao"][0])))
report(rows, 2e-3)
