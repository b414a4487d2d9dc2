"""The bake engine, shared by the UI operator and scripts (``blender -b ... --python``).

    from silhouette_bake.blender.bake import bake          # or addon.blender.bake in the repo
    from silhouette_bake.settings import BakeSettings
    report = bake(bpy.context, BakeSettings(outputs=("ao", "irradiance")), targets=["Suzanne"])
    print("\\n".join(report.lines()))

A bake runs in three steps, so that the UI can run the long one on a worker thread:

1. :func:`prepare` (main thread, reads Blender data): plans the bake (who takes part:
   ``selection.py``; the targets' texture sets: ``texture_sets.py``; the world, the occluders,
   the lamps), reads the world's map (or renders it) and the targets' surfaces, and cuts their
   texels (or corners) into tiles (``addon/tiles.py``; selected to active: the sources' rays
   through ``source_mapping.py``).  No shade point is made yet.
2. :meth:`PreparedBake.compute` (``prepared.py``; any thread, no ``bpy``): makes each tile's
   shade points, integrates them with the core and puts the results into the targets' output
   buffers, one tile at a time (``addon/streaming.py``); the progress callback may cancel
   (:class:`Cancelled`).
3. :meth:`PreparedBake.write` (main thread): turns the buffers into records (``addon/results.py``)
   and writes them: images and attributes (``images.py``), OpenEXR files and previews
   (``addon/output_files.py``).  Nothing is written before this step, and files are staged and
   renamed into place only when all of them were written.

:func:`bake` runs the three in a row.  :func:`plan` computes only the cheap summary (no
vertex is read, nothing is rendered).  Problems the user can fix raise :class:`BakeError` with a
message that says what to do.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import antialiasing, atlas, core, exr, memory, output_files, planning
from ..outputs import REGISTRY
from ..results import BakeReport, TargetWork
from ..settings import BakeSettings
from ..streaming import Stream
from ..tiles import TargetPoints
from ..vertex_samples import loop_vertices
from . import bounce_cache, defects, export, glossy_materials, image_layout
from . import lights as lights_module
from . import materials, target_points
from . import world as world_module
from .ao_distance import ao_distance, cycles_ao_distance, distance_notes
from .errors import BakeError, Cancelled, describe_error
from .prepared import ESTIMATE_MIN_POINTS, PreparedBake
from .selection import Selection, check_cage, select
from .source_mapping import SourceMapper
from .texture_sets import texture_sets, udim_tiles


# --------------------------------------------------------------------------- context

def _resolve(context_or_scene):
    """(scene, view_layer, evaluated depsgraph) from a Context or a Scene.

    A Scene that is not the context's is evaluated for its first view layer (through a context
    override, which makes Blender build that scene's depsgraph)."""
    if isinstance(context_or_scene, bpy.types.Scene):
        scene = context_or_scene
        if bpy.context.scene == scene and bpy.context.view_layer is not None:
            return scene, bpy.context.view_layer, bpy.context.evaluated_depsgraph_get()
        view_layer = scene.view_layers[0]
        with bpy.context.temp_override(scene=scene, view_layer=view_layer):
            depsgraph = bpy.context.evaluated_depsgraph_get()
        return scene, view_layer, depsgraph
    context = context_or_scene if context_or_scene is not None else bpy.context
    return context.scene, context.view_layer, context.evaluated_depsgraph_get()


# --------------------------------------------------------------------------- memory

def _check_memory(need: memory.Need, what: str) -> None:
    """BakeError when ``need`` (``addon/memory.py``) does not fit in 80 % of the memory available now."""
    available = memory.available()
    if available is not None and need.total > 0.8 * available:
        raise BakeError(f"{what} is too large for memory: the bake needs about {need.total / 2**30:.1f} GiB "
                        f"({need.describe()}) and {available / 2**30:.1f} GiB is available. Use a smaller image "
                        "size or fewer outputs")


# --------------------------------------------------------------------------- plan

