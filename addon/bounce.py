"""Bounced (indirect diffuse) light for the radiance outputs (pure numpy, no ``bpy``).

The bake's direct light stays the core's exact, noise-free integral; this module adds the light
that reached other surfaces first and was scattered on by their albedo, over ``bounces`` bounces
(Cycles' diffuse bounce limit: the paths of the Diffuse bake with Direct + Indirect that scatter
at most that many times before the shade point).

Method:

1. A **surface cache** over every occluder triangle: each triangle is cut into n x n equal
   sub-triangles by a barycentric grid (n from its longest edge and the cache spacing, chosen from
   the scene's surface area and :data:`CACHE_NODES`); a node at each sub-triangle's centroid holds
   the patch's value, on both sides of the face (front: the side its normal points to).
2. The **direct light** at every node and side, E/pi as the bake's own (the world and the lamps,
   visibility from the contour edges), by the caller's ``direct(points)``; where it has edges
   sharper than a patch (a sun's patch on a wall), the patches are **refined** into 4 x 4 children
   with their own direct light, which the final gather reads as a continuous correction
   (``addon/bounce_refinement.py``): a floor's texel beside a sunlit wall sees the wall's sun patch
   as sharp as it is.  Where another surface hovers within a patch's size over a refined patch (a
   model resting on the ground), its triangle's children are 16 times finer still: the light under
   the model falls off within centimetres, and the model's underside sees only that.
3. A **gather**: from each node, a fixed set of stratified cosine-weighted directions (a Fibonacci
   spiral on the unit disc lifted to the hemisphere: equal weights, no randomness), the same set
   in every node's frame so that neighbours see the same quadrature (no noise, no banding between
   neighbours); each ray's closest hit (``core.Scene.closest_hits``) names the patch it sees, and
   which side.  The hits are found once; every bounce is then a sparse average of the patches'
   radiosity, B = albedo x (E/pi), so the iterations cost next to nothing.
4. The **final gather** at the shade points: the same kind of ray set in each shade point's
   shading frame (uniform in solid angle when vector irradiance or SH is asked for, whose
   integrands have no cosine), rays below the point's face carrying nothing, as the direct part.
   It reads a continuous field: the patches' radiosity averaged onto the grid's vertices and
   interpolated linearly within each patch, so that a ray sliding over a patch boundary changes
   nothing abruptly (no patch-sized steps in the result).  The n x n points of a texel's footprint
   (``SurfacePoints.stratum``) each trace an interleaved share of a set n^2 times as fine
   (``bounce_rays.stratified_rays``): the texel's mean has that set's quadrature error at the cost of
   :data:`GATHER_RAYS` per point (the error's high-frequency part is that quadrature's); footprints
   finer than 2 x 2 share the rays of 2 x 2 (``bounce_rays.rays_per_point``: 4 x 4 points of 128 rays each),
   so a footprint fine enough for the direct light's sharp edges costs the gather nothing more.
   The smooth field leaves out patch sides shut inside a solid (every ray of the cache's gather
   from them hits the back of a face) at vertices that also have visible ones: where the ground
   runs into a model sunk into it, the dark patches inside would darken the visible ground along
   the line over a patch's width, and the model's lowest texels see that ground at close range.

Indirect E/pi = (1/pi) int L cos = the mean of the radiance seen along cosine-distributed rays,
and the radiance leaving a diffuse patch is albedo x E/pi, so the bounce is a plain mean.  The
world seen along a ray that misses is direct light, already in the result; so is an emitter's
emission (the lamps code integrates emissive faces).  Deterministic: the rays, the hits and
every sum are fixed by the geometry; the core's queries are thread-count independent.
"""
from __future__ import annotations

import math
import time
import contextlib
import dataclasses
from dataclasses import dataclass, field

import numpy as np

from . import core
from . import spherical_harmonics
from . import bounce_grid as grid
from . import bounce_refinement
from .bounce_grid import patch_vertices, sub_triangle_barycentrics
from . import bounce_interpolation
from .bounce_interpolation import interpolation
from .surface_integration import SurfacePoints
from .bounce_rays import (CHUNK_RAYS, cosine_directions, gather, gather_frames, hidden_sides, mean_seen, rays_per_point,
                          stratified_rays)

