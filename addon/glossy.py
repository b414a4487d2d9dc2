"""Glossy shading from the SH of visibility-masked radiance (numpy only, no ``bpy``).

The ``glossy`` output is what Cycles' Glossy bake writes with pass filter Direct and no Color for a
Glossy BSDF of distribution GGX and a white colour (``F = 1``), at the material's roughness:

    glossy = integral of L V H f(omega, n) cos(theta) d omega,   f cos = D(h) / (4 (1 + Lambda(omega)))

with alpha = roughness^2 (Blender's mapping), D and Lambda Cycles' isotropic GGX (height-correlated
Smith), and the view direction along the shading normal n: Cycles bakes each point as seen from
P + N looking along -N (``integrator/init_from_bake.h`` without *view from camera*; measured in
``tests/test_cycles_conventions.py``). Seen from n the lobe is zonal about n: g(t), t = n . omega.

SH shading (the paper's glossy path). H is part of the SH already (``sh`` integrates L V H Y_lm),
so the kernel only has to match g on t in [0, 1]: q_N, the least-squares polynomial of degree
N - 1 to g over the hemisphere (uniform in solid angle, i.e. in t), shades exactly with N bands,

    glossy ~ sum_l q_l sum_m Y_lm(n) sh_lm,   q_l = 2 pi * integral_-1^1 q_N(t) P_l(t) dt,

and a Phong lobe t^s with an integer s is exact with s + 2 bands.  (Free below the horizon, q_N
grows there with N: its Legendre coefficients reach 1e5 at 10 bands and 1e9 at 16, so rounding in
the sum over bands is 1e-6 of the result at 16 bands, far below the kernel's own error.)  A material
takes the fewest
bands whose kernel is within ``KERNEL_TOLERANCE`` of g (relative L2 over the hemisphere,
``kernel_error``): roughness 0.8 and up needs band 1 only and costs what irradiance costs.  The
tolerance was set from the error against Cycles' Glossy bake on a calibration model (Suzanne under
the sunset HDRI: the rule's orders 3 at roughness 0.7 and 10 at 0.4 give 1.6 % and 2.4 % relative
RMSE, where orders 2 and 8 give 5.8 % and 2.9 %), and checked on a held-out one (Spot: 1.2 % and
1.7 %); ``python3 build.py bench glossy`` measures every order, docs/glossy.md has the tables.
"""
from __future__ import annotations

import math
from functools import lru_cache, cache

import numpy as np

from . import spherical_harmonics as sh

#: Relative L2 error of the band-limited kernel a material's order must reach (see docs/glossy.md).
KERNEL_TOLERANCE = 0.08
#: The most bands a glossy material gets (the core's limit).
MAX_BANDS = 16
_NODES = 512  # Gauss-Legendre nodes on [0, 1] for the fits (the lobe is smooth for alpha >= 0.0025)


def _check_roughness(roughness: float) -> float:
    value = float(roughness)
    if not (0.0 <= value <= 1.0):
        raise ValueError(f"roughness must be in [0, 1], got {roughness!r}")
    return value


def lobe(t, roughness: float) -> np.ndarray:
    """g(t) = f cos for view along n: D(h) / (4 (1 + Lambda)), t = n . omega in (0, 1]."""
    alpha = max(_check_roughness(roughness) ** 2, 1e-4)
    a2 = alpha * alpha
    t = np.asarray(t, dtype=np.float64)
    cos_h2 = 0.5 * (1.0 + t)                     # h = normalize(omega + n)
    d = a2 / (math.pi * (cos_h2 * (a2 - 1.0) + 1.0) ** 2)
    tan2 = (1.0 - t * t) / np.maximum(t * t, 1e-300)
    smith = 0.5 * (-1.0 + np.sqrt(1.0 + a2 * tan2))  # Lambda(omega); Lambda(n) = 0
    return np.where(t > 0.0, d / (4.0 * (1.0 + smith)), 0.0)


@cache
def _nodes():
    x, w = np.polynomial.legendre.leggauss(_NODES)
    return 0.5 * (x + 1.0), 0.5 * w


@lru_cache(maxsize=4096)
def _fit(roughness: float, bands: int) -> tuple[tuple[float, ...], float]:
    """(Legendre coefficients on [-1, 1] of q_N, relative L2 error of q_N over the hemisphere)."""
    t, w = _nodes()
    g = lobe(t, roughness)
    basis = np.polynomial.legendre.legvander(2.0 * t - 1.0, bands - 1)  # shifted Legendre on [0, 1]
    root = np.sqrt(w)
    shifted, *_ = np.linalg.lstsq(basis * root[:, None], g * root, rcond=None)
    q = basis @ shifted
    error = math.sqrt(float(np.sum(w * (g - q) ** 2)) / float(np.sum(w * g * g)))
    standard = np.polynomial.Legendre(shifted, domain=[0.0, 1.0]).convert(domain=[-1.0, 1.0]).coef
    return tuple(np.pad(standard, (0, bands - len(standard)))), error


def kernel_coefficients(roughness: float, bands: int) -> np.ndarray:
    """q_l for l < bands: glossy = sum_l q_l sum_m Y_lm(n) sh_lm."""
    legendre, _ = _fit(_check_roughness(roughness), int(bands))
    return np.array([4.0 * math.pi / (2 * b + 1) * c for b, c in enumerate(legendre)])


def kernel_error(roughness: float, bands: int) -> float:
    """Relative L2 error over the hemisphere of the lobe's best N-band kernel."""
    return _fit(_check_roughness(roughness), int(bands))[1]


def bands_for(roughness: float, tolerance: float = KERNEL_TOLERANCE) -> int:
    """The fewest bands (2 .. MAX_BANDS) whose kernel is within `tolerance`; MAX_BANDS if none is."""
    for bands in range(2, MAX_BANDS + 1):
        if kernel_error(roughness, bands) <= tolerance:
            return bands
    return MAX_BANDS


def shade(sh_radiance: np.ndarray, normals: np.ndarray, roughness: np.ndarray, bands: np.ndarray) -> np.ndarray:
    """The glossy output (Q, 3) from the SH of L V H (Q, 3, >= max(bands)^2), per point its
    roughness and bands."""
    out = np.zeros(sh_radiance.shape[:2])
    roughness, bands = np.asarray(roughness, np.float64), np.asarray(bands, np.int64)
    for key in sorted(set(zip(roughness.tolist(), bands.tolist()))):
        rows = np.flatnonzero((roughness == key[0]) & (bands == key[1]))
        n = int(key[1])
        q = kernel_coefficients(key[0], n)
        per_coefficient = np.repeat(q, [2 * b + 1 for b in range(n)])       # q_l for every (l, m)
        y = sh.evaluate(n, normals[rows]) * per_coefficient[None, :]
        out[rows] = np.einsum("qk,qck->qc", y, sh_radiance[rows, :, :n * n])
    return out
