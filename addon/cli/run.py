"""One bake from the command line: open, choose, bake with the engine, stage, report, commit."""
from __future__ import annotations

import errno
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from . import report as reporting
from ..output_files import file_name, name_collision, preview_name
from .errors import EXIT_OK, PROG, BatchError, UsageError, one_line
from .files import check_blend_destination, estimated_bytes, is_compressed, writable_folder, write_failure
from .progress import Progress
from .properties import ResolvedSettings, quality_source, resolve_properties
from .report import REPORT_NAME
from .scene import bpy_module, choose_selected_to_active, choose_targets, open_blend
from .signals import Signals

if TYPE_CHECKING:
    from ..settings import BakeSettings

PAUSE_ENV = "SILHOUETTE_BAKE_PAUSE_BEFORE_COMMIT"


@dataclass
class Request:
    """What a run bakes and where, once the file is open."""

    blend: Path
    scene: object
    objects: list
    objects_source: str
    image: bool
    quality: str
    resolution: int
    quality_source: str
    out_dir: Path
    save_blend: Path | None
    resolved: ResolvedSettings | None = None
    settings: BakeSettings | None = None
    write_exr: bool = True            # image targets: whether the OpenEXR files are kept
    sources: list | None = None       # selected to active: --source (None: the engine's default)


