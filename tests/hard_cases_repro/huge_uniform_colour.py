"""A uniform environment colour of 1e308 (finite, so accepted by the validation).

Scene: a unit quad far below the point (open sky). Point at the origin, normal +z.

Expected: irradiance = colour * AO = 1e308 (E / pi never exceeds the colour), finite.
Got: inf (with an overflow RuntimeWarning): core.py's _derive forms colour * first_moment (the
first moment of the open hemisphere is pi) before dividing by pi. Fix idea: compute
irradiance = colour * (n . first_moment / pi), or reject colours above float max / 4.
"""
import warnings

import numpy as np

from _common import report

from addon.core import Scene

quad = np.array([[-1, -1, -50], [1, -1, -50], [1, 1, -50], [-1, 1, -50]], float)
scene = Scene(quad, np.array([[0, 1, 2], [0, 2, 3]]))
with warnings.catch_warnings():
    warnings.simplefilter("ignore", RuntimeWarning)
    res = scene.integrate([[0, 0, 0]], [[0, 0, 1]], outputs=("irradiance",), environment=(1e308, 1.0, 1.0))
got = float(res["irradiance"][0, 0])
print("irradiance:", res["irradiance"][0].tolist())
report([("irradiance / 1e308 (red channel)", 1.0, got / 1e308 if np.isfinite(got) else float("inf"))], 1e-9)
