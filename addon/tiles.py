"""A bake's shade points, made tile by tile (pure numpy, no ``bpy``).

A bake never holds all its shade points at once: each target's texels are cut into square
windows of texels (*tiles*, at most :data:`TILE_POINTS` shade points each), a vertex bake's
corners into runs, and the engine makes the points of one tile, integrates them, turns the
results into texel values (``addon/output_buffers.py``) and drops them before the next
(``addon/streaming.py``).  So its memory is the core's scene, the outputs' own pixels and one
tile's working set, whatever the image size.

Tiles change nothing in the results:

- a window's samples are exactly the whole image's samples of those texels, in the same order
  (``texels.rasterize_uv``'s ``window``), and every sample of a texel lies in the texel's window
  (also Cycles' footprint, whose jitter stays with the texel's own sample), so each texel's mean
  is summed in the same order as in one pass over the image;
- a shade point's arithmetic is its own (``ShadePointBuilder``), and so is the core's result for
  it: it does not depend on the points integrated with it (tests/test_core_clusters.py,
  tests/test_streaming.py);
- the margin is filled once, at the end, from the finished texels.

:class:`TargetPoints` makes one target's tiles and their points; :func:`expected_counts`
says how many points each tile will have before it is made (for progress and the plan), from a
coarse rasterisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import surface_integration as surfaces
from .mesh_checks import TRIANGLE_BLOCK
from .antialiasing import TexelRefiner
from .shade_points import ShadePointBuilder, ShadePoints
from .texels import CYCLES_SAMPLE_POSITION, TexelSamples, rasterize_uv
from .vertex_samples import corner_triangles, cycles_vertex_barycentrics

#: The most shade points a tile holds (texels times samples per texel): with the core's and the
#: rasteriser's temporaries about 400 bytes each, a working set of about 100 MB.
TILE_POINTS = 1 << 18
#: Texel tiles are squares whose side is a multiple of this (the last row and column may be smaller).
TILE_ALIGN = 16
#: The coarse rasterisation that predicts each tile's points has at most this many texels a side.
COARSE_SIDE = 1024


@dataclass(frozen=True)
class Tile:
    """One tile of a bake: a window of texels of one texture set, or a run of one target's corners."""

    target: int                                     # the target's index in the bake
    texture_set: int = -1                           # image tiles: the target's texture set; -1: corners
    window: tuple[int, int, int, int] | None = None  # image tiles: (x0, y0, w, h) in texels
    corners: tuple[int, int] | None = None          # corner tiles: [start, stop) of the target's corners
    expected: int = 0                               # shade points expected before it is made


@dataclass
class TilePoints:
    """What one tile's points are and where their results go."""

    points: ShadePoints                 # where the core integrates (on the sources, selected to active)
    samples: TexelSamples | None        # image tiles: the samples the points stand for, in order
    frame_triangle: np.ndarray          # (Q,) the target's own loop triangle of each point
    frame_barycentric: np.ndarray       # (Q, 3) ... and the barycentrics there (object/tangent space)
    sampled: int = 0                    # selected to active: texels (corners) that sent a ray
    missed: int = 0                     # ... and those whose ray found no source
    surface: surfaces.SurfacePoints | None = None  # the points with their faces, material normals, roughness
    refiner: object = None              # adaptive anti-aliasing: the refiner of these texels' footprints
    owners: tuple | None = None         # Adjacent Faces margins: (flat texels, the polygon owning each)

    def __len__(self) -> int:
        return len(self.points)


