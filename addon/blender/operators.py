"""Operators: Bake (modal, with a worker thread), Plan, and Cancel.

``silhouette_bake.bake`` run from the UI (INVOKE) prepares the bake on the main thread, runs the
core on a worker thread, polls it from a 0.1 s timer that copies the progress into the panel and
the status bar, and writes the results on the main thread once the core is done.  Esc (or the
panel's Cancel button) sets a flag that the core's progress callback returns, so the core stops
within its next chunk (about 0.15 s); nothing is written.  The core's step streams the shade
points tile by tile (``prepared.py``), so the progress runs over the whole bake.  The timer is always removed.

Called from a script, or in ``--background`` (EXEC), the same operator bakes synchronously: the
twin of the modal path, through the same engine (:func:`addon.blender.bake.bake`).
"""
from __future__ import annotations

import threading
import time

import bpy
from bpy.props import StringProperty

_RUNNING: set = set()


def _settings_or_report(operator, scene):
    from ..settings import BakeSettings

    try:
        return BakeSettings.from_scene(scene)
    except ValueError as error:
        operator.report({"ERROR"}, str(error))
        return None


def _target_names(operator):
    names = [n.strip() for n in operator.targets.split(",") if n.strip()]
    return names or None


def _source_names(operator):
    names = [n.strip() for n in getattr(operator, "sources", "").split(",") if n.strip()]
    return names or None


def _report_lines(operator, level: str, lines) -> None:
    for line in lines:
        operator.report({level}, line)


def _store_plan(context, lines, settings) -> None:
    state = context.window_manager.silhouette_bake
    state.plan_text = "\n".join(lines)
    state.plan_scene = context.scene.name
    state.plan_key = repr(settings.key())


def _redraw(context) -> None:
    wm = context.window_manager
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type in ("PROPERTIES", "VIEW_3D"):
                area.tag_redraw()


class _BakeJob:
    """The worker thread's side of a modal bake: progress and cancel flag, nothing from bpy."""

    def __init__(self, prepared):
        self.prepared = prepared
        self.done_points = 0
        self.total_points = prepared.shade_points
        self.cancel_requested = False
        self.expected_seconds: float | None = None  # from timing a sample of the points, once known
        self.results = None
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self.thread = threading.Thread(target=self._run, name="SilhouetteBake", daemon=True)

    def _progress(self, done: int, total: int) -> bool:
        self.done_points, self.total_points = done, total
        return not self.cancel_requested

    def _estimated(self, seconds: float) -> None:
        self.expected_seconds = seconds

    def _run(self) -> None:
        try:
            self.results = self.prepared.compute(progress=self._progress, on_estimate=self._estimated)
        except BaseException as error:  # reported on the main thread
            self.error = error
        finally:
            self.finished.set()

    @property
    def fraction(self) -> float:
        return self.done_points / self.total_points if self.total_points else 0.0


def cancel_running_bakes() -> None:
    """Stop every running bake (add-on unregistering, file loading) and wait for its thread."""
    for job in list(_RUNNING):
        job.cancel_requested = True
        job.thread.join(timeout=10.0)
    _RUNNING.clear()


