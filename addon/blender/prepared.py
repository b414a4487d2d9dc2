"""A prepared bake: what ``bake.prepare`` copied out of Blender, and its compute and write steps.

:meth:`PreparedBake.compute` (any thread, no ``bpy``) streams the shade points through the core
tile by tile (``addon/streaming.py``, ``addon/tiles.py``) into the targets' output buffers
(``addon/output_buffers.py``), so the bake never holds more than one tile's points;
:meth:`PreparedBake.write` (main thread) reads the buffers and writes images, attributes and
files.  :meth:`PreparedBake.compute_points` is the one-pass twin for tests and scripts that want
every point's results at once (``write`` takes those too); both write the same bits.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import antialiasing, bounce, bounce_interpolation, core, output_files, planning
from .. import surface_integration as surfaces
from .. import tile_antialiasing
from ..outputs import REGISTRY
from ..results import BakeReport, add_tile, assemble, baked_outputs, misses_note, tile_values
from ..settings import BakeSettings
from ..streaming import Stream
from ..texels import joined_samples, select_samples
from ..tiles import Tile
from ..transparency import OccluderSet
from . import bounce_cache, defects, image_layout, images
from .errors import BakeError

# Bakes of fewer points take well under a second: they are not worth timing beforehand.
ESTIMATE_MIN_POINTS = 4096


@dataclass
class Streamed:
    """What :meth:`PreparedBake.compute` hands :meth:`PreparedBake.write`: the targets' buffers are full."""

    shade_points: int


