"""Open sky at small resolutions: AO should be exactly 1 and the solid angle exactly 2 pi.

Scene: a small quad 50 units below the point (nothing above any horizon). Point at the origin,
normal +z.

Expected (closed form): AO = 1, integral of V H = 2 pi (DESIGN.md: unoccluded strips use their
exact integral, "so open sky is exact").
Got: AO - 1 = 3.6e-7 at K = 2 (raw AO above 1; the binding clips it), 7.6e-9 at K = 3,
6.1e-10 at K = 4, 3.8e-11 at K = 5; solid angle - 2 pi = 1.5e-5 at K = 2.

Diagnosis: isolines.cpp integrates each strip's moments with one 8-point Gauss-Legendre rule per
side of u = 0 ("8 Gauss points give full precision"); for strips of width 2/K = 1 the integrand
(near u = +-1 the isoline shrinks to a point) is not resolved. Fix idea: subdivide each strip into
pieces of width <= 1/16 (or use the closed form of the strip integral).
"""
import math

import numpy as np

from _common import report

from addon.core import SH_Y00, Scene

sky = Scene(np.array([[-1, -1, -50], [1, -1, -50], [1, 1, -50], [-1, 1, -50]], float), np.array([[0, 1, 2], [0, 2, 3]]))
rows = []
for K in (2, 3, 4, 5, 8):
    res = sky.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("vector_irradiance", "sh1"), resolution=K)
    rows.append((f"K = {K}: AO before clipping", 1.0, float(res["vector_irradiance"][0, 0, 2] / math.pi)))
    rows.append((f"K = {K}: solid angle / (2 pi)", 1.0, float(res["sh1"][0, 0, 0] / SH_Y00 / (2 * math.pi))))
report(rows, 1e-12)
