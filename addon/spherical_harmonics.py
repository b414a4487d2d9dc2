"""Real spherical harmonics of any band, as the core integrates them (numpy only, no ``bpy``).

Convention (Sloan's "Stupid SH tricks", as ``sh1``): bands l = 0 .. bands-1, per band m = -l .. l
at index l (l + 1) + m, orthonormal over the sphere, the Condon-Shortley phase included:
``Y_l0 = K_l0 P_l^0(z)``, ``Y_lm = sqrt2 K_lm P_l^m(z) cos(m phi)``, ``Y_l-m = sqrt2 K_lm
P_l^m(z) sin(m phi)`` (m > 0), K_lm = sqrt((2l + 1) / (4 pi) (l - m)! / (l + m)!), so Y1-1 =
-0.4886 y, Y10 = 0.4886 z, Y11 = -0.4886 x, Y2-2 = 1.0925 xy, Y21 = -1.0925 xz, Y22 = 0.5463
(x^2 - y^2).  The C++ core (``native/src/sh_basis.h``) states the same.

Besides evaluation: the Funk-Hecke factors of a hemisphere, and the product with the cosine
``n . omega`` (``cosine_product``: the bands of ``integral of V H cos Y_lm`` from those of
``integral of V H Y_lm`` one band higher, exactly, since ``omega_k Y_lm`` is a polynomial of degree
l + 1 on the sphere).
"""
from __future__ import annotations

import math
from functools import cache

import numpy as np

MAX_BANDS = 16  # the core's kMaxShBands


def count(bands: int) -> int:
    """Coefficients of bands 0 .. bands-1."""
    return bands * bands


def index(l: int, m: int) -> int:  # noqa: E741 (l is the band, as everywhere in SH)
    """Index of (l, m) in a band-major vector."""
    return l * (l + 1) + m


def normalisation(l: int, m: int) -> float:  # noqa: E741
    """K_lm (m >= 0)."""
    return math.sqrt((2 * l + 1) / (4 * math.pi) * math.factorial(l - m) / math.factorial(l + m))


def evaluate(bands: int, directions) -> np.ndarray:
    """The real SH of bands 0 .. bands-1 at unit directions (..., 3): (..., bands^2)."""
    d = np.asarray(directions, dtype=np.float64)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    out = np.empty(d.shape[:-1] + (bands * bands,))
    re, im = np.ones_like(x), np.zeros_like(x)
    pmm = 1.0
    for m in range(bands):
        if m > 0:
            re, im = x * re - y * im, x * im + y * re
            pmm *= -(2 * m - 1)
        below, current = np.zeros_like(z), np.full_like(z, pmm)
        for l in range(m, bands):  # noqa: E741
            if l == m + 1:
                below, current = current, (2 * m + 1) * z * pmm
            elif l > m + 1:
                below, current = current, ((2 * l - 1) * z * current - (l + m - 1) * below) / (l - m)
            k = normalisation(l, m)
            if m == 0:
                out[..., index(l, 0)] = k * current
            else:
                out[..., index(l, m)] = math.sqrt(2.0) * k * current * re
                out[..., index(l, -m)] = math.sqrt(2.0) * k * current * im
    return out


def legendre_at_zero(n: int) -> float:
    """P_n(0)."""
    if n % 2:
        return 0.0
    value = 1.0
    for k in range(2, n + 1, 2):
        value *= -(k - 1) / k
    return value


def hemisphere_factor(l: int) -> float:  # noqa: E741
    """2 pi * integral_0^1 P_l(t) dt: the integral of Y_lm over the hemisphere of n is this times Y_lm(n)."""
    if l == 0:
        return 2.0 * math.pi
    return 2.0 * math.pi * (legendre_at_zero(l - 1) - legendre_at_zero(l + 1)) / (2 * l + 1)


def band_of(coefficient_index: int) -> int:
    return int(math.isqrt(coefficient_index))


@cache
def sphere_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions (P, 3) and weights (P,) integrating polynomials of degree <= `degree` over the
    sphere exactly: Gauss-Legendre in z times equally spaced azimuths."""
    n = degree // 2 + 1
    z, wz = np.polynomial.legendre.leggauss(n)
    phi = 2.0 * math.pi * (np.arange(2 * n) + 0.5) / (2 * n)
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    s = np.sqrt(1.0 - zz * zz)
    directions = np.stack([s * np.cos(pp), s * np.sin(pp), zz], axis=-1).reshape(-1, 3)
    weights = np.repeat(wz * (math.pi / n), 2 * n)
    return directions, weights


@cache
def _cosine_tensors(bands: int) -> np.ndarray:
    """G[k, a, b] = integral over the sphere of omega_k Y_a Y_b, a < bands^2, b < (bands + 1)^2."""
    directions, weights = sphere_rule(2 * bands + 1)
    low = evaluate(bands, directions)
    high = evaluate(bands + 1, directions)
    tensors = np.einsum("p,pk,pa,pb->kab", weights, directions, low, high)
    tensors[np.abs(tensors) < 1e-14] = 0.0
    tensors.setflags(write=False)
    return tensors


def cosine_product(coefficients: np.ndarray, normals: np.ndarray, bands: int) -> np.ndarray:
    """The bands 0 .. bands-1 of f(omega) (n . omega) from the bands 0 .. bands of f.

    ``coefficients`` (Q, (bands + 1)^2), ``normals`` (Q, 3) unit: (Q, bands^2). Exact: omega_k Y_a
    lies in the span of the bands up to band(a) + 1."""
    g = _cosine_tensors(bands)
    return np.einsum("qk,kab,qb->qa", normals, g, coefficients[:, :(bands + 1) ** 2])