def _check_target(obj, mesh, settings: BakeSettings) -> str | None:
    """The UV map to use (IMAGE), after checking what the target needs; raises BakeError."""
    if len(mesh.polygons) == 0:
        modifiers = [m.name for m in obj.modifiers if m.show_render]
        why = (f": its modifiers ({', '.join(modifiers)}) leave none" if modifiers and len(obj.data.polygons)
               else ": the mesh is empty" if not len(obj.data.vertices) else "")
        raise BakeError(f"'{obj.name}' has no faces to bake{why}")
    if settings.target == "IMAGE":
        uv = export.uv_layer_name(mesh, settings.uv_map)
        if uv is None:
            if settings.uv_map:
                raise BakeError(f"'{obj.name}' has no UV map '{settings.uv_map}' (it has "
                                f"{[u.name for u in mesh.uv_layers] or 'none'}): pick another or leave it empty "
                                "for the active one")
            raise BakeError(f"'{obj.name}' has no UV map: unwrap it (UV > Unwrap) or bake to colour attributes")
        return uv
    if settings.needs_tangents and export.uv_layer_name(mesh, settings.uv_map) is None:
        raise BakeError(f"'{obj.name}' has no UV map{' ' + repr(settings.uv_map) if settings.uv_map else ''}, which "
                        "tangent space is built from: unwrap it, or bake in world or object space")
    original = obj.data
    if len(mesh.vertices) != len(original.vertices) or len(mesh.loops) != len(original.loops):
        raise BakeError(f"'{obj.name}': its modifiers change the topology ({len(original.vertices)} -> "
                        f"{len(mesh.vertices)} vertices), so results cannot be stored on the mesh's attributes; "
                        "apply the modifiers or bake to an image")
    return None


@dataclass
class _Target:
    """What the plan found out about one target, which prepare builds on."""

    obj: object
    uv: str | None                         # IMAGE: the UV map baked through
    texture_sets: list = field(default_factory=list)


def _target_plan(obj, mesh, settings: BakeSettings, scene=None) -> tuple[planning.TargetPlan, _Target]:
    """What baking ``obj`` (its evaluated ``mesh``) involves; raises BakeError if it cannot."""
    uv = _check_target(obj, mesh, settings)
    if settings.target == "ATTRIBUTE":
        groups = sum(len(REGISTRY[o].groups(settings)) for o in settings.outputs)
        return planning.TargetPlan(obj.name, len(mesh.loops), True,
                                   f"{groups} {settings.attribute_domain.lower()}-domain attributes "
                                   f"'{settings.attribute_prefix}...'"), _Target(obj, uv)
    sets = texture_sets(obj, mesh, settings)
    if settings.texel_density and settings.image_source == "NEW" and settings.image_layout == "PER_OBJECT":
        sets = image_layout.sized_by_density(obj, mesh, uv, sets, settings, scene)
    spp = settings.first_pass_samples ** 2
    areas = export.uv_areas(mesh, uv)
    points = 0
    for s in sets:
        area = areas.sum() if s.triangles is None else areas[s.triangles].sum()
        points += int(min(area, 1.0) * s.width * s.height * spp)
    tiles = [s.tile for s in sets if s.tile is not None]
    if settings.image_source == "NEW":
        image_count = sum(len(REGISTRY[o].groups(settings)) for o in settings.outputs)
        if tiles:
            destination = (f"{image_count} new UDIM images of {len(tiles)} tiles ({', '.join(map(str, tiles))}) "
                           f"{settings.width}x{settings.height} via UV map '{uv}'")
        else:
            size = " + ".join(dict.fromkeys(f"{s.width}x{s.height}" for s in sets))
            density = f" ({settings.texel_density:g} texels per metre)" if settings.texel_density else ""
            destination = f"{image_count} new images {size}{density} via UV map '{uv}'"
    else:
        destination = "image " + ", ".join(f"'{s.image_name}'" + (f" tile {s.tile}" if s.tile else "")
                                           + f" {s.width}x{s.height}" for s in sets) + f" via '{uv}'"
    if settings.write_exr:
        destination += f", {len(settings.outputs) * len(sets)} EXR files"
    return planning.TargetPlan(obj.name, points, False, destination), _Target(obj, uv, sets)