class Run:
    """One batch bake: open, choose, bake with the engine, stage, report, commit.  (Imports of
    bpy-side modules happen here, after :func:`_ensure_bpy`.)"""

    def __init__(self, options, argv: list[str], signals: Signals, stdout, stderr):
        self.options = options
        self.argv = argv
        self.signals = signals
        self.stdout = stdout
        self.stderr = stderr
        self.started = time.time()
        self.clock0 = time.perf_counter()
        self.timings: dict[str, float] = {}
        self.warnings: list[str] = []
        self.staging = None
        self.renders: dict = {}           # --previews: {(object, output): rendered picture}

    def cleanup(self) -> None:
        """Remove what this run staged, if anything is left (signals wait meanwhile)."""
        staging, self.staging = self.staging, None
        if staging is not None and staging.folder.exists():
            with self.signals.deferred(raise_after=False):
                staging.discard()

    def say(self, text: str) -> None:
        print(f"{PROG}: {text}", file=self.stderr, flush=True)

    def _open_output_folder(self, request: Request):
        """Removes what killed runs left in the output folder (saying so) and stages this run's
        files beside it: (the staging folder, also kept as self.staging; the notes of what was
        removed)."""
        from .. import staging as staging_files

        try:
            recovered = staging_files.recover(request.out_dir)
        except OSError as error:
            raise UsageError(f"output folder {request.out_dir} is not usable: {error.strerror}") from None
        for note in recovered:
            self.say(note)
        self.staging = writable_folder(request.out_dir, "output folder")
        return self.staging, recovered

    def execute(self) -> int:
        from .. import staging as staging_files

        request = self._resolve()
        staging, recovered = self._open_output_folder(request)
        try:
            settings = self._settings(request)
            prepared, bake_report, progress = self._bake(request, settings, staging)
            t0 = time.perf_counter()
            entries, blend_temporary = self._stage(request, settings, bake_report, staging)
            self.timings["outputs"] = time.perf_counter() - t0
            self.timings["total"] = time.perf_counter() - self.clock0
            report = self._report(request, settings, prepared, bake_report, progress, entries, recovered,
                                  staging.token)
            try:
                staging_files.write_json_atomic(staging.path(REPORT_NAME), report)
            except OSError as error:
                raise write_failure(error, request.out_dir, 1 << 16, REPORT_NAME) from None
            self._pause_before_commit()
            moves, removals = self._commit_plan(staging, request.out_dir, entries, blend_temporary,
                                                request.save_blend, request.write_exr)
            with self.signals.deferred(raise_after=False):
                try:
                    staging.commit(moves, removals)
                except OSError as error:
                    raise write_failure(error, request.out_dir, 1 << 16, "the outputs (renaming them)") from None
        except BaseException:
            self.cleanup()
            raise
        if self.signals.pending:
            self.say(f"{signal.Signals(self.signals.pending).name} arrived while the outputs were being renamed "
                     "into place; they are complete")
            self.signals.pending = None
        self._summary(request, entries, report)
        return EXIT_OK

    def _resolve(self) -> Request:
        """Open the file and settle what to bake and where (UsageError for what is wrong)."""
        bpy = bpy_module()
        from ..settings import BakeSettings

        options = self.options
        t0 = time.perf_counter()
        blend = open_blend(options.blend)
        self.timings["open"] = time.perf_counter() - t0
        scene, view_layer = bpy.context.scene, bpy.context.view_layer
        resolved = resolve_properties(options, scene, blend)
        try:
            settings = BakeSettings.from_properties(resolved.properties(), scene.render)
        except ValueError as error:
            raise UsageError(str(error)) from None
        image = settings.target == "IMAGE"
        sources = None
        if settings.use_selected_to_active:
            objects, objects_source, sources = choose_selected_to_active(
                view_layer, scene, blend, options.objects, options.source, settings.cage_in_use)
            if image:
                choose_targets(view_layer, scene, blend, [objects[0].name], image, settings.uv_map)  # its UV map
        else:
            if options.source:
                raise UsageError("--source needs --selected-to-active (or Selected to Active in the file)")
            objects, objects_source = choose_targets(view_layer, scene, blend, options.objects, image,
                                                     settings.uv_map)
        collision = image and name_collision(ob.name for ob in objects)
        if collision:
            raise UsageError(collision)
        out_dir = Path(resolved.values["exr_directory"])
        write_exr = image and bool(resolved.values["write_exr"])
        save_blend = None
        if options.save_blend:
            save_blend = Path(options.save_blend).expanduser().absolute()
        elif not image:
            save_blend = out_dir / f"{blend.stem}.baked.blend"
        if image and not write_exr:
            if save_blend is None:
                raise UsageError("--no-write-exr (or the file's Write OpenEXR setting) leaves nothing to write: "
                                 "give --save-blend PATH for the images, or --write-exr")
            if options.previews:
                raise UsageError("--previews are made from the OpenEXR files: drop --no-write-exr")
        if options.previews and not image:
            self.warnings.append("--previews applies to image targets; no preview was written")
            self.say(self.warnings[-1])
        if save_blend is not None:
            check_blend_destination(save_blend)
            if save_blend.exists() and os.path.samefile(save_blend, blend):
                self.say(f"--save-blend is the input file: {blend} will be overwritten, as asked")
        return Request(blend, scene, objects, objects_source, image, settings.quality, settings.core_resolution,
                        quality_source(resolved), out_dir, save_blend, resolved, settings, write_exr, sources)

    def _settings(self, request: Request) -> BakeSettings:
        """Image targets: the engine stages every OpenEXR file (the commit moves them where
        --write-exr keeps them)."""
        return request.settings.replace(write_exr=request.image)

    def _bake(self, request: Request, settings: BakeSettings, staging):
        """The engine's three steps (what ``bake()`` runs), with progress on stderr; the
        OpenEXR files and their previews go into the staging folder under their final names.
        (prepared, its BakeReport, the Progress)"""
        from ..blender import bake as engine

        self.say(f"{request.blend.name}, scene '{request.scene.name}': baking {', '.join(settings.outputs)} of "
                 f"{', '.join(ob.name for ob in request.objects)} ({request.objects_source}) -> {request.out_dir}")
        # Blender's images only where something reads them: the saved .blend and the rendered previews.
        blender_images = request.save_blend is not None or bool(self.options.previews)
        try:
            prepared = engine.prepare(request.scene, settings, request.objects, request.sources,
                                      blender_images=blender_images)
            try:
                for line in prepared.plan.lines():
                    self.say("  " + line)
                progress, results = self._compute(prepared)
                bake_report = prepared.write(results, staging, previews=bool(self.options.previews and request.image),
                                             blender_images=blender_images)
            finally:
                prepared.close()
        except engine.BakeError as error:
            if "could not write the files" in str(error):
                raise write_failure(error, request.out_dir, len(request.objects) * estimated_bytes(settings),
                                     "the OpenEXR files") from None
            raise BatchError(one_line(error)) from None
        except (NotImplementedError, MemoryError, engine.core.CoreLibraryError) as error:
            raise BatchError(one_line(engine.describe_error(error))) from None
        for key in ("prepare", "world", "compute", "write"):
            self.timings[key] = prepared.seconds.get(key, 0.0)
        return prepared, bake_report, progress

    def _compute(self, prepared):
        """The core's step of the bake: (the Progress, or what stands in for it in the report, and
        the core's results).  A merge takes the results from the shards instead (``addon/farm``)."""
        progress = Progress(self.stderr)

        def announce(seconds: float) -> None:
            self.say(f"  Expected: {seconds:.1f} s for the core (timed on {prepared.plan.timed_points:,} of about "
                     f"{prepared.shade_points:,} shade points)")

        try:
            results = prepared.compute(progress, on_estimate=announce)
        finally:
            progress.finish()
        return progress, results

    def _report(self, request: Request, settings, prepared, bake_report, progress, entries, recovered,
                run_id: str) -> dict:
        return reporting.build(self, request, settings, prepared, bake_report, progress, entries, recovered, run_id)

    def _stage(self, request: Request, settings: BakeSettings, bake_report, staging):
        """Everything but the report into the staging folder: ({(object, output): entry}, the
        temporary .blend or None)."""
        needed = len(request.objects) * estimated_bytes(settings) if request.image else 0
        needed += request.blend.stat().st_size if request.save_blend is not None else 0
        try:
            entries = self._stage_images(bake_report, staging) if request.image else {}
            blend_temporary = None
            if request.save_blend is not None:
                blend_temporary = self._stage_blend(bake_report, staging, request.blend, request.save_blend,
                                                    request.image)
        except (OSError, RuntimeError) as error:
            raise write_failure(error, request.out_dir, needed, "the outputs") from None
        return entries, blend_temporary

    # ---- staging the outputs

    def _stage_images(self, bake_report, staging) -> dict:
        """The report's entries of the files the engine staged (``addon/output_files.py`` names
        them: ``<object>.<output>[.<image>][.<tile>].exr``, with ``.png`` previews), and with
        --previews the rendered pictures.  {(object, output, image, tile): entry for the report}."""
        entries = {(f.object_name, f.output, f.image, f.tile): f.entry() for f in bake_report.output_files}
        if self.options.previews:
            self.renders = self._render_pictures(bake_report, staging)
        return entries

    def _render_pictures(self, bake_report, staging) -> dict:
        """``<object>.<output>.render.png``: the model with the bake on it, rendered by Cycles
        (``addon/blender/preview.py``).  {(object, output): file name}."""
        from ..blender import preview

        renders = {}
        for baked in bake_report.baked:
            name = file_name(baked.object_name, baked.output, suffix=".render.png")
            preview.render_picture(bpy_module().context, baked, staging.path(name))
            if not os.path.isfile(staging.path(name)):
                raise OSError(errno.EIO, f"Cycles did not write the preview picture {name}")
            renders[(baked.object_name, baked.output)] = name
        return renders

    def _stage_blend(self, bake_report, staging, blend: Path, save_blend: Path, image: bool) -> Path:
        """Save the open file (with the new attributes or packed images) beside ``save_blend``
        under a temporary name, so its relative paths stay right; returns that name.  Compressed
        as the input is.  The copy is read back, because Blender reports a compressed save on a
        full disk as a success (bpy 5.0.1: the file is silently truncated)."""
        bpy = bpy_module()
        if image:  # baked images live only in memory: pack them into the saved file
            for name in bake_report.images:
                picture = bpy.data.images.get(name)
                if picture is not None:
                    picture.pack()
                    picture.use_fake_user = True
        temporary = staging.external(save_blend)
        try:
            bpy.ops.wm.save_as_mainfile(filepath=str(temporary), copy=True, check_existing=False,
                                        relative_remap=True, compress=is_compressed(blend))
        except RuntimeError as error:
            raise OSError(errno.EIO, f"Blender could not save {save_blend.name}: {one_line(error)}") from None
        if not temporary.is_file():
            raise OSError(errno.EIO, f"Blender did not save {save_blend.name}")
        try:
            with bpy.data.libraries.load(str(temporary)) as (_found, _wanted):
                pass
        except (OSError, RuntimeError) as error:
            raise OSError(errno.EIO, f"the saved {save_blend.name} is incomplete: {one_line(error)}") from None
        return temporary

    def _commit_plan(self, staging, out_dir: Path, entries: dict, blend_temporary: Path | None,
                     save_blend: Path | None, write_exr: bool = True):
        moves, removals = [], []
        for entry in entries.values():
            if write_exr:  # else the staged files go with the staging folder
                moves.append((staging.path(entry["file"]), out_dir / entry["file"]))
            if entry["preview"]:
                moves.append((staging.path(entry["preview"]), out_dir / entry["preview"]))
            else:  # a preview of an earlier bake of this object and output would be stale
                removals.append(out_dir / preview_name(entry["file"]))
        for name in self.renders.values():
            moves.append((staging.path(name), out_dir / name))
        for object_name, output, _, _ in entries:  # a picture of an earlier bake would be stale
            if (object_name, output) not in self.renders:
                removals.append(out_dir / file_name(object_name, output, suffix=".render.png"))
        if blend_temporary is not None:
            moves.append((blend_temporary, save_blend))
        moves.append((staging.path(REPORT_NAME), out_dir / REPORT_NAME))  # last: it describes the set
        return moves, removals

    def _pause_before_commit(self) -> None:
        seconds = os.environ.get(PAUSE_ENV)
        if not seconds:
            return
        self.say(f"pausing {float(seconds):g} s before the commit ({PAUSE_ENV})")
        time.sleep(float(seconds))

    def _summary(self, request: Request, entries: dict, report: dict) -> None:
        out_dir, save_blend = request.out_dir, request.save_blend
        lines = [f"Baked {report['shade_points']:,} shade points of {len(report['objects'])} object(s) in "
                 f"{report['timings']['total']:.1f} s (core {report['timings'].get('compute', 0):.1f} s, "
                 f"K = {report['settings']['resolution']}):"]
        for entry in entries.values():
            if request.write_exr:
                lines.append(f"  {out_dir / entry['file']}")
            if entry["preview"]:
                lines.append(f"  {out_dir / entry['preview']}")
        for name in self.renders.values():
            lines.append(f"  {out_dir / name}")
        if save_blend is not None:
            lines.append(f"  {save_blend}")
        lines.append(f"  {out_dir / REPORT_NAME}")
        print("\n".join(lines), file=self.stdout, flush=True)

