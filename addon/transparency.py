"""Occluders of constant partial transparency, integrated exactly with binary visibility (pure
numpy, no ``bpy``).

Measured with bpy 5.0.1 (a 1.5 m quad 0.3 m above a ground plane, AO and Diffuse direct alike):
a surface of alpha a lets 1 - a of the light through, and the transmittances of the surfaces a
direction crosses multiply: under the quad AO is 0.1265 opaque, 1.0 at alpha 0, 0.5632 at 0.5 and
0.7816 at 0.25, which is 0.1265 + (1 - 0.1265) (1 - a) to four decimals; a Mix Shader of a
Principled BSDF and a Transparent BSDF at factor 0.5 gives the same 0.5632.

The core's visibility is binary.  A *planar* occluder (all its faces in one plane) is crossed at
most once by any direction, so with transmittance t its share of the visibility is t + (1 - t)
[not crossed]; for occluders P_1 .. P_k of transmittances t_i the product over them expands into
2^k binary visibilities, each of the opaque occluders together with a subset S of the P_i:

    V = sum over S of  prod_{i in S} (1 - t_i) prod_{i not in S} t_i  x  V(opaque + S)

Every output is linear in the visibility (through the core's moments), so a bake integrates the
2^k occluder sets and sums the moments with these weights: exact, and noise-free.  A partially
transparent occluder that is not planar (a direction may cross it twice, or a varying number of
times) has no such expansion over binary visibilities; nor do more than MAX_PARTIAL occluders
(the passes double with each).  Those raise NotImplementedError with the material's name.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

#: The most partially transparent occluders a bake takes (2^k passes of the core).
MAX_PARTIAL = 3
#: How far from their plane (relative to the occluder's size) a planar occluder's vertices may lie.
PLANAR_TOLERANCE = 1e-6


@dataclass(frozen=True)
class PartialOccluder:
    """A planar occluder of constant transmittance ``transmittance`` (1 - alpha), in (0, 1)."""

    name: str                   # what the plan calls it: the material and the object
    vertices: np.ndarray        # (N, 3) float64, world space
    triangles: np.ndarray       # (M, 3) int64
    transmittance: float


@dataclass(frozen=True)
class OccluderSet:
    """What occludes: opaque triangles (cut-out geometry included) and partial occluders."""

    vertices: np.ndarray
    triangles: np.ndarray
    partial: tuple[PartialOccluder, ...] = ()

    def combinations(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(weight, vertices, triangles) of each binary occluder set whose visibilities, summed
        with these weights, give the transparent visibility (one set, weight 1, without partial
        occluders).  Sets of weight 0 are left out."""
        if len(self.partial) > MAX_PARTIAL:
            names = ", ".join(p.name for p in self.partial)
            raise NotImplementedError(
                f"{len(self.partial)} partially transparent occluders ({names}): a bake takes at most "
                f"{MAX_PARTIAL} (each doubles the core's passes); make some of them opaque (alpha 1) or fully "
                "transparent, or bake with Transparency: Opaque")
        out = []
        for chosen in itertools.product((False, True), repeat=len(self.partial)):
            weight = 1.0
            pieces_v, pieces_t, offset = [self.vertices], [self.triangles], len(self.vertices)
            for take, occluder in zip(chosen, self.partial):
                weight *= (1.0 - occluder.transmittance) if take else occluder.transmittance
                if take:
                    pieces_v.append(occluder.vertices)
                    pieces_t.append(occluder.triangles + offset)
                    offset += len(occluder.vertices)
            if weight > 0.0:   # the opaque set alone is the arrays themselves (a sculpt's: 58 MB a copy)
                out.append((weight, *(np.concatenate(p) if len(p) > 1 else p[0] for p in (pieces_v, pieces_t))))
        return out

    @property
    def passes(self) -> int:
        """Occluder sets the core integrates (2^k for k partial occluders)."""
        return 2 ** len(self.partial)


def is_planar(vertices, triangles) -> bool:
    """Whether every vertex used by ``triangles`` lies in the plane of the largest of them (within
    PLANAR_TOLERANCE of the occluder's size)."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    if len(t) == 0:
        return True
    corners = v[t]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    areas = np.linalg.norm(normals, axis=1)
    largest = int(np.argmax(areas))
    if areas[largest] == 0.0:
        return True
    normal = normals[largest] / areas[largest]
    used = v[np.unique(t)]
    size = float(np.linalg.norm(used.max(axis=0) - used.min(axis=0)))
    distance = np.abs((used - corners[largest, 0]) @ normal)
    return bool(distance.max() <= PLANAR_TOLERANCE * max(size, 1e-300))