def _memory_need(settings, target_plans, found, occluders, selection, depsgraph, blender_images) -> memory.Need:
    """What the bake will hold at once (``addon/memory.py``): every target's buffers, one tile,
    the scenes and, where written, Blender's images."""
    from ..tiles import TILE_POINTS

    channels = [REGISTRY[o].channel_count(settings) for o in settings.outputs]
    groups = sum(len(REGISTRY[o].groups(settings)) for o in settings.outputs)
    sources = sum(export.triangle_count(ob.evaluated_get(depsgraph).data) for ob in selection.sources)
    need = memory.Need(scene=memory.scene_bytes(occluders.triangle_total + sources))
    # Adaptive anti-aliasing: a tile's refined texels' footprints on top of its one-point pass.
    footprints = 1.0 + (planning.ADAPTIVE_EXTRA_SHARE if settings.adaptive else 0.0)
    for target_plan, target in zip(target_plans, found, strict=True):
        if settings.target == "ATTRIBUTE":
            mesh = target.obj.evaluated_get(depsgraph).data
            need.buffers += memory.corner_buffer_bytes(len(mesh.loops), len(mesh.vertices), channels)
        for texture_set in target.texture_sets:
            texels = texture_set.width * texture_set.height
            need.buffers += memory.texel_buffer_bytes(texels, channels, adjacent_faces=bool(
                settings.margin and settings.margin_type == "ADJACENT_FACES"))
            need.images += memory.image_bytes(texels, groups if blender_images else 0)
        need.tile = max(need.tile, int(memory.tile_bytes(target_plan.shade_points, TILE_POINTS) * footprints))
    return need


def _what(found, settings) -> str:
    """'baking 'Suzanne' at 8192x8192' (the targets), for the memory refusal."""
    names = ", ".join(f"'{t.obj.name}'" for t in found) or "the bake"
    sizes = " + ".join(f"{s.width}x{s.height}" for t in found for s in t.texture_sets)
    return f"baking {names} at {sizes}" if sizes else f"baking {names}"


def _world_is_black(world_plan) -> bool:
    return world_plan.kind == "UNIFORM" and not any(c > 0 for c in world_plan.colour)


def _world_skipped(settings: BakeSettings, world_plan, light_plan, passes: int = 1) -> bool:
    """A black world with lamps, and no AO or bent normal in the radiance outputs' pass (none asked
    for, or in a pass of their own within the AO distance): that pass integrates the lamps alone."""
    return (settings.radiance and light_plan is not None and light_plan.count > 0 and _world_is_black(world_plan)
            and (passes == 2 or not settings.bounded_outputs))


def _lights(settings: BakeSettings, depsgraph, selection, arrays: bool):
    """The bake's lamps (None when they play no part: no radiance output, or lights NONE). The
    shade points lie on the targets, or with selected to active on the sources; the objects the
    bake hides from the occluders (its target and cage) emit nothing either."""
    if not settings.radiance or settings.lights == "NONE":
        return None
    return lights_module.collect(depsgraph, list(selection.targets) + list(selection.sources), arrays=arrays,
                                 hidden=selection.hidden, shown=selection.shown)


def _not_computed(settings: BakeSettings, world_plan, light_plan=None, passes: int = 1) -> list[str]:
    notes = []
    if settings.radiance and settings.lights == "NONE":
        notes.append("lamps and emissive materials (Lights: None)")
    if _world_skipped(settings, world_plan, light_plan, passes) and passes == 2:
        notes.append("the world's integral for the radiance outputs (a black world: only the lamps light them)")
    elif _world_skipped(settings, world_plan, light_plan, passes):
        notes.append("the world's integral (a black world: only the lamps light the targets)")
    if not settings.radiance:
        notes.append("world radiance (no irradiance, vector irradiance or SH asked for): no environment tables, "
                     "no panorama render")
    elif world_plan.kind == "UNIFORM":
        notes.append("environment tables and panorama render (uniform world: closed form)")
    elif world_plan.kind == "ENVIRONMENT_TEXTURE":
        notes.append("panorama render (the environment image is read directly)")
    return notes


def _scene_of(context_or_scene):
    if isinstance(context_or_scene, bpy.types.Scene):
        return context_or_scene
    return (context_or_scene if context_or_scene is not None else bpy.context).scene


def plan(context_or_scene=None, settings: BakeSettings | None = None, targets=None, sources=None) -> planning.Plan:
    """The plan of a bake, computed cheaply (no vertex read, no render; the scene is evaluated at
    its render settings, as the bake will be).  Problems that would stop the bake are listed in
    ``plan.problems`` rather than raised."""
    with export.render_evaluation(_scene_of(context_or_scene)):
        return _survey(*_resolve(context_or_scene), settings, targets, sources).plan


