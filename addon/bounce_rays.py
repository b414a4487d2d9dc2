"""The bounce pass's rays (pure numpy, no ``bpy``): fixed stratified direction sets, the closest
hits of a set of points along them (:func:`gather`: the cache's patch sides each ray sees, or the
radiance it brings back from the cache's smooth field) and the means over them.  The rays are the
same set in every point's frame, so neighbours see the same quadrature; see ``addon/bounce.py``
for the method.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import core
from .bounce_interpolation import tangent_frames
from .surface_integration import SurfacePoints

#: A texel's footprint points trace at most this many times GATHER_RAYS together: up to 2 x 2
#: points each traces GATHER_RAYS (addon/bounce.py), finer footprints share that many (:func:`rays_per_point`).
FOOTPRINT_RAY_SETS = 4
#: The fewest gather rays a footprint point traces.
FEWEST_POINT_RAYS = 16
#: Rays traced per closest-hit call (bounds the memory of a gather).
CHUNK_RAYS = 1 << 20

def cosine_directions(count: int) -> np.ndarray:
    """(count, 3) cosine-distributed directions about +z: a Fibonacci spiral on the unit disc
    lifted to the hemisphere (Malley), each with the same weight."""
    k = np.arange(count) + 0.5
    r = np.sqrt(k / count)
    phi = k * (math.pi * (3.0 - math.sqrt(5.0)))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - r * r, 0.0))])


def uniform_directions(count: int) -> np.ndarray:
    """(count, 3) directions uniform in solid angle over the hemisphere about +z (a Fibonacci
    lattice of equal-area cells), each with the weight 2 pi / count."""
    k = np.arange(count) + 0.5
    z = 1.0 - k / count
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = k * (math.pi * (3.0 - math.sqrt(5.0)))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def stratified_rays(count: int, stratum: int, strata: int, uniform: bool = False) -> np.ndarray:
    """(count, 3) directions about +z: with ``strata`` > 1 and ``stratum`` in [0, strata), every
    strata-th direction, from the stratum-th on, of the set of ``strata * count``
    (:func:`cosine_directions`, or with ``uniform`` :func:`uniform_directions`), so that the strata
    of a texel's footprint points together trace that set, strata times as fine as each one's
    (the texel's mean then has the quadrature error of strata x count rays at the cost of count
    per point); else the set of ``count`` itself."""
    directions = uniform_directions if uniform else cosine_directions
    if strata < 2 or stratum < 0:
        return directions(count)
    if stratum >= strata:
        raise ValueError(f"stratum {stratum} of {strata}")
    return directions(strata * count)[stratum::strata]


def rays_per_point(rays: int, strata: int) -> int:
    """Gather rays per point of a texel's footprint of ``strata`` points, ``rays`` per point up to
    :data:`FOOTPRINT_RAY_SETS` of them: finer footprints (for the direct light's sharp edges) share
    that many sets' rays, so that the texel's mean keeps their quadrature
    (:func:`stratified_rays`) and the gather costs what a 2 x 2 footprint's does."""
    if strata <= FOOTPRINT_RAY_SETS:
        return rays
    return max(rays * FOOTPRINT_RAY_SETS // strata, FEWEST_POINT_RAYS)


@dataclass
class Gather:
    """What a set of points sees along a fixed ray set: ``seen`` (P, R) the patch-side index
    (2 * node + side; side 1 the back) each ray hits, -1 where it carries nothing (a miss, or a
    ray below the point's face); or, gathered from a smooth field, ``radiance`` (P, R, 3) what each
    ray brings back; ``directions`` (P, R, 3) when kept."""

    seen: np.ndarray | None = None
    radiance: np.ndarray | None = None
    directions: np.ndarray | None = None
    #: (P, R) each ray's transmittance through partially transparent occluders (``screens``).
    weight: np.ndarray | None = None
    #: (P,) with ``field``: the distance to the nearest hit of each point's rays (inf: none hit).
    nearest: np.ndarray | None = None


def gather(scene, cache, origins: np.ndarray, normals: np.ndarray, faces: np.ndarray,
           local: np.ndarray, offset: float, threads=None, progress=None, keep_directions: bool = False,
           field: np.ndarray | None = None, fine=None, screens=()) -> Gather:
    """The patches seen from ``origins`` along ``local`` (R, 3) directions about each unit normal
    (``normals``); ``faces`` the points' face normals (rays below the face carry nothing).  With
    ``field`` ((2V, 3): :meth:`SurfaceCache.smooth`), the radiance each ray brings back from it
    instead, plus ``fine`` ((Refinement, its smooth correction field)) where the cache was refined.
    ``screens``: (core Scene, transmittance) of each partially transparent planar occluder (not in
    ``scene``): a hit behind one brings its light times that transmittance (``weight`` in the
    result without ``field``), as the direct part's visibility takes it (addon/transparency.py).
    ``progress(rays_done)`` returning False raises ``core.Cancelled``."""
    count, rays = len(origins), len(local)
    seen = np.full((count, rays), -1, np.int64) if field is None else None
    weight = np.ones((count, rays)) if field is None and screens else None
    radiance = np.zeros((count, rays, 3)) if field is not None else None
    nearest = np.full(count, np.inf) if field is not None else None
    kept = np.zeros((count, rays, 3)) if keep_directions else None
    frames = np.stack([*tangent_frames(normals), normals], axis=1)     # (P, 3, 3): rows t, s, n
    start = origins + offset * faces
    step = max(1, CHUNK_RAYS // max(rays, 1))
    for lo in range(0, count, step):
        hi = min(count, lo + step)
        d = np.ascontiguousarray(np.tensordot(local, frames[lo:hi], axes=([1], [1])).transpose(1, 0, 2))  # (P, R, 3)
        if kept is not None:
            kept[lo:hi] = d
        above = (np.einsum("prj,pj->pr", d, faces[lo:hi]) > 0.0).ravel()
        flat = d.reshape(-1, 3)
        o = np.broadcast_to(start[lo:hi, None, :], d.shape).reshape(-1, 3)
        hits = scene.closest_hits(o, flat, threads=threads)
        tri = hits["triangle"]
        hit = np.flatnonzero((tri >= 0) & above)
        tri_hit = tri[hit]
        back = np.einsum("rj,rj->r", flat[hit], cache.normal[cache.first[tri_hit]]) > 0.0
        through = np.ones(len(hit))
        for screen, transmittance in screens:
            crossed = screen.closest_hits(o[hit], flat[hit], threads=threads)
            through[(crossed["triangle"] >= 0) & (crossed["distance"] < hits["distance"][hit])] *= transmittance
        if field is None:
            node = np.full(len(tri), -1, np.int64)
            node[hit] = 2 * cache.nodes_at(tri_hit, hits["barycentric"][hit]) + back
            seen[lo:hi] = node.reshape(hi - lo, rays)
            if weight is not None:
                block_weight = np.ones(len(tri))
                block_weight[hit] = through
                weight[lo:hi] = block_weight.reshape(hi - lo, rays)
        else:
            around, share = cache.vertices_at(tri_hit, hits["barycentric"][hit])
            block = np.zeros((len(tri), 3))
            block[hit] = np.einsum("hk,hkc->hc", share, field[2 * around + back[:, None]])
            if fine is not None:
                refined, correction = fine
                block[hit] += refined.correction(tri_hit, hits["barycentric"][hit], back, correction)
                np.maximum(block, 0.0, out=block)
            if screens:
                block[hit] *= through[:, None]
            radiance[lo:hi] = block.reshape(hi - lo, rays, 3)
            distance = np.full(len(tri), np.inf)
            distance[hit] = hits["distance"][hit]
            nearest[lo:hi] = distance.reshape(hi - lo, rays).min(axis=1)
        if progress is not None and progress(hi * rays) is False:
            raise core.Cancelled("cancelled during the bounce pass")
    return Gather(seen, radiance, kept, weight, nearest)


def mean_seen(seen: np.ndarray, radiosity: np.ndarray, weight: np.ndarray | None = None) -> np.ndarray:
    """(P, 3) the mean over each row of ``seen`` of ``radiosity`` (2C, 3) (nothing where -1), each
    ray's times its ``weight`` (P, R) where given."""
    padded = np.vstack([radiosity, np.zeros((1, 3))])
    total = np.zeros((len(seen), 3))
    for c in range(3):
        total[:, c] = (padded[:, c][seen] if weight is None else padded[:, c][seen] * weight).sum(axis=1)
    return total / max(seen.shape[1], 1)


def hidden_sides(seen: np.ndarray) -> np.ndarray:
    """(P,) bool: the rows of ``seen`` (:attr:`Gather.seen` from the cache's own patch sides) whose
    every ray hits the back of a face: sides shut inside a closed solid (the ground inside a model
    sunk into it, the inner side of a closed mesh), which nothing outside it sees."""
    return np.all((seen >= 0) & (seen % 2 == 1), axis=1)


def gather_frames(points: SurfacePoints) -> tuple[np.ndarray, np.ndarray]:
    """(unit shading normals, face normals) of ``points`` as the gather uses them (a point
    without a usable face normal: its shading normal)."""
    normals = _unit(points.normal)
    faces = points.geometric_normal
    return normals, np.where(np.einsum("qj,qj->q", faces, faces)[:, None] > 0.5, faces, normals)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)