#: Outputs that bounced light is added to (the diffuse radiance outputs).
BOUNCED_OUTPUTS = ("irradiance", "vector_irradiance", "sh1", "sh")
#: About this many cache nodes (per side) over the whole scene; each triangle has one at least.
CACHE_NODES = 20000
#: Most sub-triangles along a triangle's edge.
MAX_LEVEL = 64
#: Rays per cache node for the bounces between surfaces, and per shade point for the last one.
CACHE_RAYS = 256
GATHER_RAYS = 512
#: The last bounce gathers at one shade point per cube of this share of the cache's spacing (and
#: is interpolated to the others), unless that leaves more than SPARSE_SHARE of the points.
SPARSE_SPACING = 0.35
SPARSE_SHARE = 0.6
#: Rays per patch side that find the sides shut inside a solid when no bounce between patches
#: traces the cache's own rays (one bounce).
HIDDEN_PROBE_RAYS = 64
#: And per side of a refinement's child beside such sides (``BounceSolver._hidden_children``).
CHILD_PROBE_RAYS = 16
#: A bake gathers sparsely only from this many shade points on (below, every point gathers itself,
#: as the regression scenes against Cycles are measured): the interpolation is not exact (the demo
#: at 512^2: 3.5 % relative RMSE against every point's gather, docs/production.md), but it is what
#: makes a 4k-8k map with bounces affordable (at 4096^2: 1/19 of the gathers).
SPARSE_MIN_POINTS = 1 << 21
#: A representative's values reach at most this share of the distance to the nearest surface its
#: rays hit (the field changes on that scale, as in irradiance caching's radius from the distance to
#: the surroundings; a point under a box resting on the ground takes nothing from the light beside
#: it), and at most the kernel's radius.
SPARSE_REACH = 1.0
#: The key of that distance among a gather's results.
REACH = "reach"
#: The core's resolution for the cache's direct light (at most the bake's).
CACHE_RESOLUTION = 96
#: Rays start this fraction of the scene's extent off their face (the face's own hit excluded).
RAY_OFFSET = 1e-6
#: Bounces where neither the bake nor Cycles says (Cycles' own default diffuse bounce limit).
DEFAULT_BOUNCES = 4
#: Closest-hit rays per second per thread, measured on a 4k-triangle sphere on these 2-core machines
#: (1.3 M/s); the plan's expected time.
RAYS_PER_SECOND = 1.3e6
#: The final gather's rays per second per thread: each hit also reads the smooth field and the
#: refinement's correction, so a ray costs about twice a cache ray where many miss (bounce_overhang's
#: model: 0.6 M/s against the cache's 1.2 M/s in the same bake) and more in a closed room, where every
#: ray hits (bounce_room: 0.32 against 1.17 M/s).  The demo's bake (303,793 points, open) took 148 s,
#: which 1.3 M/s for both had put at 75 s.
GATHER_RAYS_PER_SECOND = 0.6e6
#: Wall seconds per shade point of the last bounce where it is interpolated from representatives
#: (SPARSE_MIN_POINTS or more): their gather, the spread (numpy) and the own gathers of points no
#: representative covers.  The demo at 4096^2 on 2 threads under load 4-7: 8.3 + 420.7 s for
#: 4,919,074 points (docs/production.md); every point gathering itself was 5x that.
SPARSE_SECONDS_PER_POINT = 8.7e-5
#: The bounce pass's expected error, as measured against Cycles (README, tests/test_bounce_cycles.py):
#: its relative RMSE (report.json's figure) and the plan's words.
EXPECTED_RELATIVE_RMSE = 0.015
EXPECTED_ERROR = (f"about {100 * EXPECTED_RELATIVE_RMSE:g} % relative RMSE against Cycles' Direct + Indirect bake "
                  "(0.1-0.7 % on the bounce_* test scenes), no noise")
#: Where the last bounce is interpolated from representatives (bakes of SPARSE_MIN_POINTS shade
#: points or more), the relative RMSE the interpolation adds (the demo at 512^2 against every
#: point's own gather: 3.47 %, docs/production.md), added to EXPECTED_RELATIVE_RMSE in the report.
SPARSE_EXTRA_RMSE = 0.035
SPARSE_ERROR = (f"the last bounce interpolated from representatives (bakes of {SPARSE_MIN_POINTS:,} shade points "
                f"or more) adds about {100 * SPARSE_EXTRA_RMSE:g} % relative RMSE (the demo at 512^2 against "
                "every point's own gather)")