@dataclass
class _Survey:
    """A plan and what it was made from, which prepare builds on."""

    settings: BakeSettings
    plan: planning.Plan
    selection: Selection
    world_plan: object
    occluders: object
    light_plan: object
    targets: list
    shared: object = None      # image_layout.SharedImage of an atlas or shared UV map
    normals: materials.MaterialNormals | None = None
    transparency: materials.MaterialTransparency | None = None


def _survey(scene, view_layer, depsgraph, settings, targets, sources=None, for_bake: bool = False,
            blender_images: bool = True) -> _Survey:
    """The plan.  ``for_bake`` (prepare): a problem raises BakeError instead of being listed,
    and the occluders and lamps are read whole (their arrays), not only counted.
    ``blender_images``: image targets are written into Blender images too (their memory counts)."""
    if settings is None:
        settings = BakeSettings.from_scene(scene)
    world_plan = world_module.plan_world(scene.world, settings.radiance)
    problems, udim_notes = [], []
    try:
        selection = select(view_layer, settings, targets, sources)
        check_cage(selection, depsgraph)
    except BakeError as error:
        if for_bake:
            raise
        problems, selection = [str(error)], Selection([])
    target_plans, found = [], []
    # Every target is checked before any slow step.
    for obj in selection.targets:
        try:
            if settings.target == "IMAGE" and settings.image_source == "NEW" and not settings.use_udim:
                tiles, _ = udim_tiles(obj, obj.evaluated_get(depsgraph).data, settings)
                beyond = [t for t in tiles if t != 1001]
                if beyond:
                    udim_notes.append(f"'{obj.name}': UVs reach UDIM tiles {', '.join(map(str, beyond))} beyond "
                                      "the 0-1 square, which a single image does not hold: turn on UDIM Tiles "
                                      "(--udim) to bake them too")
            target_plan, target = _target_plan(obj, obj.evaluated_get(depsgraph).data, settings, scene)
            if selection.sources:
                target_plan.destination += " " + selection.describe(settings)
            target_plans.append(target_plan)
            found.append(target)
        except (BakeError, NotImplementedError) as error:
            if for_bake:
                raise
            problems.append(str(error))
    shared = None
    if settings.image_layout != "PER_OBJECT" and found:
        try:
            shared = image_layout.share(found, depsgraph, settings, scene)
        except BakeError as error:
            if for_bake:
                raise
            problems.append(str(error))
        else:
            for target_plan, target in zip(target_plans, found, strict=True):
                image_layout.shared_destination(target_plan, target, shared, settings)
    if for_bake and settings.write_exr:
        if not exr.available():
            raise BakeError("OpenEXR output needs the OpenImageIO Python module, which this Blender's Python "
                            "lacks; untick 'Write OpenEXR' or install it")
        collision = settings.target == "IMAGE" and output_files.name_collision(ob.name for ob in selection.targets)
        if collision:
            raise BakeError(collision)
    # Baking, the targets' vertices count in the scene's precision too (a target far from the rest).
    also = [export.world_vertices(ob, depsgraph) for ob in selection.targets] if for_bake else ()
    occluders = export.collect_occluders(depsgraph, arrays=for_bake, hidden=selection.hidden, shown=selection.shown,
                                         also=also)
    if not for_bake and 0 < occluders.triangle_total <= PLAN_CHECKS_TRIANGLES:  # cheap: say what a bake leaves out
        checked = export.collect_occluders(depsgraph, arrays=True, hidden=selection.hidden, shown=selection.shown,
                                           also=[export.world_vertices(ob, depsgraph) for ob in selection.targets])
        occluders.defects, occluders.triangle_total = checked.defects, checked.triangle_total
    if for_bake and occluders.triangle_total == 0:
        raise BakeError("nothing to bake against: the scene has no visible mesh with shadow visibility"
                        + "".join(f"; {d.line()}" for d in occluders.defects))
    try:
        _check_memory(_memory_need(settings, target_plans, found, occluders, selection, depsgraph, blender_images),
                      _what(found, settings))
    except BakeError as error:
        if for_bake:
            raise
        problems.append(str(error))
    light_plan = _lights(settings, depsgraph, selection, arrays=for_bake)
    passes = 2 if settings.bounded_outputs and settings.radiance and ao_distance(scene, settings)[0] < math.inf else 1
    result = planning.Plan(
        outputs=settings.outputs, quality=settings.quality, resolution=settings.core_resolution,
        world_kind=world_plan.kind, world_description=world_plan.description,
        occluder_objects=len(occluders.objects), occluder_instances=occluders.instances,
        occluder_triangles=occluders.triangle_total, skipped_objects=occluders.skipped,
        threads=settings.threads or planning.cpu_threads(),
        not_computed=_not_computed(settings, world_plan, light_plan, passes), targets=target_plans,
        problems=problems, geometry_defects=list(occluders.defects))
    result.warnings.extend(world_plan.notes)
    if settings.target == "IMAGE":
        result.antialiasing = antialiasing.describe(settings)
    if shared is not None:
        result.image_layout = shared.lines(settings.image_layout)
    if settings.bounded_outputs:
        result.ao_distance, result.ao_distance_source = ao_distance(scene, settings)
        result.warnings.extend(distance_notes(result.ao_distance, cycles_ao_distance(scene), occluders.extent))
    if settings.radiance:
        if light_plan is None:
            result.light_summary = "not baked (Lights: None)"
        else:
            result.light_summary = light_plan.summary()
            result.lights = list(light_plan.lines)
            result.warnings.extend(light_plan.warnings)
    result.warnings.extend(udim_notes)
    result.bounce_lines = bounce_cache.plan_lines(scene, settings, occluders.triangle_total)
    result.bounces = bounce_cache.wanted(scene, settings)
    normals = materials.MaterialNormals(settings, selection)
    transparency = materials.MaterialTransparency.survey(settings, occluders)
    result.materials = normals.plan_lines() + transparency.plan_lines()
    result.problems.extend(transparency.problems)
    glossy_materials.add_to_plan(result, selection, settings)
    result.warnings.extend(defects.flattened_notes(occluders, selection.targets))
    if occluders.triangle_total == 0:
        result.problems.append("nothing occludes: no visible mesh with shadow visibility in the scene")
    result.seconds = _expected_seconds(result, occluders.triangle_total, settings, world_plan, light_plan)
    if world_plan.kind == "PANORAMA":
        result.not_computed = [n for n in result.not_computed if "panorama" not in n]
    result.error = planning.expected_error(settings.outputs, settings.core_resolution, result.textured,
                                           lamps=bool(light_plan and light_plan.count))
    result.seconds *= transparency.passes
    return _Survey(settings, result, selection, world_plan, occluders, light_plan, found, shared, normals,
                   transparency)


