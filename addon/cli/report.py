"""report.json: what a run did (its format is in the docstring of ``addon/batch.py``)."""
from __future__ import annotations

import contextlib
import math
import os
import platform
import sys
import time
from pathlib import Path

from .. import platforms
from .properties import ao_distance_source
from .scene import bpy_module

REPORT_NAME = "report.json"
REPORT_FORMAT = 1


def _expected_error(output: str, resolution: int, textured: bool, bounces: int = 0,
                    interpolated: bool = False) -> dict:
    """The presets' measured error that stands for ``output``'s (they were measured on AO and on
    irradiance under an HDRI; the other outputs share one of those integrals); with bounced light
    in it, the bounce pass's (measured against Cycles' Direct + Indirect bakes), plus the
    interpolation's where the last bounce was ``interpolated`` from representatives."""
    from .. import bounce, planning
    from ..outputs import REGISTRY

    if bounces and output in bounce.BOUNCED_OUTPUTS:
        if interpolated:
            return {"metric": "irradiance_relative_rmse",
                    "value": bounce.EXPECTED_RELATIVE_RMSE + bounce.SPARSE_EXTRA_RMSE,
                    "measured_for": f"bounced light ({bounces} bounces): {bounce.EXPECTED_ERROR}; "
                                    f"{bounce.SPARSE_ERROR}"}
        return {"metric": "irradiance_relative_rmse", "value": bounce.EXPECTED_RELATIVE_RMSE,
                "measured_for": f"bounced light ({bounces} bounces): {bounce.EXPECTED_ERROR}"}
    if not REGISTRY[output].radiance or not textured:
        if output == "ao":
            basis = "ao"
        elif not REGISTRY[output].radiance:
            basis = "ao (the visibility integral this output shares)"
        else:  # a uniform world: the output is the world's colour times a visibility integral
            basis = "ao (uniform world: this output is the colour times the visibility integral)"
        return {"metric": "ao_rmse", "value": planning.figure(resolution, "ao_rmse"), "measured_for": basis}
    return {"metric": "irradiance_relative_rmse", "value": planning.figure(resolution, "irradiance_relative_rmse"),
            "measured_for": "irradiance" if output == "irradiance"
            else "irradiance (the radiance integral this output shares)"}


def _plan_dict(plan) -> dict:
    return {"outputs": list(plan.outputs), "quality": plan.quality, "resolution": plan.resolution,
            "world_kind": plan.world_kind, "world_description": plan.world_description,
            "occluder_objects": plan.occluder_objects, "occluder_instances": plan.occluder_instances,
            "occluder_triangles": plan.occluder_triangles, "skipped_objects": list(plan.skipped_objects),
            "threads": plan.threads, "expected_error": plan.error,
            # The core's expected time: timed on a sample of the bake's points where it was (a bake
            # of more than a few thousand points), else from the triangle count.
            "estimated_seconds": plan.seconds if plan.timed_seconds is None else plan.timed_seconds,
            "estimate_basis": ("triangle count" if plan.timed_seconds is None
                               else f"timed on {plan.timed_points} shade points"),
            "estimated_seconds_from_triangles": plan.seconds,
            "not_computed": list(plan.not_computed), "warnings": list(plan.warnings), "lines": plan.lines(),
            "lights": plan.light_summary, "light_lines": list(plan.lights), "materials": list(plan.materials),
            "left_out": [defect.as_dict() for defect in plan.geometry_defects],
            "ao_distance": None if not plan.ao_distance_source else {
                "value": plan.ao_distance if math.isfinite(plan.ao_distance) else None,
                "unbounded": not math.isfinite(plan.ao_distance), "source": plan.ao_distance_source}}


def versions() -> dict:
    """The versions of everything that made the files (report.json's and a shard manifest's)."""
    bpy = bpy_module()
    import numpy

    from .. import core

    try:
        import OpenImageIO
        oiio_version = getattr(OpenImageIO, "__version__", None) or getattr(OpenImageIO, "VERSION_STRING", None)
    except ImportError:
        oiio_version = None
    return {"blender": bpy.app.version_string, "blender_binary": bpy.app.binary_path or "bpy module",
            "python": sys.version.split()[0], "numpy": numpy.__version__, "openimageio": oiio_version,
            "core": core.library_version(), "core_library": core.library_path(), "addon": addon_version(),
            "platform": platforms.current(), "system": platform.platform()}


def addon_version() -> str:
    """The version in blender_manifest.toml."""
    manifest = Path(__file__).resolve().parent.parent / "blender_manifest.toml"
    with contextlib.suppress(OSError):
        for line in manifest.read_text().splitlines():
            key, _, value = line.partition("=")
            if key.strip() == "version":
                return value.strip().strip('"')
    return "unknown"


def iso_time(seconds: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(seconds))


def _file_fields(item: dict, mine: list, request, out_dir) -> dict:
    """An output's files in its report entry: file, path, channels, width, height and preview of
    the only one (null where there are several), and all of them in ``files``."""
    kept = request.write_exr
    files = [{"file": e["file"] if kept else None, "path": str(out_dir / e["file"]) if kept else None,
              "image": e["image"], "tile": e["tile"], "width": e["width"], "height": e["height"],
              "preview": e["preview"], "format": e["format"]} for e in mine]
    single = files[0] if len(files) == 1 else {}
    item.update(file=single.get("file"), path=single.get("path"), channels=mine[0]["channels"] if mine else [],
                width=single.get("width"), height=single.get("height"), preview=single.get("preview"), files=files)
    return item


