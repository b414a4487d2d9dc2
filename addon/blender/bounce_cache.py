"""What a bake's bounced light needs from Blender (``addon/bounce.py`` does the work, no ``bpy``):
how many bounces, whether any light bounces at all, and the albedo of every occluder triangle.

- **Bounces**: the setting (``BakeSettings.bounces``), else the scene's Cycles diffuse bounce
  limit (Render > Light Paths > Max Bounces > Diffuse), which Cycles' Diffuse bake with Indirect
  obeys.
- **No bounce pass** where nothing bounces: bounces 0, or none of :data:`bounce.BOUNCED_OUTPUTS`
  (irradiance, vector irradiance, sh1, sh) asked for.
- **Albedo**: Cycles' own Diffuse Color bake of each occluding object at its face corners
  (``albedo.py``), interpolated over each triangle; a mesh whose modifiers change its corners
  gets the mean of its corners' albedo, and where the bake cannot run (an object Cycles cannot
  bake) grey :data:`bounce.DEFAULT_ALBEDO`, said in the plan.
"""
from __future__ import annotations

import bpy
import numpy as np

from .. import bounce, planning, sh_layouts
from .. import surface_integration as surfaces
from . import albedo as albedo_module
from .errors import BakeError


def bounce_count(scene, settings) -> tuple[int, str]:
    """(bounces, where the number came from)."""
    if settings.bounces is not None:
        return settings.bounces, "the bake's setting"
    cycles = getattr(scene, "cycles", None)
    if cycles is None:
        return bounce.DEFAULT_BOUNCES, "the default (no Cycles settings)"
    return int(cycles.diffuse_bounces), "Cycles' diffuse bounce limit"


def wanted(scene, settings) -> int:
    """The bounces the bake computes: 0 where nothing bounces (no bounced output, or 0 bounces)."""
    if not bounce.bounced(settings.outputs):
        return 0
    return bounce_count(scene, settings)[0]


def plan_lines(scene, settings, triangles: int) -> list[str]:
    """What the plan says of bounced light: the pass, why, its expected time and error."""
    count, source = bounce_count(scene, settings)
    if not settings.radiance:
        return []
    if not bounce.bounced(settings.outputs):
        return [f"none: {source} says {count}, but no output takes bounced light "
                f"({', '.join(bounce.BOUNCED_OUTPUTS)})"]
    if count == 0:
        return [f"none (0 bounces: {source}); direct light only"]
    nodes = max(bounce.CACHE_NODES, triangles)
    threads = settings.threads or planning.cpu_threads()
    seconds = expected_seconds(count, triangles, 0, settings)
    per_point = bounce.GATHER_RAYS / (bounce.GATHER_RAYS_PER_SECOND * threads)
    return [f"{count} diffuse bounce{'s' if count != 1 else ''} ({source}) of the world's, the lamps' and emissive "
            f"faces' light, added to {', '.join(bounce.bounced(settings.outputs))}: a surface cache of about "
            f"{nodes:,} patches x 2 sides over every occluder (direct light integrated as the bake's own, at "
            f"K <= {bounce.CACHE_RESOLUTION}), {bounce.CACHE_RAYS} stratified closest-hit rays per patch and "
            f"{bounce.GATHER_RAYS} per shade point for the last bounce; expected about {seconds:.1f} s for the "
            f"cache's rays on {threads} threads plus {per_point * 1e3:.2f} ms per shade point "
            f"({bounce.SPARSE_SECONDS_PER_POINT * 1e3:.3f} ms where interpolated, in the Expected time below); "
            f"expected error {bounce.EXPECTED_ERROR}; {bounce.SPARSE_ERROR}",
            "albedo from each occluder's materials (Cycles' Diffuse Color bake); grey "
            f"{bounce.DEFAULT_ALBEDO:g} where a material gives none"]


def expected_seconds(count: int, triangles: int, shade_points: float, settings) -> float:
    """The bounce pass's expected time (``count`` bounces; 0: none) for ``shade_points`` (with
    adaptive anti-aliasing's expected extra points): the cache's rays (its direct light and its
    refinement's are a few ten thousand of the core's points, small beside them: the demo's
    18,688 children, most of them 16 x finer where another surface hovers over a refined patch,
    took 5 s of its 340-460 s on loaded cores) and the final gather's, which cost more each
    (every hit reads the smooth field; a footprint's strata trace as many rays as one point each);
    from ``bounce.SPARSE_MIN_POINTS`` shade points on, the last bounce interpolated from
    representatives, at its measured cost per shade point."""
    if count <= 0 or not bounce.bounced(settings.outputs):
        return 0.0
    threads = settings.threads or planning.cpu_threads()
    rays = 2 * max(bounce.CACHE_NODES, triangles) * (bounce.CACHE_RAYS if count > 1 else 0)
    if shade_points >= bounce.SPARSE_MIN_POINTS:
        return rays / bounce.RAYS_PER_SECOND / threads + shade_points * bounce.SPARSE_SECONDS_PER_POINT
    return (rays / bounce.RAYS_PER_SECOND + shade_points * bounce.GATHER_RAYS / bounce.GATHER_RAYS_PER_SECOND) / threads