def _expected_seconds(the_plan, triangles: int, settings, world_plan, light_plan) -> float:
    """The core's expected time for the plan's shade points (and the panorama render, if any)."""
    passes = the_plan.core_passes(settings)
    points = the_plan.shade_points * (1.0 + (planning.ADAPTIVE_EXTRA_SHARE if settings.adaptive else 0.0))
    seconds = planning.estimate_seconds(points, triangles, settings.core_resolution, the_plan.textured,
                                        settings.threads, passes=passes,
                                        **_light_cost(light_plan, world_plan, settings, passes))
    if world_plan.kind == "PANORAMA":
        seconds += planning.load_presets().get("panorama_render_seconds", 0.0)
    return seconds + bounce_cache.expected_seconds(the_plan.bounces, triangles, points, settings)


def _light_cost(light_plan, world_plan, settings, passes: int = 1) -> dict:
    """Keyword arguments of planning.estimate_seconds for the lamps."""
    if light_plan is None or not light_plan.count:
        return {}
    return {"region_lamps": light_plan.region_lamps + light_plan.emissive_faces,
            "delta_lamps": light_plan.lamps - light_plan.region_lamps,
            "world": not _world_skipped(settings, world_plan, light_plan, passes)}


# --------------------------------------------------------------------------- prepare

#: The plan (before a bake) reads the occluders' vertices to list the triangles a bake would leave
#: out up to this many triangles (about a second); beyond, the bake's plan lists them.
PLAN_CHECKS_TRIANGLES = 2_000_000