class SILHOUETTE_BAKE_OT_bake(bpy.types.Operator):
    """Bake the selected outputs into the selected meshes (Esc cancels)"""

    bl_idname = "silhouette_bake.bake"
    bl_label = "Bake"
    bl_options = {"REGISTER"}

    targets: StringProperty(name="Targets", default="", options={"SKIP_SAVE"},
                            description="Comma-separated object names; empty = the selected mesh objects")
    sources: StringProperty(name="Sources", default="", options={"SKIP_SAVE"},
                            description="Selected to Active: comma-separated source objects; empty = the selected "
                                        "meshes other than the target")

    _timer = None
    _job = None

    @classmethod
    def poll(cls, context):
        if context.scene is None:
            return False
        state = context.window_manager.silhouette_bake
        if state.is_baking:
            cls.poll_message_set("a bake is already running")
            return False
        return True

    # ----------------------------------------------------------------------- synchronous twin

    def execute(self, context):
        from . import bake as engine
        from . import preview

        settings = _settings_or_report(self, context.scene)
        if settings is None:
            return {"CANCELLED"}
        preview.remove()  # its stand-ins must not be in the scene the bake reads
        try:
            report = engine.bake(context, settings, _target_names(self), sources=_source_names(self))
        except Exception as error:  # every failure becomes a report, never a traceback
            self.report({"ERROR"}, engine.describe_error(error))
            return {"CANCELLED"}
        _store_plan(context, report.lines(), settings)
        preview.remember(context.scene, report.baked)
        self._finish_report(report)
        return {"FINISHED"}

    def _finish_report(self, report) -> None:
        _report_lines(self, "INFO", report.lines()[1:])
        for warning in report.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, report.lines()[0])

    # ----------------------------------------------------------------------- modal

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        from . import bake as engine
        from . import preview

        settings = _settings_or_report(self, context.scene)
        if settings is None:
            return {"CANCELLED"}
        preview.remove()
        try:
            prepared = engine.prepare(context, settings, _target_names(self), _source_names(self))
        except Exception as error:
            self.report({"ERROR"}, engine.describe_error(error))
            return {"CANCELLED"}
        _store_plan(context, prepared.plan.lines(), settings)
        _report_lines(self, "INFO", prepared.plan.lines())
        self._settings = settings
        self._job = _BakeJob(prepared)
        _RUNNING.add(self._job)
        state = context.window_manager.silhouette_bake
        state.is_baking, state.progress, state.status = True, 0.0, "Starting"
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(0.1, window=context.window)
        self._started = time.perf_counter()
        self._job.thread.start()
        wm.modal_handler_add(self)
        self._show_status(context)
        return {"RUNNING_MODAL"}

    def _show_status(self, context) -> None:
        job = self._job
        expected = "" if job.expected_seconds is None else f" of about {job.expected_seconds:.0f} s"
        text = (f"Silhouette Bake: {100 * job.fraction:.0f}% ({job.done_points:,} / {job.total_points:,} "
                f"shade points, {time.perf_counter() - self._started:.0f} s{expected})")
        text += "  cancelling..." if job.cancel_requested else "  Esc to cancel"
        state = context.window_manager.silhouette_bake
        state.progress, state.status = job.fraction, text
        context.window_manager.progress_update(int(100 * job.fraction))
        if context.workspace is not None:
            context.workspace.status_text_set(text)
        _redraw(context)

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC" and event.value == "PRESS":
            job.cancel_requested = True
        if event.type != "TIMER" and not job.cancel_requested:
            return {"PASS_THROUGH"}
        if not job.finished.is_set():
            self._show_status(context)
            return {"RUNNING_MODAL"}
        return self._finish(context)

    def _finish(self, context):
        job = self._job
        self._cleanup(context)
        try:
            return self._write(context, job)
        finally:
            job.prepared.close()

    def _write(self, context, job):
        from . import bake as engine

        if job.error is not None:
            # Blender drops the reports of a cancelled modal operator, so the panel says it too.
            message = engine.describe_error(job.error)
            lines = [("Cancelled: " if isinstance(job.error, engine.Cancelled) else "Failed: ") + message]
            _store_plan(context, lines + ["Plan was:"] + ["  " + line for line in job.prepared.plan.lines()],
                        self._settings)
            self.report({"WARNING"} if isinstance(job.error, engine.Cancelled) else {"ERROR"}, message)
            return {"CANCELLED"}
        try:
            report = job.prepared.write(job.results)
        except Exception as error:
            self.report({"ERROR"}, engine.describe_error(error))
            return {"CANCELLED"}
        _store_plan(context, report.lines(), self._settings)
        from . import preview

        preview.remember(context.scene, report.baked)
        self._finish_report(report)
        return {"FINISHED"}

    def cancel(self, context):
        # Blender cancels modal operators itself, e.g. when a file is loaded.
        if self._job is not None:
            self._job.cancel_requested = True
            self._job.thread.join(timeout=10.0)
            self._cleanup(context)
            if not self._job.thread.is_alive():
                self._job.prepared.close()

    def _cleanup(self, context) -> None:
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        _RUNNING.discard(self._job)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        state = wm.silhouette_bake
        state.is_baking, state.progress, state.status = False, 0.0, ""
        _redraw(context)


class SILHOUETTE_BAKE_OT_cancel(bpy.types.Operator):
    """Cancel the running Silhouette Bake (nothing is written)"""

    bl_idname = "silhouette_bake.cancel"
    bl_label = "Cancel Bake"
    bl_options = {"INTERNAL"}

    @classmethod
    def poll(cls, context):
        return bool(_RUNNING)

    def execute(self, context):
        for job in _RUNNING:
            job.cancel_requested = True
        return {"FINISHED"}


class SILHOUETTE_BAKE_OT_plan(bpy.types.Operator):
    """Show what a bake with these settings would compute, and what it would cost"""

    bl_idname = "silhouette_bake.plan"
    bl_label = "Plan"
    bl_options = {"REGISTER"}

    targets: StringProperty(name="Targets", default="", options={"SKIP_SAVE"},
                            description="Comma-separated object names; empty = the selected mesh objects")
    sources: StringProperty(name="Sources", default="", options={"SKIP_SAVE"},
                            description="Selected to Active: comma-separated source objects; empty = the selected "
                                        "meshes other than the target")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        from . import bake as engine

        settings = _settings_or_report(self, context.scene)
        if settings is None:
            return {"CANCELLED"}
        try:
            plan = engine.plan(context, settings, _target_names(self), _source_names(self))
        except Exception as error:
            self.report({"ERROR"}, engine.describe_error(error))
            return {"CANCELLED"}
        lines = plan.lines()
        _store_plan(context, lines, settings)
        _report_lines(self, "INFO", lines)
        return {"FINISHED"}


class SILHOUETTE_BAKE_OT_preview(bpy.types.Operator):
    """Show the last bake's output on the model in the 3D Viewport (again to stop); the materials
    are not touched: a stand-in shows it, and everything is put back when the preview ends"""

    bl_idname = "silhouette_bake.preview"
    bl_label = "Preview on Model"
    bl_options = {"REGISTER"}

    output: StringProperty(name="Output", default="", options={"SKIP_SAVE"},
                           description="The output to show; empty, or the one showing, stops the preview")

    @classmethod
    def poll(cls, context):
        from . import preview

        return context.scene is not None and (preview.is_active() or bool(preview.last_outputs(context.scene)))

    def execute(self, context):
        from . import bake as engine
        from . import preview

        if not self.output or self.output == preview.active_output():
            preview.remove()
            _redraw(context)
            return {"FINISHED"}
        try:
            shown = preview.show(context, preview.last_baked(), self.output)
        except Exception as error:
            self.report({"ERROR"}, engine.describe_error(error))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Previewing {self.output} on {len(shown)} object(s); press Preview again to stop")
        _redraw(context)
        return {"FINISHED"}


classes = (SILHOUETTE_BAKE_OT_bake, SILHOUETTE_BAKE_OT_cancel, SILHOUETTE_BAKE_OT_plan, SILHOUETTE_BAKE_OT_preview)