def triangle_albedo(context, occluders, warnings: list) -> np.ndarray:
    """(M, 3, 3) RGB albedo at the corners of every occluder triangle (``occluders.pieces``)."""
    result = np.full((len(occluders.triangles), 3, 3), bounce.DEFAULT_ALBEDO)
    baked: dict[str, object] = {}
    failed = []
    for piece in occluders.pieces:
        obj = bpy.data.objects.get(piece.object_name)
        if obj is None or obj.type != "MESH":
            continue
        if piece.object_name not in baked:
            try:
                baked[piece.object_name] = albedo_module.corner_albedo(obj, context=context)
            except (BakeError, RuntimeError) as error:
                baked[piece.object_name] = None
                failed.append(f"'{piece.object_name}' ({error})")
        corners = baked[piece.object_name]
        if corners is None or not len(corners.rgb):
            continue
        depsgraph = context.evaluated_depsgraph_get()
        mesh = obj.evaluated_get(depsgraph).data
        mesh.calc_loop_triangles()
        loops = np.empty(len(mesh.loop_triangles) * 3, np.int64)
        mesh.loop_triangles.foreach_get("loops", loops)
        loops = loops.reshape(-1, 3)
        rows = np.arange(piece.start, piece.start + piece.count)
        local = piece.loop_triangles(rows)
        if len(mesh.loops) == len(corners.rgb) and len(local) and local.max() < len(loops):
            result[rows] = corners.rgb[loops[local]]
        else:  # the modifiers changed the corners: the object's mean albedo
            result[rows] = corners.rgb.mean(axis=0)
    if failed:
        warnings.append(f"bounced light: albedo {bounce.DEFAULT_ALBEDO:g} for {', '.join(failed)}: its Diffuse "
                        "Color bake failed")
    return result


def attach(prepared, scene, view_layer, occluders) -> None:
    """Gives ``prepared`` (a ``bake.PreparedBake``) its bounce solver where light bounces (main
    thread: the albedo of ``occluders``, ``export.Occluders``, is baked now); the cache covers the
    opaque occluders (``prepared.occluders()``, whose Scene the gather traces) and its direct light
    is the bake's own integral."""
    count = wanted(scene, prepared.settings)
    if count <= 0:
        return
    opaque = prepared.occluders()
    corners = None
    if len(opaque.triangles) == len(occluders.triangles) and np.array_equal(opaque.triangles, occluders.triangles):
        with bpy.context.temp_override(scene=scene, view_layer=view_layer):
            corners = triangle_albedo(bpy.context, occluders, prepared.plan.warnings)
    else:
        prepared.plan.warnings.append(f"bounced light: albedo {bounce.DEFAULT_ALBEDO:g} everywhere (transparent or "
                                      "cut-out occluders change the triangles the cache covers)")
    prepared.bounce = bounce.BounceSolver(opaque.vertices, opaque.triangles, corners, count,
                                          lambda points, progress: direct_light(prepared, points, progress),
                                          threads=prepared.settings.threads, partial=opaque.partial)


def direct_light(prepared, points, progress=None) -> np.ndarray:
    """(P, 3) E/pi at the cache's ``points`` as the bake integrates its shade points' (every
    occluder set, the lamps, the world), at the cache's resolution."""
    arguments = dict(prepared.integrate_arguments(), outputs=("irradiance",),
                     resolution=min(prepared.settings.core_resolution, bounce.CACHE_RESOLUTION))
    with prepared.core_scene() as scene:
        return surfaces.integrate(prepared.occluders(), points, arguments, progress, None, scene, True)["irradiance"]


def add_indirect(prepared, results: dict, points, progress=None) -> dict:
    """``results`` at ``points`` with the bounced light added (as they are without a bounce pass)."""
    if prepared.bounce is None:
        return results
    with prepared.core_scene() as scene:
        results = prepared.bounce.add_indirect(scene, results, points, progress)
    layout = prepared.settings.sh_layout
    if "sh" in results and layout != "SLOAN":
        # The core wrote Sloan's SH (PreparedBake.core_sh_layout); the engine's layout of the sum.
        results = dict(results, sh=sh_layouts.convert(results["sh"], layout, surfaces.unit(points.normal)))
    done = prepared.bounce.stats.line()
    kept = [line for line in prepared.plan.bounce_lines if not line.startswith("computed")]
    prepared.plan.bounce_lines = kept + [done]
    return results


def progress_shares(progress, solver):
    """(direct, bounce) callbacks sharing one pass's ``progress(done, total)``: the direct light's
    first third, the bounce pass's the rest (without a solver, ``progress`` and None)."""
    if progress is None or solver is None:
        return progress, None

    def share(start: int, span: int):
        return lambda done, total: progress(start + span * done // max(total, 1), 3 * SHARE_UNITS)
    return share(0, SHARE_UNITS), share(SHARE_UNITS, 2 * SHARE_UNITS)


#: Progress units of a third of a pass.
SHARE_UNITS = 1000
