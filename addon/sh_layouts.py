"""Radiance SH in the layouts engines load (numpy only, no ``bpy``): ``--sh-layout``.

Our ``sh`` is Sloan's real SH (Condon-Shortley phase) of the visible radiance L V H in Blender's
world axes. A layout expresses it in an engine's axes, coefficient order and normalisation:

- ``SLOAN`` (default): as the core computes it: ``L00 L1m1 L10 L11 L2m2 ...`` of any order.
- ``UNITY``: ``UnityEngine.Rendering.SphericalHarmonicsL2`` (order 3), ``sh[rgb, i]`` as channels
  ``C0 .. C8``, i in Sloan's order, holding ``c_i L_i`` with Unity's normalisation constants
  c = (A_l / pi) k_i (A_l = pi, 2 pi / 3, pi / 4 the clamped cosine's convolution, k_i Sloan's
  constants with their signs: 0.282095, -0.325735, 0.325735, -0.325735, 0.273137, -0.273137,
  0.078848, -0.273137, 0.136569), so that Unity's shader evaluation (ShadeSH9 / SampleSH9:
  unity_SHAr = (C3, C1, C2, C0 - C6), SHB = (C4, C5, 3 C6, C7), SHC = C8, dotted with (n, 1),
  (xy, yz, zz, xz) and x^2 - y^2) is E / pi. Axes: Unity (x, y, z) = Blender (-x, z, -y), where
  Unity's FBX importer and glTFast put a scene Blender exports with its default axes.
- ``UNREAL``: ``FSHVectorRGB3`` (order 3), ``V0 .. V8`` = Sloan's coefficients themselves (Unreal's
  SHBasisFunction3 has the same constants and signs); the shader's
  ``DotSH3(SH, CalcDiffuseTransferSH3(N, 1)) / PI`` is E / pi. Axes: Unreal (x, y, z) = Blender
  (x, -y, z) (its FBX and glTF importers); scene units do not enter radiance.
- ``GODOT``: the four layers of a ``LightmapGI`` lightmap with directional (SH) data (order 2), as
  Godot 4.3+ packs them: ``L0`` (RGB, linear), and ``L1n1 L1_0 L1p1`` packed into [0, 1] as
  ``0.5 + c / (8 L0)``; the shader reads ``d = (p - 0.5) * 2`` and lights with
  ``L0 + 4 L0 (d_n1 n.y + d_0 n.z + d_p1 n.x)`` (exposure normalisation 1). Axes: Godot (x, y, z) =
  Blender (x, z, -y) (its glTF and .blend importers).

At the bake normal n the engine's evaluation equals our irradiance (E / pi, what Cycles' Diffuse
bake writes) exactly. L V H has the surface's horizon in it, which the engines' clamped-cosine
convolution truncated at L2 (or L1) does not reproduce; the difference at n (at most 0.094 of the
visible radiance's integral over pi for L2) goes into the first coefficient, so the engine renders
what Cycles bakes on the surface and keeps its own directional response around it (Unity, Unreal:
the other coefficients are the engine's own; Godot: L1 carries the vector irradiance v scaled by
s = 4 E / (max |v_k| + 4 E) <= 0.87 so the packing never clips, L0 = (1 - s) E / pi).
"""
from __future__ import annotations

import math
from functools import cache

import numpy as np

from . import spherical_harmonics as sh

LAYOUTS = ("SLOAN", "UNITY", "UNREAL", "GODOT")
DEFAULT = "SLOAN"
#: The order (bands) each engine layout holds.
BANDS = {"UNITY": 3, "UNREAL": 3, "GODOT": 2}
#: Blender world directions -> the engine's (rows).
AXES = {
    "SLOAN": np.eye(3),
    "UNITY": np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "UNREAL": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]),
    "GODOT": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
}
#: The clamped cosine's convolution factors A_l (Ramamoorthi and Hanrahan).
COSINE = (math.pi, 2.0 * math.pi / 3.0, math.pi / 4.0)
#: The label of the first (mean) coefficient of each layout.
MEAN_LABEL = {"SLOAN": "L00", "UNITY": "C0", "UNREAL": "V0", "GODOT": "L0"}
GODOT_LABELS = ("L0", "L1n1", "L1_0", "L1p1")


def check(layout: str, bands: int) -> str:
    """The layout, if it holds `bands` bands; ValueError saying which order it needs otherwise."""
    if layout not in LAYOUTS:
        raise ValueError(f"sh_layout must be one of {LAYOUTS}, got {layout!r}")
    if layout in BANDS and bands != BANDS[layout]:
        raise ValueError(f"sh_layout {layout} holds SH of order {BANDS[layout]} (bands 0-{BANDS[layout] - 1}); "
                         f"set the SH order to {BANDS[layout]}, got {bands}")
    return layout