@dataclass
class PreparedBake:
    """Everything the core needs, copied out of Blender; see the module docstring."""

    settings: BakeSettings
    plan: planning.Plan
    scene_name: str
    vertices: np.ndarray
    triangles: np.ndarray
    environment: object
    works: list
    stream: Stream                               # the targets' tiles (tiles.TargetPoints each)
    lights: list = field(default_factory=list)   # addon.lights objects (empty: none)
    seconds: dict = field(default_factory=dict)
    exr_directory: str = ""
    core_path: str = ""
    sources: list = field(default_factory=list)  # selected to active: the sources' names
    mapper: object = None                        # selected to active: the SourceMapper the tiles use
    occluder_set: OccluderSet | None = None      # what occludes, with partial transparency (None: vertices)
    adaptive: object = None    # antialiasing.AdaptiveBake with adaptive anti-aliasing, else None
    refinement: object = None  # what it did (antialiasing.Summary), once computed
    atlas_uvs: dict = field(default_factory=dict)  # atlas: {object: its UVs there}, the UV map sb_atlas
    #: Visibility and radiance in one core call for the points on their faces
    #: (``surfaces.plan_calls``), decided once for the whole bake (None: not decided yet).
    together: bool | None = None
    _parts: list | None = None                   # compute_points(): every tile's points
    _merged: list | None = None                  # compute_points() with adaptive: each tile's refined samples
    #: Adaptive: what the tiles' refinement did (``tile_antialiasing.TileCounts``), once computed.
    tile_counts: object = None
    #: The bounced light's solver (``addon/bounce.py``; None: no bounce pass, direct light only).
    bounce: object = field(default=None, repr=False, compare=False)
    _scene: object = None                        # the core's scene while core_scene() is open
    _lift_scene: object = None                   # one made to clear lifts outside core_scene()

    def __post_init__(self):
        self.stream.place = self._placed

    @property
    def shade_points(self) -> int:
        """The bake's shade points: exact once they were made, expected before."""
        if self._parts is not None:
            return sum(len(p) for p in self._parts)
        return self.stream.points_done if self.stream.points_done else self.stream.expected_points

    def integrate_arguments(self) -> dict:
        """The keyword arguments of the core's ``Scene.integrate`` (and ``estimate``) for this bake
        but the points and progress: :meth:`compute` and a shard of the bake (``addon/farm``) use
        the same, so their results are the same."""
        distance = self.plan.ao_distance
        return {"outputs": self.settings.outputs, "resolution": self.settings.core_resolution,
                "environment": self.environment, "max_distance": None if distance == math.inf else distance,
                "threads": self.settings.threads, "lights": self.lights or None,
                "sh_bands": self.settings.sh_bands, "sh_layout": self.core_sh_layout(),
                "strip_rule": self.settings.strip_rule.lower()}

    def core_sh_layout(self) -> str:
        """The layout the core writes ``sh`` in: the bake's, or with a bounce pass Sloan's, to which
        the bounced part is added before the engine's layout (not linear for Godot's) is made
        (``bounce_cache.add_indirect``)."""
        return "SLOAN" if self.bounce is not None else self.settings.sh_layout

    def occluders(self) -> OccluderSet:
        return self.occluder_set if self.occluder_set is not None else OccluderSet(self.vertices, self.triangles)

    def calls_together(self) -> bool:
        """Whether the bake's points on their faces take visibility and radiance in one core call
        (so when none of its points is lifted), decided once for every tile.
        Where no target's surface can lift a point (``TargetPoints.may_lift``: no terminator offset,
        or no smooth triangle) it is decided without making any; else this makes the tiles' points
        one by one up to the first with a lifted point (memory stays one tile's; the time of making
        them, selected to active's rays included, is paid twice for those tiles but the first: where
        the decision ends on it, its points are kept for the bake's first tile, ``Stream.keep``)."""
        if self.together is None and not any(target.may_lift for target in self.stream.targets):
            self.together = True  # no surface lifts a point: decided without making one
        if self.together is None and self._parts is not None:
            self.together = not any(part.surface.lifted.any() for part in self._parts)
        if self.together is None:
            self.together = True
            for index, tile in enumerate(self.stream.tiles):
                part = self.stream.make(tile)
                lifted = bool(part.surface.lifted.any())
                if index == 0 and (lifted or len(self.stream.tiles) == 1):
                    self.stream.keep(tile, part)
                if lifted:
                    self.together = False
                    break
        return self.together

    def _lattice(self, progress=None) -> tile_antialiasing.Lattice | None:
        """Adaptive anti-aliasing with an unbounded output: every adaptive texture set's points on
        its scale lattice (``tile_antialiasing.Lattice``: only those are made, 1/256 of the
        texels); else None."""
        if self.adaptive is None or not tile_antialiasing.needs_lattice(self.settings.outputs):
            return None
        lattice = tile_antialiasing.Lattice()
        lattice.gather(self.stream, [tile for tile in self.stream.tiles if tile.window is not None], progress)
        return lattice

    def points_within(self) -> tuple[np.ndarray, np.ndarray]:
        """A box holding every shade point of the bake (``TargetPoints.points_within``)."""
        boxes = [target.points_within() for target in self.stream.targets]
        if not boxes:
            return np.zeros(3), np.zeros(3)
        return np.min([lo for lo, _ in boxes], axis=0), np.max([hi for _, hi in boxes], axis=0)

    @contextlib.contextmanager
    def core_scene(self):
        """The core's scene of the occluders, which selected to active's rays use too where the
        occluders are exactly the sources (``SourceMapper.share``), and which keeps the tiles' lifted
        points off other surfaces while it is open."""
        if self._scene is not None:
            yield self._scene
            return
        scene = self._lift_scene if self._lift_scene is not None else self._opaque_scene()
        self._scene, self._lift_scene = scene, None
        with scene:
            if self.mapper is not None:
                self.mapper.share(scene, self.vertices, self.triangles)
            try:
                yield scene
            finally:
                if self.mapper is not None:
                    self.mapper.unshare(scene)
                self._scene = None

    def _opaque_scene(self):
        opaque = self.occluders()
        return core.Scene(opaque.vertices, opaque.triangles, threads=self.settings.threads)

    def _placed(self, part):
        """A tile's points where the core integrates them (``Stream.place``): lifted points kept
        off the opaque occluders' surfaces (``defects.cleared_lifts``) in their scene, the open one
        or one made when first needed (a farm's merge, the one-pass view outside a core call);
        the tile's SurfacePoints and ShadePoints keep the same positions."""
        part.surface = defects.cleared_lifts(self._clearing_scene, part.surface, self.settings.threads)
        part.points = dataclasses.replace(part.points, position=part.surface.position)
        return part

    def _clearing_scene(self):
        if self._scene is not None:
            return self._scene
        if self._lift_scene is None:
            self._lift_scene = self._opaque_scene()
        return self._lift_scene

    def _drop_lift_scene(self) -> None:
        if self._lift_scene is not None:
            self._lift_scene.close()
            self._lift_scene = None

    def sessions(self, scene) -> surfaces.Sessions:
        """The core set up once for all this bake's tiles (``surfaces.Sessions``: a scene per
        occluder set, ``scene`` the opaque one; the passes planned for every point of the bake), so
        each tile is integrated as the whole bake would be in one call."""
        return surfaces.Sessions(self.occluders(), self.integrate_arguments(), self.points_within(), scene)

    def surface_integrator(self, sessions: surfaces.Sessions):
        """``integrate(points, progress=None) -> results``: ``surfaces.integrate`` of SurfacePoints
        through the bake's ``sessions`` (material normals, the pass behind the face, transparency)."""
        done = surfaces.Integration()
        together = self.calls_together()

        def integrate(points, progress=None):
            if not len(points):
                return empty_results(self.settings)
            direct_progress, bounce_progress = bounce_cache.progress_shares(progress, self.bounce)
            results = surfaces.integrate(self.occluders(), points, self.integrate_arguments(), direct_progress,
                                         done, sessions.scene(0), together, sessions)
            self.core_path = done.path
            return bounce_cache.add_indirect(self, results, points, bounce_progress)
        return integrate

    def core_integrator(self, sessions: surfaces.Sessions, scales: dict | None = None):
        """``integrate(tile, points, progress)`` for :meth:`Stream.run`: :meth:`surface_integrator`'s,
        and with adaptive anti-aliasing each image tile refined from its one-point results, its
        halo's and the texture sets' ``scales`` (``addon/tile_antialiasing.py``)."""
        integrate_points = self.surface_integrator(sessions)
        refiner = self._tile_refiner(scales)

        def integrate(tile, part, progress):
            results = integrate_points(part.surface, progress)
            if refiner is None or tile.window is None:
                return results
            halo = self._halo_points(tile, integrate_points)

            def refine_points(points):
                return integrate_points(points, lambda *_: progress(len(part), len(part)))
            scene = sessions.scene(0)
            return refiner.refine(tile, part, results, halo, refine_points, self._lift_clearer(scene),
                                  antialiasing.surface_crossings(scene, self.settings.threads))
        return integrate

    def _tile_refiner(self, scales: dict | None):
        if self.adaptive is None:
            return None
        refiner = tile_antialiasing.TileRefiner(self.adaptive.samples_per_axis, self.adaptive.tolerances, scales)
        self.tile_counts = refiner.counts
        return refiner

    def lattice_scales(self, sessions: surfaces.Sessions) -> dict | None:
        """Adaptive anti-aliasing: the texture sets' scales (``tile_antialiasing.Lattice``), their
        lattice's points made tile by tile and integrated through ``sessions``; None where no
        output needs them (a farm's shard: before :meth:`core_integrator`)."""
        lattice = self._lattice()
        return lattice.scales(self.surface_integrator(sessions)) if lattice is not None else None

    def _lift_clearer(self, scene):
        return antialiasing.lift_clearer(scene, self.settings.threads)

    def _halo_points(self, tile, integrate_points) -> tuple:
        """(TexelSamples, one-point results) of the texels around ``tile`` (``tile_antialiasing.halo_windows``)."""
        texture_set = self.works[tile.target].texture_sets[tile.texture_set]
        parts = [self.stream.make(Tile(tile.target, tile.texture_set, window))
                 for window in tile_antialiasing.halo_windows(tile.window, texture_set.width, texture_set.height)]
        parts = [p for p in parts if len(p)]
        if not parts:
            return _no_samples(texture_set), empty_results(self.settings)
        results = integrate_points(surfaces.SurfacePoints.concatenate([p.surface for p in parts]))
        return joined_samples([p.samples for p in parts], texture_set.width, texture_set.height), results

    def note_refinement(self, counts=None) -> None:
        """The plan's and report's figures of adaptive anti-aliasing once the tiles are refined
        (``counts``: a TileCounts, a farm's shards' added up; default this bake's own)."""
        if counts is not None:
            self.tile_counts = counts
        if self.tile_counts is None or self.adaptive is None:
            return
        self.refinement = self.tile_counts.summary(self.adaptive.samples_per_axis, self.adaptive.tolerances)
        self.plan.antialiasing = self.refinement.line()

    def open_buffers(self) -> None:
        for work in self.works:
            work.open_buffers(self.settings)

    def consume(self, tile, part, results) -> None:
        """Put one tile's core results into its target's buffers (``results.add_tile``)."""
        work = self.works[tile.target]
        add_tile(work, tile, part, tile_values(results, work, part, self.settings))

    def compute(self, progress=None, on_estimate=None, results_of=None) -> Streamed:
        """Integrate every shade point, tile by tile, into the targets' buffers (no ``bpy``: safe
        on a worker thread).  ``progress(done, total)`` returning False raises :class:`Cancelled`
        (nothing is written; the buffers are dropped).  ``results_of(tile, points, progress)``
        stands in for the core (a farm's merge reads the shards' results).

        A bake of more than ESTIMATE_MIN_POINTS points first times a sample of its own points
        (runs of neighbours spread over the bake, ``Stream.estimate``) and sets
        ``plan.timed_seconds``, the expected time of this step; ``on_estimate(seconds)`` is then
        called with it."""
        started = time.perf_counter()
        if results_of is not None:
            self.open_buffers()
            try:
                self.stream.run(results_of, self.consume, progress)
            finally:
                self._drop_lift_scene()
        else:
            with self.core_scene() as scene:
                # Inside core_scene, so that selected to active's rays share the occluders' scene:
                # with adaptive anti-aliasing of an unbounded output the lattice's points, and the
                # call plan (which may make tiles up to the first with a lifted point).
                lattice = self._lattice(progress)
                self.calls_together()
                self.open_buffers()
                if self.stream.expected_points > ESTIMATE_MIN_POINTS:
                    estimate = self.stream.estimate(scene, self.integrate_arguments())
                    if estimate is not None:
                        # The scene's build so far, the sample, and the whole integration still to come.
                        extra = planning.ADAPTIVE_EXTRA_SHARE if self.adaptive is not None else 0.0
                        self.plan.timed_seconds = (time.perf_counter() - started) + estimate.seconds + \
                            bounce_cache.expected_seconds(self.plan.bounces, len(self.triangles),
                                                          self.stream.expected_points * (1.0 + extra), self.settings)
                        self.plan.timed_points = estimate.sample_points
                        if self.adaptive is not None:
                            self.plan.timed_seconds += estimate.seconds * planning.ADAPTIVE_EXTRA_SHARE
                        if on_estimate is not None:
                            on_estimate(self.plan.timed_seconds)
                with self.sessions(scene) as sessions:
                    self.solve_bounce_cache(scene, progress)
                    scales = lattice.scales(self.surface_integrator(sessions)) if lattice is not None else None
                    self.stream.run(self.core_integrator(sessions, scales), self.consume, progress)
            self.note_refinement()
        if not self.stream.points_done:
            self.core_path = "nothing to integrate"
        self._count_points()
        self.seconds["compute"] = time.perf_counter() - started
        return Streamed(self.stream.points_done)

    def solve_bounce_cache(self, scene, progress, tiles=None) -> None:
        """The bounce pass's cache, solved before any tile (of ``tiles``, default all; a farm's
        shard: its own): else the lattice's scales or the first tile solve it inside a call without
        a progress callback, and the bar stood still (the demo: 12 s) with Esc unheard.
        ``progress`` is called with no shade point done yet, so the bake shows as running and a
        False from it cancels (``core.Cancelled``)."""
        total = sum(tile.expected for tile in (self.stream.tiles if tiles is None else tiles))
        if self.bounce is None or not total:
            return
        if progress is not None:
            self.bounce.solve(scene, lambda done, work: progress(0, total))
        self.choose_gathering_points(scene, progress, total)

    def choose_gathering_points(self, scene, progress=None, total: int = 1) -> None:
        """The bounce pass's gathering points, chosen from a texel lattice of every tile of the bake
        (a shard's too: each shard then interpolates as the one-shot bake) and gathered once
        (``bounce_interpolation.Representatives``); ``progress(0, total)`` between tiles, False cancels."""
        if self.bounce is None or self.bounce.spread is not None or \
                self.stream.expected_points < bounce.SPARSE_MIN_POINTS:
            return
        spacing = self.bounce.gather_spacing(scene)
        grids = [bounce_interpolation.grid_around(*self.points_within(), spacing / 2 ** level)
                 for level in range(bounce_interpolation.LEVELS)]
        if grids[0] is None:
            return
        chosen = [bounce_interpolation.Representatives(grid) for grid in grids if grid is not None]
        only = bounce_interpolation.lattice_selector(bounce_interpolation.candidate_stride(self.stream.expected_points))
        for tile in self.stream.tiles:
            if progress is not None and progress(0, total) is False:
                raise core.Cancelled("cancelled before the first tile")
            surface = self.stream.make(tile, only).surface
            frames = bounce.gather_frames(surface)
            for level in chosen:
                level.add(surface.surface_position, *frames)
        shapes = {name: values.shape[1:] for name, values in empty_results(self.settings).items()}
        self.bounce.use_representatives(scene, chosen, shapes, self.stream.expected_points,
                                        None if progress is None else lambda done, work: progress(0, total))

    def _count_points(self) -> None:
        """Each target's exact shade points and range, now that they were made."""
        for work, target_plan, (start, stop) in zip(self.works, self.plan.targets, self.stream.ranges, strict=True):
            work.start, work.stop = start, stop
            target_plan.shade_points, target_plan.exact = stop - start, True
        self._note_empty_targets()

    def _note_empty_targets(self) -> None:
        """The plan's note on each target that got no shade point (once; prepare says it where the
        expected count was exact)."""
        for work in self.works:
            note = defects.nothing_baked_note(work)
            if work.stop == work.start and note not in self.plan.warnings:
                self.plan.warnings.append(note)

    # ------------------------------------------------------------------- the one-pass twin

    def parts(self) -> list:
        """Every tile's points (``tiles.TilePoints``), made once and kept: the one-pass view."""
        if self._parts is None:
            try:
                self._parts = [self.stream.make(tile) for tile in self.stream.tiles]
            finally:
                self._drop_lift_scene()
            start = 0
            for work in self.works:
                work.sampled = work.missed = 0
            for tile, part in zip(self.stream.tiles, self._parts, strict=True):
                work = self.works[tile.target]
                if work.stop == work.start or work.stop < start:
                    work.start = start
                start += len(part)
                work.stop = start
                work.sampled += part.sampled
                work.missed += part.missed
            for work, target_plan in zip(self.works, self.plan.targets, strict=True):
                target_plan.shade_points, target_plan.exact = work.stop - work.start, True
            self._note_empty_targets()
            if self.adaptive is not None:  # the one-pass view's refiners: each target's own texture sets'
                self.adaptive.refiners = {(index, s): refiner for index, target in enumerate(self.stream.targets)
                                          for s, refiner in target.refiners.items()}
            offsets = np.concatenate([[0], np.cumsum([len(p) for p in self._parts])[:-1]]).astype(np.int64)
            for index, work in enumerate(self.works):
                for s, texture_set in enumerate(work.texture_sets):
                    mine = [(p.samples, offset) for t, p, offset in zip(self.stream.tiles, self._parts, offsets,
                                                                          strict=True)
                            if t.target == index and t.texture_set == s]
                    texture_set.samples = joined_samples([m for m, _ in mine], texture_set.width, texture_set.height)
                    texture_set.start = mine[0][1] if mine else work.start
                    texture_set.stop = texture_set.start + len(texture_set.samples)
        return self._parts

    def surface_points(self) -> surfaces.SurfacePoints:
        """Every shade point as ``addon/surface_integration.py`` integrates it, in the bake's order
        (the one-pass view)."""
        return surfaces.SurfacePoints.concatenate([p.surface for p in self.parts()])

    def first_pass_range(self, index: int) -> tuple[int, int]:
        """Target ``index``'s shade points in the bake's order: (start, stop), once they were made
        (by compute or the one-pass view)."""
        return self.works[index].start, self.works[index].stop

    def integrated_points(self, index: int) -> int:
        """Shade points integrated for target ``index``: its one-point pass and, with adaptive
        anti-aliasing, its probes and footprints (not the halos' points integrated again)."""
        start, stop = self.first_pass_range(index)
        extra = self.tile_counts.extra_points.get(index, 0) if self.tile_counts is not None else 0
        return stop - start + extra

    @property
    def positions(self) -> np.ndarray:
        """(Q, 3) every shade point's position, in the bake's order (the one-pass view)."""
        return _concatenated([p.points.position for p in self.parts()], (0, 3))

    @property
    def normals(self) -> np.ndarray:
        """(Q, 3) every shade point's normal, in the bake's order (the one-pass view)."""
        return _concatenated([p.points.normal for p in self.parts()], (0, 3))

    def compute_points(self, progress=None, points=None) -> dict:
        """Every shade point's results from one core call (the one-pass bake): {output: (Q, ...)}
        in the bake's order.  ``points``: only those (indices), for tests that sample a bake.

        With adaptive anti-aliasing (and no ``points``) the tiles are then refined from those
        results (their neighbours' one-point results around them, the texture sets' scales from
        all of them), and the results returned are those of each tile's refined samples, tile by
        tile (the one-point results of a texel that was not refined, the footprints' after), as
        :meth:`write` reads them."""
        started = time.perf_counter()
        self._merged = None
        with self.core_scene() as scene:
            surface = self.surface_points()
            if points is not None:
                surface = surface.subset(np.asarray(points, np.int64))
            if not len(surface):
                self.core_path = "nothing to integrate"
                return empty_results(self.settings)
            with self.sessions(scene) as sessions:
                self.choose_gathering_points(scene)
                integrate = self.surface_integrator(sessions)
                results = integrate(surface, progress)
                if self.adaptive is not None and points is None:
                    results = self._refine_one_pass(results, integrate, scene)
        self.seconds["compute"] = time.perf_counter() - started
        return results

    def _refine_one_pass(self, results: dict, integrate, scene) -> dict:
        """Every image tile refined from the one-pass ``results`` (see :meth:`compute_points`)."""
        spans, start = [], 0
        for part in self.parts():
            spans.append((start, start + len(part)))
            start += len(part)
        by_set: dict = {}
        for index, tile in enumerate(self.stream.tiles):
            if tile.window is not None:
                by_set.setdefault((tile.target, tile.texture_set), []).append(index)
        scales = {}
        for key, indices in by_set.items():
            texture_set = self.works[key[0]].texture_sets[key[1]]
            pixel = np.concatenate([self._parts[i].samples.pixel for i in indices])
            triangle = np.concatenate([self._parts[i].samples.triangle for i in indices])
            values = {name: np.concatenate([np.asarray(v)[slice(*spans[i])] for i in indices])
                      for name, v in results.items()}
            if len(pixel):
                scales[key] = tile_antialiasing.image_scales(values, pixel, triangle, texture_set.width,
                                                             texture_set.height)
        refiner = self._tile_refiner(scales)
        merged, out = [], {name: [] for name in results}
        for index, (tile, part) in enumerate(zip(self.stream.tiles, self.parts(), strict=True)):
            mine = {name: np.asarray(v)[slice(*spans[index])] for name, v in results.items()}
            if tile.window is None:
                merged.append(None)
            else:
                copy = dataclasses.replace(part)
                halo = self._halo_of(tile, by_set[(tile.target, tile.texture_set)], spans, results)
                mine = refiner.refine(tile, copy, mine, halo, integrate, self._lift_clearer(scene),
                                      antialiasing.surface_crossings(scene, self.settings.threads))
                merged.append((copy.samples, copy.frame_triangle, copy.frame_barycentric))
            for name in out:
                out[name].append(mine[name])
        self._merged = merged
        self.note_refinement()
        return {name: np.concatenate(parts) for name, parts in out.items()}

    def _halo_of(self, tile, indices: list, spans: list, results: dict) -> tuple:
        """The one-pass view's (TexelSamples, results) of the texels around ``tile``, from the
        other tiles ``indices`` of its texture set."""
        texture_set = self.works[tile.target].texture_sets[tile.texture_set]
        windows = tile_antialiasing.halo_windows(tile.window, texture_set.width, texture_set.height)
        chosen, values = [], {name: [] for name in results}
        for i in indices:
            samples = self._parts[i].samples
            row, column = np.divmod(samples.pixel, samples.width)
            inside = np.zeros(len(samples), bool)
            for x0, y0, w, h in windows:
                inside |= (column >= x0) & (column < x0 + w) & (row >= y0) & (row < y0 + h)
            keep = np.flatnonzero(inside)
            if len(keep):
                chosen.append(select_samples(samples, keep))
                for name, v in results.items():
                    values[name].append(np.asarray(v)[slice(*spans[i])][keep])
        if not chosen:
            return _no_samples(texture_set), empty_results(self.settings)
        return (joined_samples(chosen, texture_set.width, texture_set.height),
                {name: np.concatenate(v) for name, v in values.items()})

    def _fill_from_points(self, results: dict) -> None:
        """Put per-point results (as :meth:`compute_points` returns them) into the buffers, tile by
        tile (with adaptive anti-aliasing, each tile's refined samples')."""
        self.open_buffers()
        start = 0
        merged = self._merged or [None] * len(self.stream.tiles)
        for tile, part, refined in zip(self.stream.tiles, self.parts(), merged, strict=True):
            if refined is not None:
                samples, frame_triangle, frame_barycentric = refined
                part = dataclasses.replace(part, samples=samples, frame_triangle=frame_triangle,
                                           frame_barycentric=frame_barycentric)
            stop = start + (len(part.samples) if refined is not None else len(part))
            self.consume(tile, part, {name: np.asarray(values)[start:stop] for name, values in results.items()})
            start = stop

    # ------------------------------------------------------------------- write

    def write(self, results, staging=None, previews: bool = False, blender_images: bool = True) -> BakeReport:
        """Write the results (what :meth:`compute` or :meth:`compute_points` returned) into Blender
        and files (main thread).  Files are staged first, so a failure leaves nothing half-written:
        into ``staging`` (an ``addon.staging.Staging``, which the caller commits; the command
        line's) or into one of their own in the OpenEXR folder, committed here.  ``previews``: a
        PNG preview beside each file.  ``blender_images`` False: image targets write their files
        only (the command line without --save-blend: no image in Blender's memory)."""
        started = time.perf_counter()
        if isinstance(results, dict):
            self._fill_from_points(results)
        extra = self.refinement.extra_points if self.refinement is not None else 0  # adaptive's footprints
        report = BakeReport(plan=self.plan, shade_points=self.shade_points + extra, core_path=self.core_path)
        report.misses = {w.object_name: (w.missed, w.sampled) for w in self.works if w.sampled}
        overlap = image_layout.overlaps(self.works) if self.settings.image_layout != "PER_OBJECT" else None
        if overlap:
            report.warnings.append(overlap)
        report.warnings.extend(misses_note(w, self.settings) for w in self.works if w.missed)
        try:
            records = assemble(self.works, self.settings, images.pack_bases(self.settings, self.works))
        except ValueError as error:  # a packing into an image of another size
            raise BakeError(str(error)) from None
        if records.files:
            try:
                if staging is None:
                    report.output_files, notes = output_files.write(records.files, self.exr_directory, previews)
                    report.warnings.extend(notes)
                else:
                    report.output_files = output_files.stage(records.files, staging, previews)
            except (OSError, RuntimeError) as error:
                raise BakeError(f"could not write the files (nothing was written): {error}") from None
            report.files = [str(f.path) for f in report.output_files]
        if blender_images:
            report.images = images.write_images(records.images, report.warnings)
        if self.atlas_uvs:
            image_layout.write_atlas_uv_maps(self.atlas_uvs, report.warnings)
        report.attributes = images.write_attributes(records.attributes, report.warnings)
        report.baked = baked_outputs(self.works, self.settings)
        self.seconds["write"] = time.perf_counter() - started
        report.seconds = dict(self.seconds)
        report.seconds["total"] = sum(self.seconds.get(k, 0.0) for k in ("prepare", "compute", "write"))
        return report

    def close(self) -> None:
        """Free what the tiles needed (the sources' scene, selected to active)."""
        self._drop_lift_scene()
        if self.mapper is not None:
            self.mapper.close()
            self.mapper = None


def empty_results(settings) -> dict:
    """The core's results for no points."""
    return {name: np.zeros((0,) + REGISTRY[name].shape(settings)) for name in settings.outputs}


def _no_samples(texture_set):
    from ..texels import TexelSamples

    return TexelSamples(width=texture_set.width, height=texture_set.height, samples_per_axis=1,
                        pixel=np.zeros(0, np.int64), triangle=np.zeros(0, np.int64), barycentric=np.zeros((0, 3)),
                        coverage=np.zeros((0, 0), np.float32), overlapping_samples=0)


def _concatenated(parts: list, empty_shape: tuple) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(empty_shape)