def build(run, request, settings, prepared, bake_report, progress, entries, recovered, run_id: str) -> dict:
    """report.json of ``run`` (a :class:`~.run.Run`) for its ``request``."""
    from .. import planning
    from ..outputs import REGISTRY

    plan = bake_report.plan
    textured = plan.textured
    interpolated = getattr(prepared, "bounce", None) is not None and prepared.bounce.spread is not None
    out_dir, save_blend = request.out_dir, request.save_blend
    objects = []
    for index, (work, target) in enumerate(zip(prepared.works, plan.targets, strict=True)):
        outputs = []
        for output in settings.outputs:
            item = {"output": output, "label": REGISTRY[output].label,
                    "expected_error": _expected_error(output, settings.core_resolution, textured,
                                                      plan.bounces, interpolated)}
            if work.kind == "IMAGE":
                mine = [e for e in entries.values() if e["output"] == output and work.object_name in e["objects"]]
                _file_fields(item, mine, request, out_dir)
                item["render"] = run.renders.get((work.object_name, output))
            else:
                layout = REGISTRY[output]
                item.update(attributes=[layout.attribute_name(settings.attribute_prefix, g)
                                        for g in layout.groups(settings)],
                            attribute_type=layout.attribute_type, domain=settings.attribute_domain,
                            blend_file=str(save_blend))
            outputs.append(item)
        if settings.packing and work.kind == "IMAGE":  # the packed channels' file (addon/channel_packing.py)
            from ..channel_packing import PACKED, describe

            mine = [e for e in entries.values() if e["output"] == PACKED and work.object_name in e["objects"]]
            item = {"output": PACKED, "label": "Packed channels", "pack": describe(settings.packing)}
            outputs.append(_file_fields(item, mine, request, out_dir))
        objects.append({"name": work.object_name, "shade_points": prepared.integrated_points(index),
                        "core_seconds": progress.seconds_between(*prepared.first_pass_range(index)),
                        "destination": target.destination, "outputs": outputs})
        if work.object_name in bake_report.misses:  # selected to active
            missed, sampled = bake_report.misses[work.object_name]
            unit = "texels" if work.kind == "IMAGE" else "corners"
            objects[-1].update({"sources": list(prepared.sources), f"missed_{unit}": missed,
                                f"sampled_{unit}": sampled})
    measured = planning.load_presets().get("measured", {})
    return {
        "format": REPORT_FORMAT,
        "status": "complete",
        "run": {"id": run_id, "started": iso_time(run.started), "finished": iso_time(time.time()),
                "command": list(sys.argv),
                "arguments": run.argv,
                "cwd": os.getcwd()},
        "versions": versions(),
        "input": {"blend_file": str(request.blend), "scene": request.scene.name},
        "output_folder": str(out_dir),
        "saved_blend": str(save_blend) if save_blend else None,
        "settings": {"outputs": list(settings.outputs), "target": "image" if request.image else "vertex",
                     "width": settings.width, "height": settings.height, "uv_map": settings.uv_map,
                     "quality": settings.quality, "resolution": settings.core_resolution,
                     "quality_source": request.quality_source, "margin": settings.margin,
                     "margin_type": settings.margin_type,
                     "samples_per_axis": settings.samples_per_axis, "threads": settings.threads,
                     "attribute_domain": settings.attribute_domain,
                     "attribute_prefix": settings.attribute_prefix,
                     "bent_normal_space": settings.bent_normal_space, "previews": bool(run.options.previews),
                     "ao_distance_source": ao_distance_source(request.resolved),
                     "lights": settings.lights.lower(), "shading_normals": settings.shading_normals.lower(),
                     "transparency": settings.transparency.lower(),
                     "image_source": settings.image_source, "texel_footprint": settings.texel_footprint,
                     "antialiasing": settings.antialiasing, "write_exr": request.write_exr,
                     "properties": dict(request.resolved.values) if request.resolved else {},
                     "sources": dict(request.resolved.sources) if request.resolved else {}},
        "objects_source": request.objects_source,
        "antialiasing": prepared.refinement.record() if prepared.refinement is not None else None,
        "plan": _plan_dict(plan),
        "expected_error": {
            "text": plan.error, "resolution": settings.core_resolution,
            "ao_rmse": planning.figure(settings.core_resolution, "ao_rmse"),
            "irradiance_relative_rmse": planning.figure(settings.core_resolution, "irradiance_relative_rmse")
            if textured else None,
            "source": f"addon/quality_presets.json, measured by {measured.get('script', '?')} on "
                      f"{measured.get('scene', '?')} against K = {measured.get('reference_resolution', '?')}"},
        "objects": objects,
        "shade_points": bake_report.shade_points,
        "core_path": bake_report.core_path,
        "timings": dict(run.timings),
        "warnings": list(bake_report.warnings) + run.warnings,
        "recovered": list(recovered),
    }