def labels(layout: str, bands: int) -> tuple[str, ...]:
    """The coefficient labels of a layout (the OpenEXR channels after the colour)."""
    if layout == "UNITY":
        return tuple(f"C{i}" for i in range(9))
    if layout == "UNREAL":
        return tuple(f"V{i}" for i in range(9))
    if layout == "GODOT":
        return GODOT_LABELS
    return tuple(f"L{band}{'m' if m < 0 else ''}{abs(m)}" for band in range(bands) for m in range(-band, band + 1))


@cache
def _band_matrices(layout: str, bands: int) -> tuple[np.ndarray, ...]:
    """Per band l the matrix R with Y_l(M x) = R Y_l(x) for the layout's axes M (an orthogonal
    map, reflections included): by a quadrature exact for the degree-2l products."""
    directions, weights = sh.sphere_rule(2 * bands)
    here = sh.evaluate(bands, directions)
    there = sh.evaluate(bands, directions @ AXES[layout].T)
    matrices = []
    for band in range(bands):
        part = slice(band * band, (band + 1) * (band + 1))
        matrix = np.einsum("p,pa,pb->ab", weights, there[:, part], here[:, part])
        matrix[np.abs(matrix) < 1e-13] = 0.0
        matrices.append(matrix)
    return tuple(matrices)


def to_axes(values: np.ndarray, layout: str) -> np.ndarray:
    """SH (..., B^2) of a function of Blender directions -> those of the same function of the
    layout's directions."""
    bands = int(math.isqrt(values.shape[-1]))
    out = np.empty_like(values)
    for band, matrix in enumerate(_band_matrices(layout, bands)):
        part = slice(band * band, (band + 1) * (band + 1))
        out[..., part] = values[..., part] @ matrix.T
    return out


def irradiance(values: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """E (Q, 3) at the normals from SH of L V H (band 1: E = (4 pi / 3) sum_m L_1m Y_1m(n), exact)."""
    y = sh.evaluate(2, normals)
    return (4.0 * math.pi / 3.0) * np.einsum("qk,qck->qc", y[:, 1:4], values[..., 1:4])


def convert(values: np.ndarray, layout: str, normals: np.ndarray) -> np.ndarray:
    """Our SH (Q, 3, B^2) at shade points of unit normals (Q, 3, Blender axes) -> the layout's
    values (Q, 3, len(labels))."""
    if layout == "SLOAN":
        return values
    check(layout, int(math.isqrt(values.shape[-1])))
    engine = to_axes(values, layout)
    n = normals @ AXES[layout].T
    exact = irradiance(values, normals)                                         # E at the bake normal
    if layout == "GODOT":
        return _godot(engine, n, exact)
    y = sh.evaluate(3, n)
    factors = np.repeat(COSINE, [1, 3, 5])
    evaluated = np.einsum("k,qk,qck->qc", factors, y, engine)                   # the engine's E at n
    if layout == "UNREAL":
        out = engine.copy()
        out[..., 0] += (exact - evaluated) / (COSINE[0] * sh.evaluate(1, n)[:, :1])
        return out
    # Unity: c_i L_i, c_i = (A_l / pi) k_i with k_i = Y_i / its polynomial (Sloan's constants).
    constants = np.array([0.5 / math.sqrt(math.pi), -math.sqrt(3 / (4 * math.pi)), math.sqrt(3 / (4 * math.pi)),
                          -math.sqrt(3 / (4 * math.pi)), 0.5 * math.sqrt(15 / math.pi),
                          -0.5 * math.sqrt(15 / math.pi), 0.25 * math.sqrt(5 / math.pi),
                          -0.5 * math.sqrt(15 / math.pi), 0.25 * math.sqrt(15 / math.pi)])
    out = engine * (factors / math.pi * constants)
    out[..., 0] += (exact - evaluated) / math.pi
    return out


def _godot(engine: np.ndarray, n: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """Godot's packed L1 (Q, 3, 4) from band-0/1 SH in Godot's axes, exact at the normals."""
    # The vector irradiance v (Godot axes): band 1 is SH_Y1 (-y, z, -x) of it.
    k1 = math.sqrt(3.0 / (4.0 * math.pi))
    v = np.stack([-engine[..., 3], -engine[..., 1], engine[..., 2]], axis=-1) / k1     # (Q, 3, xyz)
    e = np.maximum(exact, 0.0)
    largest = np.abs(v).max(axis=-1)
    s = np.divide(4.0 * e, largest + 4.0 * e, out=np.zeros_like(e), where=(largest + 4.0 * e) > 0)
    base = (1.0 - s) * e / math.pi                                                      # L0
    direction = (s[..., None] * v / math.pi)[..., [1, 2, 0]]                            # (n.y, n.z, n.x) terms
    packed = np.where(base[..., None] > 0, direction / (8.0 * np.where(base > 0, base, 1.0)[..., None]),
                      direction) + 0.5
    return np.concatenate([base[..., None], np.clip(packed, 0.0, 1.0)], axis=-1)