def prepare(context_or_scene=None, settings: BakeSettings | None = None, targets=None,
            sources=None, blender_images: bool = True) -> PreparedBake:
    """Step 1 (main thread): copy everything the core needs out of Blender.  The geometry is read
    with the scene at its render settings (modifier render levels, as Cycles bakes), which are
    restored before this returns.  ``blender_images`` False: the bake will write image targets
    into files only (``PreparedBake.write``), so Blender's images do not count in its memory."""
    started = time.perf_counter()
    try:
        core.library_version()  # loads the library
    except core.CoreLibraryError as error:
        raise BakeError(f"the Silhouette Bake core library is not built or cannot be loaded. {error}") from None
    with export.render_evaluation(_scene_of(context_or_scene)):
        prepared = _prepare(*_resolve(context_or_scene), settings, targets, sources, blender_images)
    prepared.seconds["prepare"] = time.perf_counter() - started
    return prepared


def _prepare(scene, view_layer, depsgraph, settings, targets, sources=None, blender_images=True) -> PreparedBake:
    survey = _survey(scene, view_layer, depsgraph, settings, targets, sources, for_bake=True,
                     blender_images=blender_images)
    settings, the_plan, selection = survey.settings, survey.plan, survey.selection

    # World: only when an output needs radiance (plan_world says NOT_NEEDED otherwise).
    t0 = time.perf_counter()
    try:
        environment = world_module.environment(survey.world_plan, scene)
    except ValueError as error:
        raise BakeError(str(error)) from None
    world_seconds = time.perf_counter() - t0

    # Blender's baker evaluates the materials first: a bake re-evaluates the scene, so no mesh may be
    # held while it runs.  Triangles that transparency cuts are checked as the scene's are (and a
    # left-out one joins occluders.defects).
    t0 = time.perf_counter()
    occluders = survey.occluders
    survey.normals.bake(scene, view_layer, survey.targets)
    depsgraph = _resolve(scene)[2]
    occluder_set = materials.occluder_set(scene, view_layer, depsgraph, occluders, survey.transparency)
    the_plan.materials = survey.normals.plan_lines() + survey.transparency.plan_lines()
    material_seconds = time.perf_counter() - t0

    left_out = {(d.object_name, d.role): d for d in occluders.defects}
    mapper = (SourceMapper(selection, settings, depsgraph, occluders.precision, left_out, the_plan.warnings)
              if selection.sources else None)
    works, makers, atlas_uvs = [], [], {}
    try:
        for target in survey.targets:
            work, maker = _target_points(target, settings, depsgraph, mapper, survey, left_out, the_plan.warnings,
                                         atlas_uvs)
            works.append(work)
            makers.append(maker)
    except BaseException:
        if mapper is not None:
            mapper.close()
        raise
    stream = Stream(makers)
    # Expected counts (exact once the tiles are made), and the expected time for them.
    for target_plan, maker in zip(the_plan.targets, makers, strict=True):
        target_plan.shade_points, target_plan.exact = maker.expected_points, maker.expected_exact
    the_plan.occluder_triangles = len(occluders.triangles)
    the_plan.geometry_defects = list(left_out.values())
    # A target that surely gets no shade point is said now; the others once their tiles are made.
    the_plan.warnings.extend(defects.nothing_baked_note(work) for work, maker in zip(works, makers, strict=True)
                             if maker.expected_exact and maker.expected_points == 0)
    the_plan.seconds = _expected_seconds(the_plan, len(occluders.triangles), settings, survey.world_plan,
                                         survey.light_plan)
    prepared = PreparedBake(
        settings=settings, plan=the_plan, scene_name=scene.name, vertices=occluders.vertices,
        triangles=occluders.triangles, environment=environment, works=works, stream=stream,
        lights=list(survey.light_plan.lights) if survey.light_plan is not None else [],
        exr_directory=bpy.path.abspath(settings.exr_directory) if settings.write_exr else "",
        sources=[ob.name for ob in selection.sources], mapper=mapper, occluder_set=occluder_set,
        atlas_uvs=atlas_uvs)
    try:
        bounce_cache.attach(prepared, scene, view_layer, occluders)
    except BaseException:
        prepared.close()  # the sources' mapper
        raise
    if settings.adaptive:
        # Its settings and tolerances: the refiners live in the tiles (TargetPoints.refiners,
        # TilePoints.refiner), which compute refines one by one (addon/tile_antialiasing.py).
        prepared.adaptive = antialiasing.AdaptiveBake(works, {}, settings.samples_per_axis,
                                                      antialiasing.tolerances(settings.core_resolution))
    prepared.seconds["world"] = world_seconds
    prepared.seconds["materials"] = material_seconds
    return prepared