#: The default albedo where a material gives none (Cycles' default surface's diffuse part is 0.8
#: base colour).
DEFAULT_ALBEDO = 0.8


@dataclass(frozen=True)
class SurfaceCache:
    """Patches of a triangle soup: ``level`` n per triangle (n*n sub-triangles), its first node in
    ``first``; per node its triangle, position (the sub-triangle's centroid), the face's unit
    normal and the albedo (RGB)."""

    level: np.ndarray          # (M,) int64
    first: np.ndarray          # (M,) int64
    triangle: np.ndarray       # (C,) int64
    position: np.ndarray       # (C, 3)
    normal: np.ndarray         # (C, 3)
    albedo: np.ndarray         # (C, 3)
    spacing: float
    #: The grid's vertices: each triangle's first in ``vertex_first``, ``vertex_count`` in all, and
    #: the three of each patch (``patch_vertices`` (C, 3)), for the smooth field of :meth:`smooth`.
    vertex_first: np.ndarray
    vertex_count: int
    patch_vertices: np.ndarray
    #: (2C,) bool per patch side (2 * node + side): no light leaves it towards anything outside the
    #: solid it is shut in (:func:`hidden_sides`); None: none known.  :meth:`smooth` leaves them out.
    hidden: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.triangle)

    def nodes_at(self, triangle: np.ndarray, barycentric: np.ndarray) -> np.ndarray:
        """The node of each hit (triangle, barycentric weights of its corners 0, 1, 2)."""
        return self.first[triangle] + grid.cells(self.level[triangle], barycentric).index()

    def vertices_at(self, triangle: np.ndarray, barycentric: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, 3) grid vertices around each hit and (H, 3) their linear weights (the hit's
        barycentrics in its patch)."""
        return grid.cells(self.level[triangle], barycentric).corners(self.vertex_first[triangle])

    def smooth(self, values: np.ndarray) -> np.ndarray:
        """(2V, 3) per grid vertex and side (2 * vertex + side) the mean of the patch-side values
        ``values`` (2C, 3) around it: the continuous field the final gather reads.  Where some of a
        vertex's patches are :attr:`hidden` and some not, the mean of those that are not: where a
        surface runs into a solid (a model sunk into the ground), the patches shut inside it are
        dark and would darken the visible side of the line over a patch's width."""
        total, uses = grid.sums_at_vertices(self.patch_vertices, self.vertex_count, values)
        field = total / np.maximum(uses, 1.0)[:, None]
        if self.hidden is None or not self.hidden.any():
            return field
        return grid.mean_of_visible(self.patch_vertices, self.vertex_count, values, self.hidden, field, uses)

    def beside_hidden(self) -> np.ndarray:
        """(C,) bool: the patches with a grid vertex where :attr:`hidden` and visible patch sides
        meet (the line where a surface runs into a solid)."""
        if self.hidden is None or not self.hidden.any():
            return np.zeros(len(self), bool)
        return grid.meets_hidden(self.patch_vertices, self.vertex_count, self.hidden)


