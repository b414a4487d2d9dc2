"""Cycles' bump shadowing term, which its Diffuse bake applies where a material tilts the normal
(pure numpy, no ``bpy``).

Where a Bump or Normal Map node (any node tree feeding a BSDF's Normal) tilts the shading normal
``n`` away from the mesh's smooth normal ``n_s``, Cycles' diffuse closures weight the light from
direction w by a shadowing factor G (Conty Estevez, Lecocq and Stein, "A Microfacet-Based
Shadowing Function to Solve the Bump Terminator Problem", Ray Tracing Gems 2019): the GGX masking
of a microsurface as rough as the tilt,

    alpha^2 = clamp(tan^2(theta_d) / 8, 0, 1),  cos theta_d = n_s . n,
    G = 2 / (1 + sqrt(1 + alpha^2 tan^2(theta_i))),  cos theta_i = n_s . w,

and no light at all from below the smooth surface (n_s . w <= 0).  AO bakes do not use it.
Measured with bpy 5.0.1: a plane under a white world with a Noise -> Bump normal (mean tilt 18
degrees) bakes Diffuse direct E/pi = 0.9467 on average; sum over the bumped hemisphere without
G gives 0.9715 (RMS 0.030 from Cycles), with Chiang et al.'s older cubic term 0.9088 (0.041), with
this G 0.9468 (RMS 0.0030, Cycles' 1024-spp noise).

The visibility core integrates first moments over the hemisphere of ``n``, which a factor of
n_s . w cannot reach, so :func:`open_sky_factor` gives the factor by which G lowers the
irradiance of an open, uniform sky (exact there), and the bake applies it to the world's light;
a lamp's light takes G at the lamp's mean direction (:func:`shadowing`), exact for one lamp
without extent.  Where occluders take away the low sky, where G is below 1, the world's factor
darkens a little too much: at most by (1 - factor), 2.5 % for the plane above.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

# Quadrature of open_sky_factor: Gauss-Legendre nodes in theta, and its table in cos theta_d.
_NODES = 256
_TABLE = 1025


def roughness_squared(cos_tilt) -> np.ndarray:
    """alpha^2 of the shadowing for a normal tilted by theta_d off the smooth normal (cos theta_d)."""
    c = np.clip(np.asarray(cos_tilt, dtype=np.float64), 1e-6, 1.0)
    return np.clip(0.125 * (1.0 / (c * c) - 1.0), 0.0, 1.0)


def shadowing(cos_incidence, cos_tilt) -> np.ndarray:
    """G for light at cos theta_i = n_s . w off the smooth normal, the shading normal tilted by
    cos theta_d = n_s . n: 0 below the smooth surface, 1 without a tilt."""
    z = np.asarray(cos_incidence, dtype=np.float64)
    alpha2 = roughness_squared(cos_tilt)
    zz = np.clip(z, 1e-12, 1.0)
    tan2 = 1.0 / (zz * zz) - 1.0
    g = 2.0 / (1.0 + np.sqrt(1.0 + alpha2 * tan2))
    return np.where(z > 0.0, g, 0.0)


def _azimuth_integral(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Integral over phi in [0, 2 pi) of max(a cos phi + b, 0), a >= 0, b >= 0 (closed form)."""
    out = 2.0 * math.pi * b
    partial = a > b
    ratio = np.divide(-b, a, out=np.zeros_like(a), where=partial)
    phi0 = np.arccos(np.clip(ratio, -1.0, 1.0))
    return np.where(partial, 2.0 * (b * phi0 + a * np.sin(phi0)), out)


@lru_cache(maxsize=1)
def _factor_table() -> tuple[np.ndarray, np.ndarray]:
    nodes, weights = np.polynomial.legendre.leggauss(_NODES)
    theta = 0.25 * math.pi * (nodes + 1.0)           # (0, pi/2): above the smooth surface
    weights = 0.25 * math.pi * weights
    cos_tilt = np.linspace(0.0, 1.0, _TABLE)
    sin_tilt = np.sqrt(1.0 - cos_tilt ** 2)
    # n = (sin theta_d, 0, cos theta_d), w = (sin theta cos phi, sin theta sin phi, cos theta).
    a = sin_tilt[:, None] * np.sin(theta)[None, :]
    b = cos_tilt[:, None] * np.cos(theta)[None, :]
    cosine = _azimuth_integral(a, b) * (np.sin(theta) * weights)[None, :]
    g = shadowing(np.cos(theta)[None, :], cos_tilt[:, None])
    with np.errstate(invalid="ignore", divide="ignore"):
        factor = (cosine * g).sum(axis=1) / cosine.sum(axis=1)
    factor[~np.isfinite(factor)] = 0.0
    return cos_tilt, factor


def open_sky_factor(cos_tilt) -> np.ndarray:
    """The ratio, under an open uniform sky, of the irradiance with G to that without (both over
    the hemisphere of n above the smooth surface), for shading normals tilted by cos theta_d."""
    table_x, table_y = _factor_table()
    return np.interp(np.clip(np.asarray(cos_tilt, dtype=np.float64), 0.0, 1.0), table_x, table_y)