def _target_points(target: _Target, settings: BakeSettings, depsgraph, mapper, survey, left_out: dict,
                   notes: list, atlas_uvs: dict) -> tuple[TargetWork, TargetPoints]:
    """One target's work (where its results go) and the maker of its tiles' shade points (with
    its material's normals and glossy roughness).  Its triangles that cannot be baked are left out
    (recorded in ``left_out``: ``defects.checked_surface``); ``notes`` gets how its surface shades,
    unless selected to active's sources hold the points.  An atlas target's UVs there go into
    ``atlas_uvs``."""
    obj = target.obj
    with export.evaluated_mesh(obj, depsgraph) as mesh:
        work = TargetWork(obj.name, settings.target, np.array(obj.matrix_world), uv_map=target.uv or "")
        cage = export.cage_mesh(mesh, obj.matrix_world) if mapper is not None else None
        if settings.needs_tangents:
            work.tangents = target_points.tangent_space(obj, mesh, settings, target.uv)
        shading = target_points.TargetShading(survey.normals, obj.name, export.triangle_materials(mesh))
        uv = target.uv if settings.target == "IMAGE" else None
        surface = defects.checked_surface(obj, mesh, uv, export.terminator_offset(obj), survey.occluders.precision,
                                          left_out, notes if mapper is None else None)
        roughness_of = target_points.target_roughness(obj, mesh, surface, settings, mapper)
        if settings.target == "IMAGE":
            if survey.shared is not None and survey.shared.layout is not None:  # its rectangle of the atlas
                surface = image_layout.in_atlas(surface, survey.shared.pieces[obj.name], survey.shared)
                atlas_uvs[obj.name] = surface.loop_uvs
                work.uv_map = atlas.ATLAS_UV_MAP
            if settings.margin and settings.margin_type == "ADJACENT_FACES":
                work.topology = dataclasses.replace(export.uv_topology(mesh, target.uv), loop_uvs=surface.loop_uvs)
    if settings.target == "IMAGE":
        for texture_set in target.texture_sets:
            texture_set.triangles = surface.usable_subset(texture_set.triangles)
        work.texture_sets = target.texture_sets
        return work, TargetPoints(surface, settings, target.texture_sets, mapper, cage, shading=shading,
                                  roughness_of=roughness_of)
    work.loop_count = surface.loop_count
    work.vertex_count = len(surface.positions)
    work.loop_vertex = loop_vertices(surface)
    return work, TargetPoints(surface, settings, None, mapper, cage, shading=shading, roughness_of=roughness_of)


def bake(context_or_scene=None, settings: BakeSettings | None = None, targets=None, progress=None,
         sources=None) -> BakeReport:
    """Plan, compute and write a bake synchronously (for scripts and ``--background``).

    ``context_or_scene``: a Context or a Scene (None: ``bpy.context``); ``settings``: a
    :class:`BakeSettings` (None: the scene's ``silhouette_bake`` properties); ``targets``: objects
    or names (None: the selected mesh objects; with Selected to Active, the active object);
    ``progress(done, total) -> bool``: called as the shade points are integrated, False cancels
    (raises :class:`Cancelled`, nothing is written); ``sources``: with Selected to Active, the
    objects (or names) baked into the target (None: the other selected meshes).
    Raises :class:`BakeError` for problems the user can fix.
    """
    prepared = prepare(context_or_scene, settings, targets, sources)
    try:
        results = prepared.compute(progress)
        return prepared.write(results)
    finally:
        prepared.close()


__all__ = ["BakeError", "BakeReport", "BakeSettings", "Cancelled", "ESTIMATE_MIN_POINTS", "PreparedBake", "bake",
           "plan", "prepare", "describe_error"]