def build_cache(vertices: np.ndarray, triangles: np.ndarray, triangle_albedo: np.ndarray | None,
                nodes: int = CACHE_NODES) -> SurfaceCache:
    """The surface cache of a soup; ``triangle_albedo`` (M, 3, 3): each triangle's corners' RGB
    albedo (None: :data:`DEFAULT_ALBEDO` everywhere)."""
    corners = vertices[triangles]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    normal = np.divide(cross, double_area[:, None], out=np.zeros_like(cross), where=double_area[:, None] > 0)
    area = 0.5 * double_area.sum()
    # Patches of about h^2 / 2 of area each: the spacing h that spends the budget.
    spacing = math.sqrt(2.0 * area / max(nodes - len(triangles), 1)) if area > 0 else 1.0
    level = np.clip(np.ceil(np.sqrt(double_area) / spacing), 1, MAX_LEVEL).astype(np.int64)
    level[double_area == 0] = 1
    counts = level * level
    first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    triangle = np.repeat(np.arange(len(triangles)), counts)
    vertex_counts = (level + 1) * (level + 2) // 2
    vertex_first = np.concatenate([[0], np.cumsum(vertex_counts)[:-1]]).astype(np.int64)
    barycentric = np.empty((int(counts.sum()), 3))
    corners_of = np.empty((int(counts.sum()), 3), np.int64)
    for n in np.unique(level):
        rows = np.flatnonzero(level == n)
        local = sub_triangle_barycentrics(int(n))
        at = (first[rows][:, None] + np.arange(n * n)[None, :]).ravel()
        barycentric[at] = np.tile(local, (len(rows), 1))
        corners_of[at] = (vertex_first[rows][:, None, None] + patch_vertices(int(n))[None]).reshape(-1, 3)
    position = np.einsum("ck,ckj->cj", barycentric, corners[triangle])
    if triangle_albedo is None:
        albedo = np.full((len(triangle), 3), DEFAULT_ALBEDO)
    else:
        albedo = np.einsum("ck,ckj->cj", barycentric, np.asarray(triangle_albedo, np.float64)[triangle])
    return SurfaceCache(level, first, triangle, position, normal[triangle], np.clip(albedo, 0.0, 1.0), spacing,
                        vertex_first, int(vertex_counts.sum()), corners_of)


@dataclass
class BounceStats:
    """What a bounce pass did, for the plan and the report."""

    nodes: int = 0
    spacing: float = 0.0
    cache_rays: int = 0
    gather_rays: int = 0
    footprint_rays: int = 0    # per point of a footprint finer than 2 x 2 (:func:`rays_per_point`; 0: none)
    bounces: int = 0
    refined: int = 0           # patches refined at edges of their direct light
    children: int = 0          # and the children they were cut into
    hidden: int = 0            # patch sides shut inside a solid (left out of the smooth field)
    gather_points: int = 0     # where the last bounce was gathered
    shade_points: int = 0      # the shade points it was spread to
    seconds: dict = field(default_factory=dict)

    def line(self) -> str:
        spent = ", ".join(f"{k} {v:.2f} s" for k, v in self.seconds.items())
        return (f"computed {self.bounces} bounce{'s' if self.bounces != 1 else ''} through a surface cache of "
                f"{self.nodes} patches x 2 sides (spacing {self.spacing:.3g} m; {self.refined} refined into "
                f"{self.children} at edges of their direct light; {self.hidden} sides shut inside solids), "
                f"{self.cache_rays} rays per patch, "
                f"{self.gather_rays} per gathering point"
                + (f" ({self.footprint_rays} per point of a finer texel footprint)" if self.footprint_rays else "")
                + f" ({self.gather_points:,} of {self.shade_points:,} shade points"
                + (", interpolated between)" if self.gather_points < self.shade_points else ")")
                + (f" ({spent})" if spent else ""))


