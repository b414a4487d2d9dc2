"""Adaptive anti-aliasing of a tiled bake, tile by tile (pure numpy, no ``bpy``).

``addon/antialiasing.py`` decides each texel from three things only: the one-point results of its
3 x 3 neighbourhood, the scale of each unbounded output over the texture set's lattice of every
SCALE_STRIDE-th texel, and its own probe.  So a tile (``addon/tiles.py``) is refined on its own,
as the one-pass bake refines it, from:

- its texels' one-point results and those of a one-texel *halo* around its window (the texels of
  the neighbouring tiles beside it; made and integrated again, about 1 % more points at 512^2
  texels a tile);
- the texture set's scales (:class:`Lattice`), integrated once before the first tile;
- its candidates' probes and footprints, integrated as its one-point pass is.

:class:`TileRefiner` then gives the tile's samples and results with each refined texel's
footprint in place of its one point (``antialiasing.merged_samples``), and the output buffers
average them per texel as they do any tile's.  A shade point's result does not depend on the points
integrated with it, so the halo's results and the lattice's are the whole bake's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import antialiasing
from . import surface_integration as surfaces
from .outputs import REGISTRY
from .texels import TexelSamples, select_samples


def needs_lattice(outputs) -> bool:
    """Whether any of ``outputs`` is measured against its scale (an unbounded range: irradiance, SH)."""
    return any(not math.isfinite(REGISTRY[key].value_range[1]) for key in outputs)


def halo_windows(window, width: int, height: int) -> list[tuple]:
    """The windows (x0, y0, w, h) of the one-texel ring around ``window`` inside the image: the
    rows below and above (corners included), then the columns left and right."""
    x0, y0, w, h = window
    left, right = max(0, x0 - 1), min(width, x0 + w + 1)
    out = []
    for y in (y0 - 1, y0 + h):
        if 0 <= y < height:
            out.append((left, y, right - left, 1))
    for x in (x0 - 1, x0 + w):
        if 0 <= x < width:
            out.append((x, y0, 1, h))
    return out


def lattice_samples(samples: TexelSamples) -> TexelSamples:
    """A tile's samples on the scale lattice (its window kept): ``TargetPoints.make``'s ``only``."""
    return replace(select_samples(samples, antialiasing.scale_lattice(samples)), window=samples.window)


@dataclass
class _SetLattice:
    pixel: list = field(default_factory=list)
    triangle: list = field(default_factory=list)
    points: list = field(default_factory=list)
    width: int = 0
    height: int = 0


class Lattice:
    """Each adaptive texture set's points on its scale lattice (or, where the lattice misses its
    islands, every point: ``antialiasing.scales``' fallback), gathered tile by tile before the bake
    integrates them (only where an output is unbounded; bounded outputs' scale is 1)."""

    def __init__(self):
        self.sets: dict = {}

    def gather(self, stream, tiles, progress=None) -> None:
        """Make the lattice's points of the image ``tiles`` of ``stream`` (``streaming.Stream``):
        only those (:func:`lattice_samples`), then every point of a texture set that has none.
        ``progress(0, total)`` is called before each tile (False cancels: ``core.Cancelled``)."""
        from .core import Cancelled

        for tile in tiles:
            if progress is not None and progress(0, max(1, stream.expected_points)) is False:
                raise Cancelled("cancelled before the first tile")
            self.add((tile.target, tile.texture_set), stream.make(tile, lattice_samples))
        missing = {key for key, entry in self.sets.items() if not sum(len(p) for p in entry.pixel)}
        for key in missing:
            self.sets[key] = _SetLattice(width=self.sets[key].width, height=self.sets[key].height)
        for tile in tiles:
            if (tile.target, tile.texture_set) in missing:
                self.add((tile.target, tile.texture_set), stream.make(tile))

    def add(self, key, part) -> None:
        """A tile's points on the lattice (``tiles.TilePoints``) of texture set ``key`` (target, set)."""
        samples = part.samples
        entry = self.sets.setdefault(key, _SetLattice(width=samples.width, height=samples.height))
        entry.pixel.append(samples.pixel)
        entry.triangle.append(samples.triangle)
        entry.points.append(part.surface)

    def scales(self, integrate) -> dict:
        """{(target, set): {output: scale}} (``antialiasing.scales``), the lattice's points integrated
        by ``integrate(points) -> {output: values}``, in the order a pass over the whole image lists
        them (by triangle, then texel)."""
        out = {}
        for key, entry in self.sets.items():
            pixel, triangle = np.concatenate(entry.pixel), np.concatenate(entry.triangle)
            if not len(pixel):
                continue
            order = np.lexsort((pixel, triangle))
            values = integrate(surfaces.SurfacePoints.concatenate(entry.points).subset(order))
            out[key] = image_scales(values, pixel[order], triangle[order], entry.width, entry.height)
        return out


def image_scales(values: dict, pixel: np.ndarray, triangle: np.ndarray, width: int, height: int) -> dict:
    """``antialiasing.scales`` of one texture set's one-point ``values`` at the samples (``pixel``,
    ``triangle``), taken in the order a pass over the whole image lists them (by triangle, then texel)."""
    order = np.lexsort((pixel, triangle))
    samples = TexelSamples(width=width, height=height, samples_per_axis=1, pixel=pixel[order],
                           triangle=triangle[order], barycentric=np.zeros((len(order), 3)),
                           coverage=np.zeros((0, 0), np.float32), overlapping_samples=0)
    return antialiasing.scales({key: np.asarray(v)[order] for key, v in values.items()}, samples)


@dataclass
class TileCounts:
    """What the refinement of the tiles did so far (``antialiasing.Summary``'s figures)."""

    texels: int = 0
    candidates: int = 0
    refined: int = 0
    extra_points: dict = field(default_factory=dict)   # {target: points integrated after the first pass}

    def summary(self, samples_per_axis: int, tolerance) -> antialiasing.Summary:
        return antialiasing.Summary(self.texels, self.candidates, self.refined, sum(self.extra_points.values()),
                                    samples_per_axis, tolerance)


class TileRefiner:
    """Adaptive anti-aliasing of one tile at a time (see the module docstring).  ``scales``
    {(target, set): {output: scale}} (:meth:`Lattice.scales`; a key missing: every output's is 1)."""

    def __init__(self, samples_per_axis: int, tolerance: antialiasing.Tolerances, scales: dict | None = None):
        self.samples_per_axis = int(samples_per_axis)
        self.tolerances = tolerance
        self.scales = scales or {}
        self.counts = TileCounts()

    def refine(self, tile, part, results: dict, halo, integrate, clear_lifts=None, crossing=None) -> dict:
        """The tile's results with its candidates refined: ``part`` (``tiles.TilePoints``, one
        point per texel) gets the merged samples and frames, and the returned results are theirs.
        ``halo`` is (TexelSamples, {output: one-point results}) of the ring around the tile;
        ``integrate(points)`` and ``clear_lifts`` as ``antialiasing.refine``'s; ``crossing``
        (``antialiasing.surface_crossings``) makes a selected-to-active texel whose footprint another
        surface cuts a candidate too (``antialiasing.cut_footprints``)."""
        samples = part.samples
        self.counts.texels += len(samples)
        if not len(samples) or part.refiner is None:
            return results
        halo_samples, halo_values = halo
        scale = self.scales.get((tile.target, tile.texture_set)) or dict.fromkeys(results, 1.0)
        one = {key: np.asarray(v) for key, v in results.items()}
        around = {key: np.concatenate([one[key], np.asarray(halo_values[key]).reshape((-1,) + one[key].shape[1:])])
                  for key in one}
        rough = antialiasing.roughness(around, _local(samples, halo_samples), np.arange(len(samples)), scale)
        candidate = rough > self.tolerances.candidate
        cut = np.zeros(len(samples), bool)
        every = None    # every texel's footprint, where the cut test built them
        if crossing is not None and getattr(part.refiner, "cut_by_surfaces", False):
            cut, every = self._cut(part, samples, crossing)
        texels = np.flatnonzero(candidate | cut)
        if not len(texels):
            return results
        if every is not None:
            footprint, points = part.refiner.of_texels(every, samples, self.samples_per_axis, texels)
        else:
            footprint, points = part.refiner.refine(select_samples(samples, texels), self.samples_per_axis, texels)
        owner = antialiasing.footprint_owners(footprint.pixel, samples.pixel[texels])
        counts = np.bincount(owner, minlength=len(texels))
        probe = np.isin(footprint.slot, antialiasing.corner_slots(self.samples_per_axis))
        points = antialiasing.cleared_lifts(points, clear_lifts)
        values, refined = antialiasing.integrate_footprints(
            points, probe, owner, one, integrate,
            # A cut footprint is refined whole: its probe's corners may all miss the part beyond the cut.
            lambda found: cut[texels] | antialiasing.probe_disagrees(one, texels, counts, probe, found, scale,
                                                                     self.tolerances, self.samples_per_axis))
        kept, used, merged = antialiasing.merged_samples(samples, texels, counts, footprint, refined, probe)
        self.counts.candidates += len(texels)
        self.counts.refined += int(refined.sum())
        done = int(np.isfinite(_first_channel(values)).sum())
        self.counts.extra_points[tile.target] = self.counts.extra_points.get(tile.target, 0) + done
        part.samples = merged
        part.frame_triangle, part.frame_barycentric = merged.triangle, merged.barycentric
        return {key: np.concatenate([one[key][kept], values[key][used].astype(one[key].dtype, copy=False)])
                for key in one}


    def _cut(self, part, samples, crossing) -> tuple:
        """(texels part of whose footprint (the points its refinement would integrate) another surface
        hides from their ray, every texel's footprint: what ``part.refiner.refine`` returns)."""
        every = part.refiner.refine(samples, self.samples_per_axis, np.arange(len(samples)))
        footprint, points = every
        owner = antialiasing.footprint_owners(footprint.pixel, samples.pixel)
        return antialiasing.cut_footprints(points, owner, part.refiner.directions, part.refiner.hits.distance,
                                           crossing), every


def _first_channel(values: dict) -> np.ndarray:
    first = next(iter(values.values()), np.zeros(0))
    return np.asarray(first).reshape(len(first), -1)[:, 0] if len(first) else np.zeros(0)


def _local(samples: TexelSamples, halo: TexelSamples) -> TexelSamples:
    """The tile's samples then the halo's as one TexelSamples of the window around the tile (texel
    indices within it), so that the roughness reads their neighbourhoods without a whole-image grid."""
    x0, y0, w, h = samples.block
    left, bottom = max(0, x0 - 1), max(0, y0 - 1)
    right, top = min(samples.width, x0 + w + 1), min(samples.height, y0 + h + 1)
    pixel = np.concatenate([samples.pixel, halo.pixel])
    row, column = np.divmod(pixel, samples.width)
    return TexelSamples(width=right - left, height=top - bottom, samples_per_axis=1,
                        pixel=(row - bottom) * (right - left) + (column - left),
                        triangle=np.concatenate([samples.triangle, halo.triangle]),
                        barycentric=np.concatenate([samples.barycentric, halo.barycentric]),
                        coverage=np.zeros((0, 0), np.float32), overlapping_samples=0)