def texel_windows(width: int, height: int, samples_per_axis: int = 1, budget: int = TILE_POINTS) -> list[tuple]:
    """The windows (x0, y0, w, h) that cut a ``width`` x ``height`` image into tiles of at most
    ``budget`` shade points (squares of a multiple of TILE_ALIGN texels, so at least TILE_ALIGN^2
    texels), row by row."""
    per_texel = int(samples_per_axis) ** 2
    side = max(TILE_ALIGN, math.isqrt(max(1, budget // per_texel)) // TILE_ALIGN * TILE_ALIGN)
    return [(x, y, min(side, width - x), min(side, height - y))
            for y in range(0, height, side) for x in range(0, width, side)]


def _window_bins(triangle_uvs, order: np.ndarray, width: int, height: int, uv_origin, windows) -> list:
    """For each window, the triangles of ``order`` whose UV bounds come within a texel of it."""
    if not len(order) or not windows:
        return [order[:0] for _ in windows]
    side = windows[0][2] if len(windows) > 1 else max(width, height)
    columns = -(-width // side)
    texel = (np.asarray(triangle_uvs, np.float64)[order] - np.asarray(uv_origin, np.float64)) * (width, height)
    lo = np.floor((texel.min(axis=1) - 1.0) / side).astype(np.int64)
    hi = np.floor((texel.max(axis=1) + 1.0) / side).astype(np.int64)
    lo = np.clip(lo, 0, [columns - 1, -(-height // side) - 1])
    hi = np.clip(hi, 0, [columns - 1, -(-height // side) - 1])
    spans = (hi - lo + 1).clip(min=0)
    count = spans[:, 0] * spans[:, 1]
    owner = np.repeat(np.arange(len(order)), count)
    rank = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
    width_of = np.repeat(spans[:, 0], count)
    tile = (np.repeat(lo[:, 1], count) + rank // np.maximum(width_of, 1)) * columns \
        + np.repeat(lo[:, 0], count) + rank % np.maximum(width_of, 1)
    sort = np.argsort(tile, kind="stable")  # stable: each bin keeps the triangles in ascending order
    tile, owner = tile[sort], owner[sort]
    bounds = np.searchsorted(tile, np.arange(len(windows) + 1))
    return [order[owner[bounds[i]:bounds[i + 1]]] for i in range(len(windows))]


def expected_counts(triangle_uvs, width: int, height: int, windows, *, triangles=None, samples_per_axis: int = 1,
                    uv_origin=(0.0, 0.0)) -> np.ndarray:
    """How many samples each window will hold, from a rasterisation at most COARSE_SIDE texels a
    side (exact when the image is no larger): for progress before the tiles are made."""
    return coarse_coverage(triangle_uvs, width, height, windows, triangles=triangles,
                           samples_per_axis=samples_per_axis, uv_origin=uv_origin)[0]


def coarse_coverage(triangle_uvs, width: int, height: int, windows, *, triangles=None, samples_per_axis: int = 1,
                    uv_origin=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`expected_counts`, (C, 2) the texel coordinates of the centres of the covered coarse
    texels, row by row: where a sample of the bake's points finds points)."""
    factor = max(1, -(-max(width, height) // COARSE_SIDE))
    coarse_w, coarse_h = -(-width // factor), -(-height // factor)
    coarse = rasterize_uv(triangle_uvs, coarse_w, coarse_h, triangles=triangles, uv_origin=uv_origin,
                          sample_position=CYCLES_SAMPLE_POSITION if factor == 1 else (0.5, 0.5))
    cumulative = np.zeros((coarse_h + 1, coarse_w + 1))
    cumulative[1:, 1:] = np.cumsum(np.cumsum(coarse.coverage > 0, axis=0), axis=1)
    # A coarse texel stands for (width / coarse_w) x (height / coarse_h) texels; it counts for the
    # window that holds its centre.
    scale_x, scale_y = coarse_w / width, coarse_h / height
    per_texel = (width / coarse_w) * (height / coarse_h) * samples_per_axis ** 2
    out = np.zeros(len(windows), np.int64)
    for i, (x0, y0, w, h) in enumerate(windows):
        a, b = (int(math.ceil(v * scale_x - 0.5)) for v in (x0, x0 + w))
        c, d = (int(math.ceil(v * scale_y - 0.5)) for v in (y0, y0 + h))
        a, b, c, d = min(a, coarse_w), min(b, coarse_w), min(c, coarse_h), min(d, coarse_h)
        out[i] = int(round((cumulative[d, b] - cumulative[c, b] - cumulative[d, a] + cumulative[c, a]) * per_texel))
    rows, columns = np.nonzero(coarse.coverage > 0)
    centres = np.stack([(columns + 0.5) / scale_x, (rows + 0.5) / scale_y], axis=1)
    return out, centres


class TargetPoints:
    """The shade points of one target, tile by tile.

    ``surface`` is the target's SurfaceMesh; image targets give their ``texture_sets``
    (``results.TextureSet``), a vertex bake none (its corners).  Selected to active: ``mapper``
    sends the rays to the sources (``blender/source_mapping.py``'s SourceMapper: ``texels`` and
    ``map``) from ``cage`` (the target's CageMesh).  ``shading`` (``blender/target_points.py``'s
    TargetShading, or None) gives the material's normals of each tile's points, ``roughness_of``
    glossy's roughness (``surface_integration.point_roughness``).  With adaptive anti-aliasing a
    tile holds one point per texel (``settings.first_pass_samples``) and its texture set's refiner."""

    def __init__(self, surface, settings, texture_sets=None, mapper=None, cage=None, budget: int = TILE_POINTS,
                 shading=None, roughness_of=None):
        self.surface = surface
        self.settings = settings
        self.texture_sets = list(texture_sets or [])
        self.mapper = mapper
        self.cage = cage
        self.shading = shading
        self.roughness_of = roughness_of
        self.refiners: dict = {}   # texture set index -> TexelRefiner (on the target itself)
        self.builder = ShadePointBuilder(surface)
        if not self.texture_sets:
            self.corner_loops, self.corner_triangles, self.corner_slots = corner_triangles(surface)
        self.retile(budget)

    def retile(self, budget: int) -> None:
        """Cut the target into tiles of at most ``budget`` points (a farm's shards want more
        tiles than a bake on one machine; the results do not depend on the tiles)."""
        self.budget = int(budget)
        self.windows, self.bins, self.expected, self.covered_centres = [], [], [], []
        n = self.settings.first_pass_samples
        for texture_set in self.texture_sets:
            windows = texel_windows(texture_set.width, texture_set.height, n, self.budget)
            order = (np.arange(self.surface.triangle_count, dtype=np.int64) if texture_set.triangles is None
                     else np.unique(np.asarray(texture_set.triangles, np.int64)))
            self.windows.append(windows)
            self.bins.append(_window_bins(self.builder.triangle_uvs, order, texture_set.width, texture_set.height,
                                          texture_set.uv_origin, windows))
            expected, centres = coarse_coverage(self.builder.triangle_uvs, texture_set.width, texture_set.height,
                                                windows, triangles=order, samples_per_axis=n,
                                                uv_origin=texture_set.uv_origin)
            self.expected.append(expected)
            self.covered_centres.append(centres)

    @property
    def expected_points(self) -> int:
        """The shade points this target is expected to have (exact for corners without selected to active)."""
        if self.texture_sets:
            return int(sum(int(e.sum()) for e in self.expected))
        return len(self.corner_loops)

    @property
    def expected_exact(self) -> bool:
        """Whether :attr:`expected_points` is exact: one sample per texel of images no larger than
        the coarse rasterisation, or corners, and no ray to miss a source."""
        if self.mapper is not None:
            return False
        if not self.texture_sets:
            return True
        return self.settings.first_pass_samples == 1 and all(
            max(t.width, t.height) <= COARSE_SIDE for t in self.texture_sets)

    @property
    def may_lift(self) -> bool:
        """Whether any of this target's shade points may be lifted by the shadow terminator offset
        (``shade_points``: only on smooth triangles of a surface whose offset is > 0): False says
        so before any point is made."""
        surfaces = self.mapper.surfaces if self.mapper is not None else [self.surface]
        return any(s.terminator_offset > 0.0 and (s.triangle_flat is None or not np.all(s.triangle_flat))
                   for s in surfaces if s.triangle_count)

    def points_within(self) -> tuple[np.ndarray, np.ndarray]:
        """A box (lo, hi) that holds every shade point of this target: the bounds of the surfaces
        the points lie on (the sources, selected to active), widened by twice the longest edge
        (the terminator lift raises a point by less than that, the nudges by far less)."""
        surfaces = self.mapper.surfaces if self.mapper is not None else [self.surface]
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for surface in surfaces:
            if not len(surface.positions):
                continue
            reach = 2.0 * _longest_edge(surface) + 1e-9 * (1.0 + float(np.abs(surface.positions).max()))
            lo = np.minimum(lo, surface.positions.min(axis=0) - reach)
            hi = np.maximum(hi, surface.positions.max(axis=0) + reach)
        return lo, hi

    def tiles(self, target: int) -> list[Tile]:
        """The target's tiles, in the order the bake makes them (windows without a triangle near
        them are left out: they hold no sample)."""
        if not self.texture_sets:
            total = len(self.corner_loops)
            return [Tile(target, corners=(start, min(start + self.budget, total)),
                         expected=min(start + self.budget, total) - start) for start in range(0, total, self.budget)]
        return [Tile(target, s, window, expected=int(self.expected[s][w]))
                for s, windows in enumerate(self.windows) for w, window in enumerate(windows) if len(self.bins[s][w])]

    def sample_tiles(self, target: int, runs: int, run_points: int) -> list[Tile]:
        """About ``runs`` small tiles of about ``run_points`` neighbouring points each, spread evenly
        over the target's points (for timing a sample before the bake): windows centred on texels
        the coarse rasterisation found covered, or runs of corners."""
        if not self.texture_sets:
            total = len(self.corner_loops)
            starts = np.unique(np.linspace(0, max(0, total - run_points), max(1, runs)).round().astype(np.int64))
            return [Tile(target, corners=(int(s), int(min(s + run_points, total))),
                         expected=int(min(s + run_points, total) - s)) for s in starts]
        chosen = []
        weights = np.asarray([len(c) for c in self.covered_centres], np.float64)
        side = max(1, math.isqrt(max(1, run_points // self.settings.first_pass_samples ** 2)))
        for s, texture_set in enumerate(self.texture_sets):
            share = int(round(runs * weights[s] / weights.sum())) if weights.sum() > 0 else 0
            centres = self.covered_centres[s]
            if not share or not len(centres):
                continue
            # Evenly spread over the covered coarse texels (row by row over the image).
            picks = centres[np.unique(np.linspace(0, len(centres) - 1, share).round().astype(np.int64))]
            w, h = min(side, texture_set.width), min(side, texture_set.height)
            for cx, cy in picks:
                x = int(np.clip(int(cx) - side // 2, 0, texture_set.width - w))
                y = int(np.clip(int(cy) - side // 2, 0, texture_set.height - h))
                chosen.append(Tile(target, s, (x, y, w, h), expected=w * h * self.settings.first_pass_samples ** 2))
        return chosen

    def make(self, tile: Tile, only=None) -> TilePoints:
        """The points of ``tile`` (see the module docstring for why they equal a one-pass bake's);
        ``only(samples) -> samples`` keeps some of an image tile's samples before their points are
        made (each point is made as it is among all of them)."""
        if tile.window is None:
            return self._corner_points(*tile.corners)
        return self._texel_points(tile.texture_set, tile.window, only)

    def _texel_points(self, index: int, window, only=None) -> TilePoints:
        settings, texture_set = self.settings, self.texture_sets[index]
        triangles = self._triangles_near(index, window)
        if self.mapper is None:
            samples = rasterize_uv(self.builder.triangle_uvs, texture_set.width, texture_set.height,
                                   triangles=triangles, samples_per_axis=settings.first_pass_samples,
                                   uv_origin=texture_set.uv_origin, footprint=settings.first_pass_footprint,
                                   window=window)
            if only is not None:
                samples = only(samples)
            points = self.builder.points(samples.triangle, samples.barycentric, samples.pixel)
            tile = TilePoints(points, samples, samples.triangle, samples.barycentric)
            if settings.adaptive:
                tile.refiner = self.refiners.get(index)
                if tile.refiner is None:
                    tile.refiner = self.refiners[index] = TexelRefiner(self.surface, texture_set.uv_origin)
        else:
            every, samples, points, refiner = self.mapper.texels(self.cage, self.builder, texture_set, settings,
                                                                 window=window, triangles=triangles, only=only)
            sampled = int(every.mask.sum())
            tile = TilePoints(points, samples, samples.triangle, samples.barycentric, sampled,
                              sampled - int(samples.mask.sum()), refiner=refiner)
        normals_of = None if self.shading is None else self.shading.texel_normals(index, texture_set, self.surface,
                                                                                   self.mapper)
        if tile.refiner is not None:
            tile.refiner.material_normals = normals_of
            tile.refiner.roughness_of = self.roughness_of
        tile.surface = surface_points(points, self.surface, self.mapper,
                                      None if normals_of is None else normals_of(samples, points),
                                      self.roughness_of).with_footprint_strata(samples)
        if settings.margin and settings.margin_type == "ADJACENT_FACES":
            tile.owners = self._owners(texture_set, samples, triangles, window)
        return tile

    def _owners(self, texture_set, samples, triangles, window) -> tuple[np.ndarray, np.ndarray]:
        """(flat texels, the polygon that owns each) of a tile's baked texels, as the adjacent-faces
        margin reads them (``addon/margins.py``): the polygon under a texel's sample, or where n x n
        points of a texel may lie on several triangles, under its centre."""
        settings = self.settings
        if settings.first_pass_footprint == "TEXEL" and settings.first_pass_samples > 1:
            samples = rasterize_uv(self.builder.triangle_uvs, texture_set.width, texture_set.height,
                                   triangles=triangles, uv_origin=texture_set.uv_origin, window=window)
        return samples.pixel, self.surface.triangle_polygons[samples.triangle]

    def _triangles_near(self, index: int, window) -> np.ndarray:
        """The triangles of the texture set that may cover samples of ``window``: its bin, or for a
        window that is not one of the tiles (a sample run), those of the bins it overlaps."""
        windows = self.windows[index]
        if window in windows:
            return self.bins[index][windows.index(window)]
        x0, y0, w, h = window
        near = [b for (bx, by, bw, bh), b in zip(windows, self.bins[index])
                if bx < x0 + w and x0 < bx + bw and by < y0 + h and y0 < by + bh]
        return np.unique(np.concatenate(near)) if near else np.zeros(0, np.int64)

    def _corner_points(self, start: int, stop: int) -> TilePoints:
        loops = self.corner_loops[start:stop]
        triangle = self.corner_triangles[start:stop]
        positions = self.surface.positions[self.surface.triangle_vertices[triangle]]
        barycentric = cycles_vertex_barycentrics(positions, self.corner_slots[start:stop])
        points = self.builder.points(triangle, barycentric, loops, interior_nudge=False)
        if self.mapper is None:
            tile = TilePoints(points, None, points.triangle, points.barycentric)
        else:
            hits, mapped = self.mapper.map(self.cage, points.triangle, points.barycentric, points.target)
            tile = TilePoints(mapped, None, points.triangle[hits.hit], points.barycentric[hits.hit],
                              len(hits.source), hits.misses)
        normals = None
        if self.shading is not None:
            slots = None if self.mapper is not None else self.shading.triangle_slots
            normals = self.shading.normals.corner_normals(self.shading.name, tile.points, slots, tile.frame_triangle)
        tile.surface = surface_points(tile.points, self.surface, self.mapper, normals, self.roughness_of)
        return tile


def surface_points(points, surface, mapper, normals=None, roughness_of=None) -> surfaces.SurfacePoints:
    """The shade points with their faces; ``normals`` (a material's) replace theirs; glossy's
    roughness from ``roughness_of`` (``surface_integration.point_roughness``)."""
    edges = None
    if mapper is None:  # on the target itself (selected to active: on the sources)
        edges = surfaces.edge_distances(surface.positions, surface.triangle_vertices, points.triangle,
                                        points.barycentric)
    return surfaces.SurfacePoints.from_shade_points(points, normals, edges,
                                                    surfaces.point_roughness(roughness_of, points))


def _longest_edge(surface) -> float:
    """The longest edge of ``surface``'s loop triangles, edge by edge rather than through a (T, 3, 3)
    array of corners (a sculpt has millions): the same bits as ``norm(corners - roll(corners))``'s
    maximum, the squares summed in the same order and the root taken of the largest."""
    positions, corners = surface.positions, surface.triangle_vertices
    longest = 0.0
    for start in range(0, len(corners), TRIANGLE_BLOCK):   # blocks of triangles stay in the cache
        block = np.take(positions, corners[start:start + TRIANGLE_BLOCK], axis=0)   # as indexing, 2.5x faster
        for k in range(3):
            d = block[:, k] - block[:, k - 1]
            longest = max(longest, float((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]).max()))
    return float(np.sqrt(longest))
