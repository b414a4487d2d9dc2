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

from .. import core, output_files, planning
from .. import surface_integration as surfaces
from ..outputs import REGISTRY
from ..results import BakeReport, add_tile, assemble, baked_outputs, misses_note, tile_values
from ..settings import BakeSettings
from ..streaming import Stream
from ..texels import joined_samples
from ..transparency import OccluderSet
from . import defects, image_layout, images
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
                "sh_bands": self.settings.sh_bands, "sh_layout": self.settings.sh_layout}

    def occluders(self) -> OccluderSet:
        return self.occluder_set if self.occluder_set is not None else OccluderSet(self.vertices, self.triangles)

    def calls_together(self) -> bool:
        """Whether the bake's points on their faces take visibility and radiance in one core call
        (so when none of its points is lifted), decided once for every tile.
        WIP (stream-merge): where preparing did not decide it, this makes the tiles' points one by
        one (memory stays one tile's; the time of making them, selected to active's rays included,
        is paid twice, up to the first tile with a lifted point); it should be decided before the
        first tile from the targets' geometry instead (a smooth triangle under a texel, with a
        terminator offset > 0)."""
        if self.together is None:
            parts = self._parts if self._parts is not None else (self.stream.make(t) for t in self.stream.tiles)
            self.together = not any(part.surface.lifted.any() for part in parts)
        return self.together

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
        return core.Scene(opaque.vertices, opaque.triangles)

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

    def core_integrator(self, sessions: surfaces.Sessions):
        """``integrate(tile, points, progress)`` for :meth:`Stream.run`: ``surfaces.integrate``
        through the bake's ``sessions`` (material normals, the pass behind the face, transparency).
        WIP (stream-merge): adaptive anti-aliasing's probe and refinement per tile (with its
        one-texel halo and the bake's scale lattice) is not done here yet."""
        done = surfaces.Integration()
        together = self.calls_together()

        def integrate(_tile, part, progress):
            if not len(part):
                return empty_results(self.settings)
            results = surfaces.integrate(self.occluders(), part.surface, self.integrate_arguments(), progress, done,
                                         sessions.scene(0), together, sessions)
            self.core_path = done.path
            return results
        return integrate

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
        self._refuse_adaptive()
        started = time.perf_counter()
        if results_of is not None:
            self.open_buffers()
            try:
                self.stream.run(results_of, self.consume, progress)
            finally:
                self._drop_lift_scene()
        else:
            with self.core_scene() as scene:
                # WIP: makes the tiles' points once more (inside core_scene, so that selected to
                # active's rays share the occluders' scene).
                self.calls_together()
                self.open_buffers()
                if self.stream.expected_points > ESTIMATE_MIN_POINTS:
                    estimate = self.stream.estimate(scene, self.integrate_arguments())
                    if estimate is not None:
                        # The scene's build so far, the sample, and the whole integration still to come.
                        self.plan.timed_seconds = (time.perf_counter() - started) + estimate.seconds
                        self.plan.timed_points = estimate.sample_points
                        if on_estimate is not None:
                            on_estimate(self.plan.timed_seconds)
                with self.sessions(scene) as sessions:
                    self.stream.run(self.core_integrator(sessions), self.consume, progress)
        if not self.stream.points_done:
            self.core_path = "nothing to integrate"
        self._count_points()
        self.seconds["compute"] = time.perf_counter() - started
        return Streamed(self.stream.points_done)

    def _refuse_adaptive(self) -> None:
        """WIP (stream-merge): refuse what a streamed bake cannot do yet, before any work."""
        if self.adaptive is not None:
            raise NotImplementedError("WIP (stream-merge): adaptive anti-aliasing is not streamed yet (its probe "
                                      "and refinement per tile); bake with Anti-aliasing: Every Texel")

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
            for index, work in enumerate(self.works):
                for s, texture_set in enumerate(work.texture_sets):
                    mine = [p.samples for t, p in zip(self.stream.tiles, self._parts, strict=True)
                            if t.target == index and t.texture_set == s]
                    texture_set.samples = joined_samples(mine, texture_set.width, texture_set.height)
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
        """Shade points integrated for target ``index`` (WIP, stream-merge: with adaptive
        anti-aliasing its probes and footprints are to be added here, as main does)."""
        start, stop = self.first_pass_range(index)
        return stop - start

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
        in the bake's order.  ``points``: only those (indices), for tests that sample a bake."""
        self._refuse_adaptive()
        started = time.perf_counter()
        with self.core_scene() as scene:
            surface = self.surface_points()
            if points is not None:
                surface = surface.subset(np.asarray(points, np.int64))
            if not len(surface):
                self.core_path = "nothing to integrate"
                return empty_results(self.settings)
            done = surfaces.Integration()
            with self.sessions(scene) as sessions:
                results = surfaces.integrate(self.occluders(), surface, self.integrate_arguments(), progress, done,
                                             scene, self.calls_together(), sessions)
            self.core_path = done.path
        self.seconds["compute"] = time.perf_counter() - started
        return results

    def _fill_from_points(self, results: dict) -> None:
        """Put per-point results (as :meth:`compute_points` returns them) into the buffers, tile by tile."""
        self.open_buffers()
        start = 0
        for tile, part in zip(self.stream.tiles, self.parts(), strict=True):
            stop = start + len(part)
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
        report = BakeReport(plan=self.plan, shade_points=self.shade_points, core_path=self.core_path)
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


def _concatenated(parts: list, empty_shape: tuple) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(empty_shape)