class BounceSolver:
    """The radiosity of the cache after ``bounces - 1`` bounces, and the final gather that adds the
    last bounce to shade points.  ``direct(points: SurfacePoints, progress) -> (P, 3)`` is the bake's
    own E/pi at surface points (world and lamps); the ``scene`` given to :meth:`solve` and
    :meth:`add_indirect` is the core's Scene of the opaque occluders (the same triangles)."""

    def __init__(self, vertices, triangles, triangle_albedo, bounces: int, direct, threads=None,
                 cache_nodes: int | None = None, cache_rays: int = CACHE_RAYS, gather_rays: int = GATHER_RAYS,
                 sparse: bool = False, refine_children: int = bounce_refinement.CHILDREN,
                 near_children: int = bounce_refinement.NEAR_CHILDREN, partial=()):
        if bounces < 1:
            raise ValueError(f"bounces must be at least 1 for a bounce pass, got {bounces}")
        self.vertices = np.asarray(vertices, np.float64)
        self.triangles = np.asarray(triangles, np.int64)
        self.triangle_albedo = triangle_albedo
        self.bounces = int(bounces)
        self.direct = direct
        self.threads = threads
        self.cache_nodes = CACHE_NODES if cache_nodes is None else cache_nodes
        self.cache_rays, self.gather_rays = cache_rays, gather_rays
        #: Gather the last bounce sparsely and interpolate (addon/bounce_interpolation.py).  Off for
        #: bakes: which points gather depends on the points of the call, so a farm's shards would
        #: not give the one-shot bake's bits; every point gathering itself does.
        self.sparse = sparse
        #: At most this many children of patches refined at edges of their direct light (0: none).
        self.refine_children = int(refine_children)
        #: And at most this many more where another surface hovers over a refined patch (0: none).
        self.near_children = int(near_children)
        #: Partially transparent planar occluders (``transparency.PartialOccluder``), not in the
        #: scene the gathers trace: the light of a hit behind one is times its transmittance.
        self.partial = tuple(partial)
        self.fine = None                            # (Refinement, its correction field) once solved
        #: A bake's gathering points and their last bounce (:meth:`use_representatives`): every shade
        #: point is then interpolated from them, whatever points a call holds.
        self.spread: list[bounce_interpolation.Spread] | None = None
        extent = np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)) if len(self.vertices) else 1.0
        self.offset = RAY_OFFSET * max(float(extent), float(np.abs(self.vertices).max(initial=0.0)), 1e-30)
        self.cache: SurfaceCache | None = None
        self.radiosity: np.ndarray | None = None   # (2C, 3) albedo x E/pi after the bounces before the last
        self.stats = BounceStats(bounces=self.bounces, cache_rays=cache_rays, gather_rays=gather_rays)

    def solve(self, scene, progress=None) -> np.ndarray:
        """The cache's radiosity (built once; ``progress(done, total)`` over its direct light and
        gather, False cancels)."""
        if self.radiosity is not None:
            return self.radiosity
        started = time.perf_counter()
        cache = build_cache(self.vertices, self.triangles, self.triangle_albedo, self.cache_nodes)
        count = len(cache)
        self.stats.nodes, self.stats.spacing = count, cache.spacing
        sides = np.concatenate([cache.normal, -cache.normal])
        positions = np.concatenate([cache.position, cache.position])
        points = SurfacePoints(positions, sides, positions, sides)
        work = 2 * count + (2 * count * self.cache_rays if self.bounces > 1 else 0) // 64

        def direct_progress(done, total):
            return progress is None or progress(done * 2 * count // max(total, 1), work) is not False
        irradiance = np.asarray(self.direct(points, direct_progress), np.float64)
        # node-side order 2 * node + side
        direct = np.empty((2 * count, 3))
        direct[0::2], direct[1::2] = irradiance[:count], irradiance[count:]
        self.stats.seconds["cache direct light"] = time.perf_counter() - started
        albedo = np.repeat(cache.albedo, 2, axis=0)
        # What each patch side sees: the bounces' sums, and which sides are shut in (with one
        # bounce a probe of HIDDEN_PROBE_RAYS finds those alone).
        t0 = time.perf_counter()
        node_points = np.repeat(cache.position, 2, axis=0)
        node_normals = np.empty((2 * count, 3))
        node_normals[0::2], node_normals[1::2] = cache.normal, -cache.normal
        with contextlib.ExitStack() as stack:
            found = gather(scene, cache, node_points, node_normals, node_normals,
                           cosine_directions(self.cache_rays if self.bounces > 1 else HIDDEN_PROBE_RAYS),
                           self.offset, self.threads,
                           None if progress is None or self.bounces < 2 else
                           lambda rays: progress(2 * count + rays // 64, work), screens=self._screens(stack))
        seen = found.seen
        cache = dataclasses.replace(cache, hidden=hidden_sides(seen))
        self.stats.hidden = int(cache.hidden.sum())
        total = direct
        for _ in range(self.bounces - 1):
            total = direct + mean_seen(seen, albedo * total, found.weight)
        self.stats.seconds["cache bounces" if self.bounces > 1 else "shut-in sides"] = time.perf_counter() - t0
        if self.refine_children > 0:
            t0 = time.perf_counter()
            self.fine = self._refine(scene, cache, albedo * direct,
                                     None if progress is None else lambda: progress(work, work))
            self.stats.seconds["cache refinement"] = time.perf_counter() - t0
        self.cache = cache
        self.radiosity = albedo * total
        return self.radiosity

    def _screens(self, stack: contextlib.ExitStack) -> list:
        """(core Scene, transmittance) of each of :attr:`partial`, closed with ``stack``."""
        return [(stack.enter_context(core.Scene(p.vertices, p.triangles, threads=self.threads)), p.transmittance)
                for p in self.partial]

    def _refine(self, scene, cache: SurfaceCache, radiosity: np.ndarray, keep_going=None):
        """(Refinement, correction field) of the patches at edges of the direct ``radiosity``
        (albedo x E/pi, node-side order), or None; ``keep_going()`` returning False cancels."""
        refined = bounce_refinement.refine(cache, radiosity, self.triangle_albedo, self.vertices[self.triangles],
                                           self.refine_children, self.near_children,
                                           lambda patches, reach: self._near(scene, cache, patches, reach))
        if refined is None:
            return None
        count = len(refined)
        sides = np.concatenate([refined.normal, -refined.normal])
        positions = np.concatenate([refined.position, refined.position])
        irradiance = np.asarray(self.direct(SurfacePoints(positions, sides, positions, sides),
                                            lambda done, total: keep_going is None or keep_going() is not False),
                                np.float64)
        coarse = cache.smooth(radiosity)
        around, share = cache.vertices_at(refined.triangle, refined.barycentric)
        delta = np.empty((2 * count, 3))
        for side in (0, 1):
            at = np.einsum("hk,hkc->hc", share, coarse[2 * around + side])
            delta[side::2] = refined.albedo * irradiance[side * count:(side + 1) * count] - at
        self.stats.refined, self.stats.children = refined.patches, count
        return refined, refined.smooth(delta, self._hidden_children(scene, cache, refined))

    def _hidden_children(self, scene, cache: SurfaceCache, refined) -> np.ndarray | None:
        """(2K,) bool, child-side order: the children of patches beside hidden ones
        (:meth:`SurfaceCache.beside_hidden`) whose every one of :data:`CHILD_PROBE_RAYS` rays hits
        the back of a face; None where no patch lies beside hidden ones."""
        beside = cache.beside_hidden()[cache.nodes_at(refined.triangle, refined.barycentric)]
        if not beside.any():
            return None
        rows = np.flatnonzero(beside)
        normals = np.empty((2 * len(rows), 3))
        normals[0::2], normals[1::2] = refined.normal[rows], -refined.normal[rows]
        seen = gather(scene, cache, np.repeat(refined.position[rows], 2, axis=0), normals, normals,
                      cosine_directions(CHILD_PROBE_RAYS), self.offset, self.threads).seen
        hidden = np.zeros(2 * len(refined), bool)
        hidden[np.stack([2 * rows, 2 * rows + 1], axis=1).ravel()] = hidden_sides(seen)
        return hidden

    def _near(self, scene, cache: SurfaceCache, patches: np.ndarray, reach: np.ndarray) -> np.ndarray:
        """(len(patches),) bool: whether a ray from each patch's centroid along its normal, on either
        side, meets another surface within its ``reach`` (surfaces meeting it at an angle, a room's
        corner, do not count: the refinement at light edges resolves those), or whether it lies
        where its surface runs into a solid (:meth:`SurfaceCache.beside_hidden`: the receivers
        above the line, on the solid, are as close to it)."""
        close = cache.beside_hidden()[patches]
        if not len(patches):
            return close
        for sign in (1.0, -1.0):
            normals = np.ascontiguousarray(sign * cache.normal[patches])
            hits = scene.closest_hits(cache.position[patches] + self.offset * normals, normals,
                                      max_distance=float(reach.max()), threads=self.threads)
            close |= (hits["triangle"] >= 0) & (hits["distance"] <= reach)
        return close

    def gather_spacing(self, scene) -> float:
        """The cubes' side of a sparse gather: SPARSE_SPACING of the cache's spacing (solving it)."""
        self.solve(scene)
        return SPARSE_SPACING * self.cache.spacing

    def use_representatives(self, scene, levels: list, shapes: dict, shade_points: int, progress=None) -> bool:
        """Gather the last bounce at a bake's chosen points (``levels``: a
        ``bounce_interpolation.Representatives`` per level, coarse to fine; of a finer level only
        those its coarser ones do not cover) and interpolate every later call's points from them
        (``shapes``: {output: per-point shape}); not where the coarsest would be more than
        SPARSE_SHARE of the bake's ``shade_points`` (every point gathers itself then).  Returns
        whether they are used; ``progress(done, total)`` returning False cancels."""
        wanted = {o: shape for o, shape in shapes.items() if o in BOUNCED_OUTPUTS}
        if not wanted or not levels or not len(levels[0]) or len(levels[0]) > SPARSE_SHARE * shade_points:
            self.spread = None
            return False
        field = self.cache.smooth(self.solve(scene))
        started = time.perf_counter()
        spreads = []
        with contextlib.ExitStack() as stack:
            screens = self._screens(stack)
            for chosen in levels:
                keep = np.arange(len(chosen))
                if spreads:
                    uncovered = bounce_interpolation.combine(spreads, chosen.positions, chosen.normals)[1] > 0
                    keep = np.flatnonzero(uncovered)
                if not len(keep):
                    continue
                values = self._gather_at(scene, chosen.positions[keep], chosen.normals[keep], chosen.faces[keep],
                                         {**wanted, REACH: ()}, field, progress, screens=screens)
                reach = SPARSE_REACH * values.pop(REACH)
                spreads.append(bounce_interpolation.Spread(chosen.grid, chosen.positions[keep], chosen.normals[keep],
                                                           values, reach))
                self.stats.gather_points += len(keep)
        self.spread = spreads
        self.stats.seconds["gather at representatives"] = time.perf_counter() - started
        return True

    def add_indirect(self, scene, results: dict, points: SurfacePoints, progress=None) -> dict:
        """``results`` (the core's outputs at ``points``) with the bounced light added to
        :data:`BOUNCED_OUTPUTS` (new arrays; the others as they are).  The last bounce is gathered
        at every point, or with ``sparse`` at a sparse set of them and interpolated
        (``addon/bounce_interpolation.py``) where they are denser than the cubes."""
        self.stats.cache_rays = self.cache_rays
        self.stats.gather_rays = self.gather_rays
        if points.stratum is not None:
            footprint_rays = rays_per_point(self.gather_rays, points.strata)
            if footprint_rays < self.gather_rays:
                self.stats.footprint_rays = footprint_rays
        wanted = [o for o in BOUNCED_OUTPUTS if o in results]
        if not wanted or not len(points):
            return results
        radiosity = self.solve(scene, None if progress is None else lambda d, t: progress(d, 2 * t))
        started = time.perf_counter()
        normals, faces = gather_frames(points)
        if self.spread is not None:
            return self._add_spread(scene, results, points, normals, faces, wanted, radiosity, progress, started)
        spread = None
        if self.sparse:
            spread = interpolation(points.surface_position, normals, SPARSE_SPACING * self.cache.spacing)
            if len(spread.gather) > SPARSE_SHARE * len(points):
                spread = None
        rows = spread.gather if spread is not None else np.arange(len(points))
        shapes = {o: np.asarray(results[o]).shape[1:] for o in wanted}
        with contextlib.ExitStack() as stack:
            gathered = self._gather_at(scene, points.surface_position[rows], normals[rows], faces[rows], shapes,
                                       self.cache.smooth(radiosity), progress,
                                       None if points.stratum is None or spread is not None else points.stratum,
                                       points.strata, self._screens(stack))
        self.stats.gather_points += len(rows)
        self.stats.shade_points += len(points)
        self.stats.seconds["final gather"] = self.stats.seconds.get("final gather", 0.0) + time.perf_counter() - started
        out = dict(results)
        for name in wanted:
            indirect = gathered[name] if spread is None else spread.spread(gathered[name])
            out[name] = np.asarray(results[name], np.float64) + indirect
        return out

    def _add_spread(self, scene, results, points, normals, faces, wanted, radiosity, progress, started) -> dict:
        """:meth:`add_indirect` from the bake's representatives (:attr:`spread`); the points with
        none near gather themselves (with their footprint's strata)."""
        indirect, own_share = bounce_interpolation.combine(self.spread, points.surface_position, normals)
        rows = np.flatnonzero(own_share > 0)
        if len(rows):
            shapes = {o: np.asarray(results[o]).shape[1:] for o in wanted}
            with contextlib.ExitStack() as stack:
                own = self._gather_at(scene, points.surface_position[rows], normals[rows], faces[rows], shapes,
                                      self.cache.smooth(radiosity), progress,
                                      None if points.stratum is None else points.stratum[rows], points.strata,
                                      self._screens(stack))
            for name in wanted:
                share = own_share[rows].reshape((-1,) + (1,) * (own[name].ndim - 1))
                indirect[name][rows] = (1.0 - share) * indirect[name][rows] + share * own[name]
        self.stats.gather_points += len(rows)
        self.stats.shade_points += len(points)
        self.stats.seconds["final gather"] = self.stats.seconds.get("final gather", 0.0) + time.perf_counter() - started
        return {**results, **{name: np.asarray(results[name], np.float64) + indirect[name] for name in wanted}}

    def _gather_at(self, scene, origins, normals, faces, shapes: dict, field, progress, stratum=None,
                   strata: int = 1, screens=()) -> dict:
        """The last bounce's outputs (``shapes``: their per-point shapes) at points on surfaces;
        ``stratum`` (``SurfacePoints.stratum``): each point's share of ``strata`` interleaved ray sets
        of :func:`rays_per_point` rays (``bounce_rays.stratified_rays``), None or -1: the whole set of
        :attr:`gather_rays`."""
        directional = any(o not in ("irradiance", REACH) for o in shapes)
        count = len(origins)
        indirect = {o: np.zeros((count,) + shape) for o, shape in shapes.items()}
        share = np.full(count, -1, np.int64) if stratum is None else np.asarray(stratum, np.int64)
        before = 0
        for j in np.unique(share):
            rows = np.flatnonzero(share == j)
            rays = self.gather_rays if j < 0 else rays_per_point(self.gather_rays, strata)
            local = stratified_rays(rays, int(j), strata, directional)
            part = self._gather_rays_at(scene, origins[rows], normals[rows], faces[rows], shapes, field, local,
                                        None if progress is None else
                                        lambda done, before=before: progress(count + before + done, 2 * count),
                                        screens)
            for name in indirect:
                indirect[name][rows] = part[name]
            before += len(rows)
        return indirect

    def _gather_rays_at(self, scene, origins, normals, faces, shapes: dict, field, local, progress,
                        screens=()) -> dict:
        """:meth:`_gather_at` along one ray set ``local`` (R, 3) about each point's normal;
        ``progress(points_done)`` returning False cancels.  A ``shapes`` entry :data:`REACH` (shape
        ()) asks for each point's distance to the nearest hit of its rays (inf: none)."""
        directional = any(o not in ("irradiance", REACH) for o in shapes)
        count = len(origins)
        step = max(1, CHUNK_RAYS // len(local))
        indirect = {o: np.zeros((count,) + shape) for o, shape in shapes.items()}
        for lo in range(0, count, step):
            hi = min(count, lo + step)
            found = gather(scene, self.cache, origins[lo:hi], normals[lo:hi], faces[lo:hi],
                           local, self.offset, self.threads, keep_directions=directional, field=field,
                           fine=self.fine, screens=screens)
            radiance = found.radiance                            # (P, R, 3)
            if REACH in indirect:
                indirect[REACH][lo:hi] = found.nearest
            if not directional and "irradiance" in indirect:
                indirect["irradiance"][lo:hi] = radiance.mean(axis=1)
            else:
                weight = 2.0 * math.pi / len(local)
                d = found.directions
                cosine = np.einsum("prj,pj->pr", d, normals[lo:hi])
                if "irradiance" in indirect:
                    indirect["irradiance"][lo:hi] = weight / math.pi * np.einsum("prc,pr->pc", radiance, cosine)
                if "vector_irradiance" in indirect:
                    indirect["vector_irradiance"][lo:hi] = weight * np.einsum("prc,prj->pcj", radiance, d)
                # SH of the gathered radiance: the rays' directions are world axes, as the core's SH.
                for name in ("sh1", "sh"):
                    if name in indirect:
                        basis = spherical_harmonics.evaluate(math.isqrt(shapes[name][-1]), d)
                        indirect[name][lo:hi] = weight * np.einsum("prc,prk->pck", radiance, basis)
            if progress is not None and progress(hi) is False:
                raise core.Cancelled("cancelled during the bounce pass")
        return indirect


def bounced(outputs) -> tuple[str, ...]:
    """The requested outputs that bounced light is added to."""
    return tuple(o for o in outputs if o in BOUNCED_OUTPUTS)
