"""The bake engine, shared by the UI operator and scripts (``blender -b ... --python``).

    from silhouette_bake.blender.bake import bake          # or addon.blender.bake in the repo
    from silhouette_bake.settings import BakeSettings
    report = bake(bpy.context, BakeSettings(outputs=("ao", "irradiance")), targets=["Suzanne"])
    print("\\n".join(report.lines()))

A bake runs in three steps, so that the UI can run the long one on a worker thread:

1. :func:`prepare` (main thread, reads Blender data): resolves the targets, plans the world and
   reads its map (or renders it), exports the occluders, builds the shade points.
2. :meth:`PreparedBake.compute` (any thread, no ``bpy``): integrates every shade point with the
   core; the progress callback may cancel (:class:`Cancelled`).
3. :meth:`PreparedBake.write` (main thread): writes images, OpenEXR files and attributes.  Nothing
   is written before this step, and files are staged under temporary names and renamed only when
   all of them were written.

:func:`bake` runs the three in a row.  :func:`plan` computes only the cheap summary (no
vertex is read, nothing is rendered).  Problems the user can fix raise :class:`BakeError` with a
message that says what to do.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import core, exr, planning
from .. import selected_to_active as s2a
from ..outputs import LAYOUTS, OutputLayout
from ..settings import BakeSettings
from ..texels import keep_samples, rasterize_uv, texel_image, texel_shade_points, udim_tile_origin, udim_tiles
from ..vertex_samples import corner_shade_points, corners_to_vertices, loop_vertices, samples_to_corners
from . import defects, export
from . import lights as lights_module
from . import world as world_module

Cancelled = core.Cancelled


class BakeError(RuntimeError):
    """A problem the user can fix; the message says what it is and what to do."""


# --------------------------------------------------------------------------- results

@dataclass
class BakeReport:
    """What a finished bake did."""

    plan: planning.Plan
    images: list[str] = field(default_factory=list)          # Blender image names written
    files: list[str] = field(default_factory=list)           # OpenEXR paths written
    attributes: list[str] = field(default_factory=list)      # "object: attribute" written
    shade_points: int = 0
    seconds: dict = field(default_factory=dict)              # per step, and "total"
    core_path: str = ""
    warnings: list[str] = field(default_factory=list)
    #: Selected to active: {target: (texels or corners whose ray found no source, all of them)}.
    misses: dict = field(default_factory=dict)
    #: What went where, for showing it (``addon/blender/preview.py``): a BakedOutput per target and output.
    baked: list = field(default_factory=list)

    def lines(self) -> list[str]:
        s = self.seconds
        out = [f"Baked {self.shade_points:,} shade points in {s.get('total', 0.0):.2f} s "
               f"(prepare {s.get('prepare', 0.0):.2f} s, core {s.get('compute', 0.0):.2f} s, "
               f"write {s.get('write', 0.0):.2f} s; {self.core_path})"]
        if self.images:
            out.append("Images: " + ", ".join(self.images))
        if self.files:
            out.append("Files: " + ", ".join(self.files))
        if self.attributes:
            out.append("Attributes: " + ", ".join(self.attributes))
        out.extend(f"Warning: {w}" for w in self.warnings)
        out.append("Plan was:")
        out.extend("  " + line for line in self.plan.lines())
        return out


@dataclass
class BakedOutput:
    """One output of one target as written: its images ({group: [image names]}, new images or the
    Active Image Nodes' ones) and UV map, or its attributes ({group: name})."""

    object_name: str
    output: str
    target: str                     # IMAGE or ATTRIBUTE
    images: dict = field(default_factory=dict)
    attributes: dict = field(default_factory=dict)
    uv_map: str = ""
    image_source: str = "NEW"


# --------------------------------------------------------------------------- context

def _cycles_ao_distance(scene) -> float | None:
    """World > Ambient Occlusion > Distance, which limits Cycles' AO rays (None without a world)."""
    world = scene.world
    return float(world.light_settings.distance) if world is not None else None


def ao_distance(scene, settings: BakeSettings) -> tuple[float, str]:
    """(the AO distance this bake uses, math.inf = unbounded; where it comes from, in words)."""
    if settings.ao_distance is not None:
        return settings.ao_distance, "set for this bake"
    world = _cycles_ao_distance(scene)
    if world is None:
        return math.inf, "the scene has no world"
    return world, "World > Ambient Occlusion > Distance, which Cycles' AO bake uses"


def _distance_notes(used: float, world: float | None, extent: float) -> list[str]:
    """What a user comparing with Cycles should know about the AO distance."""
    if world is None or used == world or min(used, world) >= extent:
        return []  # as Cycles, or both beyond every occluder
    used_text = "unbounded" if used == math.inf else f"{used:g} m"
    note = (f"Cycles' AO bake of this scene stops at the world's AO distance ({world:g} m) and this bake's AO "
            f"distance is {used_text}, with occluders spanning {extent:.3g} m: where occluders lie between the two "
            "distances the bakes differ (choose 'From the World' to match Cycles)")
    return [note]


def _terminator_offset(obj) -> float:
    """The object's Shadow Terminator > Geometry Offset, which Cycles applies to smooth triangles."""
    return export.terminator_offset(obj)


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


def _targets(view_layer, targets):
    try:
        return export.resolve_targets(view_layer, targets)
    except ValueError as error:
        raise BakeError(str(error)) from None


@dataclass
class _Selection:
    """Who takes part: the targets; for selected to active also the sources and the cage."""

    targets: list
    sources: list = field(default_factory=list)
    cage: object = None

    @property
    def hidden(self) -> set:
        """Objects the bake hides from the occluders (selected to active: the target and cage)."""
        if not self.sources:
            return set()
        return {ob.name for ob in self.targets} | ({self.cage.name} if self.cage is not None else set())

    @property
    def shown(self) -> set:
        return {ob.name for ob in self.sources}


def _named_meshes(names, what: str) -> list:
    found = []
    for item in ([names] if isinstance(names, (str, bpy.types.Object)) else names):
        ob = bpy.data.objects.get(item) if isinstance(item, str) else item
        if ob is None:
            raise BakeError(f"no object named {item!r} (given as {what})")
        if ob.type != "MESH":
            raise BakeError(f"{ob.name!r} is a {ob.type.lower()} object; {what} must be meshes")
        if ob not in found:
            found.append(ob)
    return found


def _selection(view_layer, settings: BakeSettings, targets, sources) -> _Selection:
    """The targets (and sources and cage) of a bake; raises BakeError saying what is missing.

    Selected to active, as in Cycles: the target is the active object (or the one named), the
    sources the other selected meshes (or those named; a selected cage object is not one)."""
    if not settings.use_selected_to_active:
        if sources:
            raise BakeError("source objects were given but Selected to Active is off: turn it on, or leave the "
                            "sources out")
        return _Selection(_targets(view_layer, targets))
    if targets is None:
        active = view_layer.objects.active
        if active is None or active.type != "MESH":
            raise BakeError("Selected to Active bakes into the active object: make the low-poly mesh active and "
                            "select the high-poly sources too")
        chosen = [active]
    else:
        chosen = _targets(view_layer, targets)
    if len(chosen) != 1:
        raise BakeError(f"Selected to Active bakes into one target (the active object), not {len(chosen)}: bake "
                        "the others one at a time")
    target = chosen[0]
    cage = None
    if settings.cage_in_use:
        cage = bpy.data.objects.get(settings.cage_object)
        if cage is None or cage.type != "MESH":
            raise BakeError(f"no valid cage object: {settings.cage_object!r} is not a mesh object; choose another "
                            "or clear Cage Object")
        if cage == target:
            raise BakeError(f"the cage object {cage.name!r} is the target itself; choose a copy of it")
    if sources is None:
        found = [ob for ob in export.selected_mesh_objects(view_layer) if ob != target and ob != cage]
    else:
        found = _named_meshes(sources, "sources")
    if target in found:
        raise BakeError(f"{target.name!r} is the target of the bake; it cannot also be one of its sources")
    if not found:
        raise BakeError(f"Selected to Active needs source objects to bake into {target.name!r}: select them as well "
                        "(the target stays active), or name them")
    return _Selection([target], found, cage)


# --------------------------------------------------------------------------- texture sets

@dataclass
class _TextureSet:
    """Texels of one target object that go to one image (or set of images)."""

    base: str                  # "<object>" (new images) or the existing image's name
    image_name: str | None     # ACTIVE_NODE: the image written into
    width: int
    height: int
    triangles: np.ndarray | None = None    # loop triangles baked into it (None = all)
    samples: object = None                 # TexelSamples
    start: int = 0                         # its shade points in the concatenated arrays
    stop: int = 0
    tile: int | None = None                # UDIM tile number (tiled images), else None

    @property
    def uv_origin(self) -> tuple[int, int]:
        return (0, 0) if self.tile is None else udim_tile_origin(self.tile)

    def file_name(self, layout: OutputLayout) -> str:
        """``<base>_<output>.exr``, or ``<base>_<output>.<tile>.exr`` for a UDIM tile."""
        name = layout.file_name(self.base)
        return name if self.tile is None else f"{name[:-len('.exr')]}.{self.tile}.exr"


def _active_image(material):
    if material is None or material.node_tree is None:
        return None
    node = material.node_tree.nodes.active
    if node is not None and node.type == "TEX_IMAGE" and node.image is not None:
        return node.image
    return None


def _udim_tiles(obj, mesh, settings: BakeSettings, triangles=None):
    uv = export.uv_layer_name(mesh, settings.uv_map)
    if uv is None:
        return {}, 0
    return udim_tiles(export.triangle_uvs(mesh, uv), triangles)


def _texture_sets(obj, mesh, settings: BakeSettings) -> list[_TextureSet]:
    if settings.image_source == "NEW":
        if not settings.use_udim:
            return [_TextureSet(obj.name, None, settings.width, settings.height)]
        tiles, _ = _udim_tiles(obj, mesh, settings)
        if not tiles:
            raise BakeError(f"'{obj.name}': no UV triangle lies in a UDIM tile (UVs from 0 to 10 in u, >= 0 in v)")
        return [_TextureSet(obj.name, None, settings.width, settings.height, triangles, tile=tile)
                for tile, triangles in tiles.items()]
    materials = [slot.material for slot in obj.material_slots]
    if not materials:
        raise BakeError(f"'{obj.name}' has no material: with 'Active Image Node' each material needs an active "
                        "Image Texture node; add one or bake into new images")
    per_triangle = export.triangle_materials(mesh)
    per_triangle = np.clip(per_triangle, 0, len(materials) - 1)
    found: dict[str, tuple] = {}
    for slot in np.unique(per_triangle):
        material = materials[int(slot)]
        image = _active_image(material)
        if image is None:
            what = f"material '{material.name}'" if material is not None else f"material slot {int(slot) + 1} (empty)"
            raise BakeError(f"{what} of '{obj.name}' has no active Image Texture node with an image: select one "
                            "in the Shader Editor, or bake into new images")
        if image.source == "TILED":
            _check_tiled_image(image)
        elif image.size[0] == 0 or image.size[1] == 0:
            raise BakeError(f"image '{image.name}' has no pixels (missing file?)")
        found.setdefault(image.name, (image, []))[1].append(np.flatnonzero(per_triangle == slot))
    sets = []
    for name, (image, parts) in found.items():
        triangles = np.concatenate(parts)
        if image.source != "TILED":
            sets.append(_TextureSet(name, name, image.size[0], image.size[1], triangles))
            continue
        # Every tile of the image, each with the triangles that reach into it (Cycles' UDIM bake).
        reach, _ = _udim_tiles(obj, mesh, settings, triangles)
        for tile in image.tiles:
            if tile.number in reach:
                sets.append(_TextureSet(name, name, tile.size[0], tile.size[1], reach[tile.number], tile=tile.number))
    return sets


def _check_tiled_image(image) -> None:
    if not image.is_float:
        raise BakeError(f"image '{image.name}' is an 8-bit UDIM tile set: baking into UDIM tiles needs a 32-bit float "
                        "tiled image (Image > New, 32-bit Float, Tiled), or bake into new UDIM images")
    for tile in image.tiles:
        if tile.size[0] == 0 or tile.size[1] == 0:
            raise BakeError(f"tile {tile.number} of image '{image.name}' has no pixels: fill it (Image > Fill Tile) "
                            "or remove it")


# --------------------------------------------------------------------------- memory

def available_memory() -> int | None:
    """Bytes of memory available now (Linux: MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _bytes_per_point(outputs) -> int:
    # Rasteriser and shade points (~300 B), the core's inputs and moments (~200 B), the results.
    values = sum(LAYOUTS[o].channel_count for o in outputs)
    return 500 + 16 * values


def _check_memory(points: int, image_texels: int, settings: BakeSettings, what: str) -> None:
    groups = sum(len(LAYOUTS[o].groups) for o in settings.outputs)
    channels = sum(LAYOUTS[o].channel_count + 1 for o in settings.outputs)
    needed = points * _bytes_per_point(settings.outputs) + image_texels * (16 * groups + 16 * channels + 8)
    available = available_memory()
    if available is not None and needed > 0.8 * available:
        raise BakeError(f"{what} is too large for memory: the bake needs about {needed / 2**30:.1f} GiB and "
                        f"{available / 2**30:.1f} GiB is available. Use a smaller image size or fewer outputs")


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


def _target_plan(obj, mesh, settings: BakeSettings) -> planning.TargetPlan:
    """What baking ``obj`` (its evaluated ``mesh``) involves; raises BakeError if it cannot."""
    uv = _check_target(obj, mesh, settings)
    if settings.target == "ATTRIBUTE":
        _check_memory(len(mesh.loops), 0, settings, f"'{obj.name}'")
        groups = sum(len(LAYOUTS[o].groups) for o in settings.outputs)
        return planning.TargetPlan(obj.name, len(mesh.loops), True,
                                   f"{groups} {settings.attribute_domain.lower()}-domain attributes "
                                   f"'{settings.attribute_prefix}...'")
    sets = _texture_sets(obj, mesh, settings)
    texels = sum(s.width * s.height for s in sets)
    size = " + ".join(f"{s.width}x{s.height}" for s in sets)
    _check_memory(texels * settings.samples_per_axis ** 2, texels, settings, f"baking '{obj.name}' at {size}")
    areas = export.uv_areas(mesh, uv)
    spp = settings.samples_per_axis ** 2
    points = 0
    for s in sets:
        area = areas.sum() if s.triangles is None else areas[s.triangles].sum()
        points += int(min(area, 1.0) * s.width * s.height * spp)
    tiles = [s.tile for s in sets if s.tile is not None]
    if settings.image_source == "NEW":
        images = sum(len(LAYOUTS[o].groups) for o in settings.outputs)
        if tiles:
            destination = (f"{images} new UDIM images of {len(tiles)} tiles ({', '.join(map(str, tiles))}) "
                           f"{settings.width}x{settings.height} via UV map '{uv}'")
        else:
            destination = f"{images} new images {settings.width}x{settings.height} via UV map '{uv}'"
    else:
        destination = "image " + ", ".join(f"'{s.image_name}'" + (f" tile {s.tile}" if s.tile else "")
                                           + f" {s.width}x{s.height}" for s in sets) + f" via '{uv}'"
    if settings.write_exr:
        destination += f", {len(settings.outputs) * len(sets)} EXR files"
    return planning.TargetPlan(obj.name, points, False, destination)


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
        return _plan(*_resolve(context_or_scene), settings, targets, sources)


def _check_cage(selection: _Selection, depsgraph) -> None:
    """Cycles' rule: a cage object has the target's faces (after modifiers)."""
    if selection.cage is None:
        return
    target = selection.targets[0].evaluated_get(depsgraph).data
    cage = selection.cage.evaluated_get(depsgraph).data
    if len(target.polygons) != len(cage.polygons) or len(target.loops) != len(cage.loops):
        raise BakeError(f"invalid cage object {selection.cage.name!r}: it must have the same faces as the target "
                        f"{selection.targets[0].name!r} ({len(cage.polygons)} faces and {len(cage.loops)} corners, "
                        f"the target {len(target.polygons)} and {len(target.loops)}); use a moved copy of it")


def _selected_to_active_line(selection: _Selection, settings: BakeSettings) -> str:
    names = ", ".join(ob.name for ob in selection.sources)
    if selection.cage is not None:
        start = f"from the cage {selection.cage.name!r}"
    else:
        start = f"extruded {settings.cage_extrusion:g} m"
        if settings.use_cage:
            start += " along smooth normals (cage)"
    reach = f"max ray distance {settings.max_ray_distance:g} m" if settings.max_ray_distance > 0 else "unlimited rays"
    return f"from {names} (selected to active: rays {start}, {reach})"


def _plan(scene, view_layer, depsgraph, settings, targets, sources=None) -> planning.Plan:
    if settings is None:
        settings = BakeSettings.from_properties(scene.silhouette_bake)
    world_plan = world_module.plan_world(scene.world, settings.radiance)
    selection_problem = None
    try:
        selection = _selection(view_layer, settings, targets, sources)
        _check_cage(selection, depsgraph)
    except BakeError as error:
        selection_problem, selection = str(error), _Selection([])
    occluders = export.collect_occluders(depsgraph, arrays=False, hidden=selection.hidden, shown=selection.shown)
    light_plan = _lights(settings, depsgraph, selection, arrays=False)
    passes = 2 if settings.bounded_outputs and settings.radiance and ao_distance(scene, settings)[0] < math.inf else 1
    result = planning.Plan(
        outputs=settings.outputs, quality=settings.quality, resolution=settings.core_resolution,
        world_kind=world_plan.kind, world_description=world_plan.description,
        occluder_objects=len(occluders.objects), occluder_instances=occluders.instances,
        occluder_triangles=occluders.triangle_total, skipped_objects=occluders.skipped,
        threads=settings.threads or planning.cpu_threads(),
        not_computed=_not_computed(settings, world_plan, light_plan, passes))
    result.warnings.extend(world_plan.notes)
    if settings.bounded_outputs:
        result.ao_distance, result.ao_distance_source = ao_distance(scene, settings)
        result.warnings.extend(_distance_notes(result.ao_distance, _cycles_ao_distance(scene), occluders.extent))
    if settings.radiance:
        if light_plan is None:
            result.light_summary = "not baked (Lights: None)"
        else:
            result.light_summary = light_plan.summary()
            result.lights = list(light_plan.lines)
            result.warnings.extend(light_plan.warnings)
    if selection_problem is not None:
        result.problems.append(selection_problem)
    result.warnings.extend(defects.flattened_notes(occluders, selection.targets))
    for obj in selection.targets:
        try:
            if settings.target == "IMAGE" and settings.image_source == "NEW" and not settings.use_udim:
                tiles, _ = _udim_tiles(obj, obj.evaluated_get(depsgraph).data, settings)
                beyond = [t for t in tiles if t != 1001]
                if beyond:
                    result.warnings.append(f"'{obj.name}': UVs reach UDIM tiles {', '.join(map(str, beyond))} beyond "
                                           "the 0-1 square, which a single image does not hold: turn on UDIM Tiles "
                                           "(--udim) to bake them too")
            result.targets.append(_target_plan(obj, obj.evaluated_get(depsgraph).data, settings))
            if selection.sources:
                result.targets[-1].destination += " " + _selected_to_active_line(selection, settings)
        except (BakeError, NotImplementedError) as error:
            result.problems.append(str(error))
    if occluders.triangle_total == 0:
        result.problems.append("nothing occludes: no visible mesh with shadow visibility in the scene")
    result.seconds = planning.estimate_seconds(result.shade_points, occluders.triangle_total,
                                               settings.core_resolution, result.textured, settings.threads,
                                               passes=result.core_passes(settings),
                                               **_light_cost(light_plan, world_plan, settings, passes))
    if world_plan.kind == "PANORAMA":
        result.not_computed = [n for n in result.not_computed if "panorama" not in n]
        result.seconds += planning.load_presets().get("panorama_render_seconds", 0.0)
    result.error = planning.expected_error(settings.outputs, settings.core_resolution, result.textured,
                                           lamps=bool(light_plan and light_plan.count))
    return result


def _light_cost(light_plan, world_plan, settings, passes: int = 1) -> dict:
    """Keyword arguments of planning.estimate_seconds for the lamps."""
    if light_plan is None or not light_plan.count:
        return {}
    return {"region_lamps": light_plan.region_lamps + light_plan.emissive_faces,
            "delta_lamps": light_plan.lamps - light_plan.region_lamps,
            "world": not _world_skipped(settings, world_plan, light_plan, passes)}


# --------------------------------------------------------------------------- prepare

@dataclass
class _TargetWork:
    object_name: str
    kind: str                              # IMAGE or ATTRIBUTE
    matrix_world: np.ndarray
    start: int = 0
    stop: int = 0
    texture_sets: list = field(default_factory=list)
    points: object = None                  # ShadePoints (ATTRIBUTE)
    loop_count: int = 0
    vertex_count: int = 0
    loop_vertex: np.ndarray | None = None
    sampled: int = 0                       # selected to active: texels (corners) that sent rays
    missed: int = 0                        # ... and those whose rays found no source
    uv_map: str = ""                       # IMAGE: the UV map baked through
    tangents: object = None                # TangentSpace, where an output is in tangent space
    frames: list = field(default_factory=list)  # (triangle, barycentric) of the target per point, in order

    def frame_points(self):
        """(triangle, barycentric) on the target of each of this work's shade points."""
        return (np.concatenate([t for t, _ in self.frames]), np.concatenate([b for _, b in self.frames]))


@dataclass
class PreparedBake:
    """Everything the core needs, copied out of Blender; see the module docstring."""

    settings: BakeSettings
    plan: planning.Plan
    scene_name: str
    vertices: np.ndarray
    triangles: np.ndarray
    environment: object
    positions: np.ndarray
    normals: np.ndarray
    works: list
    lights: list = field(default_factory=list)   # addon.lights objects (empty: none)
    seconds: dict = field(default_factory=dict)
    exr_directory: str = ""
    core_path: str = ""
    sources: list = field(default_factory=list)    # selected to active: the sources' names
    #: The core's Scene of the occluders when preparing needed it (to keep lifted points off other
    #: surfaces); compute() reuses it instead of building another.
    core_scene: object = field(default=None, repr=False, compare=False)

    @property
    def shade_points(self) -> int:
        return len(self.positions)

    def integrate_arguments(self) -> dict:
        """The keyword arguments of the core's ``Scene.integrate`` (and ``estimate``) for this bake
        but the points and progress: :meth:`compute` and a shard of the bake (``addon/farm``) use
        the same, so their results are the same."""
        distance = self.plan.ao_distance
        return {"outputs": self.settings.outputs, "resolution": self.settings.core_resolution,
                "environment": self.environment, "max_distance": None if distance == math.inf else distance,
                "threads": self.settings.threads, "lights": self.lights or None}

    def compute(self, progress=None, on_estimate=None) -> dict:
        """Integrate every shade point (no ``bpy``: safe on a worker thread).  ``progress(done,
        total)`` returning False raises :class:`Cancelled`.  Returns the core's outputs.

        A bake of more than ESTIMATE_MIN_POINTS points first times a sample of its own points
        (``core.Scene.estimate``) and sets ``plan.timed_seconds``, the expected time of this
        step; ``on_estimate(seconds)`` is then called with it."""
        started = time.perf_counter()
        arguments = self.integrate_arguments()  # no shade point still gives each output its shape
        owned = self.core_scene is None
        scene = core.Scene(self.vertices, self.triangles) if owned else self.core_scene
        try:
            if self.shade_points > ESTIMATE_MIN_POINTS:
                estimate = scene.estimate(self.positions, self.normals, **arguments)
                # The scene's build so far, the sample, and the whole integration still to come.
                self.plan.timed_seconds = (time.perf_counter() - started) + estimate["seconds"]
                self.plan.timed_points = estimate["sample_points"]
                if on_estimate is not None:
                    on_estimate(self.plan.timed_seconds)
            results = scene.integrate(self.positions, self.normals, progress=progress, **arguments)
            self.core_path = scene.last_integration["path"]
        finally:
            if owned:
                scene.close()
        self.seconds["compute"] = time.perf_counter() - started
        return results

    def write(self, results: dict) -> BakeReport:
        """Write the results into Blender and files (main thread).  Files are staged first, so
        a failure leaves nothing half-written."""
        started = time.perf_counter()
        report = BakeReport(plan=self.plan, shade_points=self.shade_points, core_path=self.core_path)
        report.misses = {w.object_name: (w.missed, w.sampled) for w in self.works if w.sampled}
        report.warnings.extend(_misses_note(w, self.settings) for w in self.works if w.missed)
        results = _post_process(results, self)
        image_writes, attribute_writes, file_writes = [], [], []
        for work in self.works:
            if work.kind == "IMAGE":
                _assemble_images(work, results, self.settings, image_writes, file_writes, self.exr_directory)
            else:
                _assemble_attributes(work, results, self.settings, attribute_writes)
        try:
            staged = exr.StagedFiles()
            with staged:
                for path, pixels, channels, attributes in file_writes:
                    staged.stage(path, pixels, channels, attributes)
                report.files = [str(p) for p in staged.commit()]
        except (OSError, RuntimeError) as error:
            raise BakeError(f"could not write the OpenEXR files (nothing was written): {error}") from None
        report.images = _write_images(image_writes, report.warnings)
        report.attributes = _write_attributes(attribute_writes, report.warnings)
        report.baked = _baked_outputs(self.works, self.settings)
        self.seconds["write"] = time.perf_counter() - started
        report.seconds = dict(self.seconds)
        report.seconds["total"] = sum(self.seconds.get(k, 0.0) for k in ("prepare", "compute", "write"))
        return report


# Bakes of fewer points take well under a second: they are not worth timing beforehand.
ESTIMATE_MIN_POINTS = 4096


def prepare(context_or_scene=None, settings: BakeSettings | None = None, targets=None,
            sources=None) -> PreparedBake:
    """Step 1 (main thread): copy everything the core needs out of Blender.  The geometry is read
    with the scene at its render settings (modifier render levels, as Cycles bakes), which are
    restored before this returns."""
    started = time.perf_counter()
    try:
        core._load_library()
    except core.CoreLibraryError as error:
        raise BakeError(f"the Silhouette Bake core library is not built or cannot be loaded. {error}") from None
    with export.render_evaluation(_scene_of(context_or_scene)):
        prepared = _prepare(*_resolve(context_or_scene), settings, targets, sources)
    prepared.seconds["prepare"] = time.perf_counter() - started
    return prepared


class _SourceMapper:
    """Selected to active: the rays from a target's samples to the sources and the shade points
    where they hit (``addon/selected_to_active.py``)."""

    def __init__(self, selection: _Selection, settings: BakeSettings, depsgraph, limit=None, left_out=None,
                 notes=None):
        self.settings = settings
        self.surfaces = []
        for ob in selection.sources:
            with export.evaluated_mesh(ob, depsgraph) as mesh:
                self.surfaces.append(checked_surface(ob, mesh, None, limit, left_out, notes, "source"))
        vertices, triangles, self.first_triangle = s2a.source_soup(self.surfaces)
        if len(triangles) == 0:
            raise BakeError(f"the sources ({', '.join(ob.name for ob in selection.sources)}) have no faces to bake "
                            "from")
        try:
            self.scene = core.Scene(vertices, triangles)
        except ValueError as error:
            raise BakeError(f"the sources cannot be used: {error}") from None
        self.cage = None
        if selection.cage is not None:
            with export.evaluated_mesh(selection.cage, depsgraph) as mesh:
                self.cage = export.cage_mesh(mesh, selection.cage.matrix_world)

    def rays(self, target, triangle, barycentric):
        """(origins, directions) of the rays from samples (triangle, barycentric) of ``target``
        (a CageMesh)."""
        settings = self.settings
        if self.cage is not None:
            try:
                return s2a.cage_rays(target, self.cage, triangle, barycentric)
            except ValueError as error:
                raise BakeError(f"invalid cage object {settings.cage_object!r}: {error}; it must have the same "
                                "faces as the target") from None
        return s2a.extrusion_rays(target, triangle, barycentric, settings.cage_extrusion,
                                  smooth_everywhere=settings.use_cage)

    def cast(self, origins, directions):
        return s2a.cast(self.scene, self.first_triangle, origins, directions, self.settings.max_ray_distance,
                        self.settings.threads)

    def map(self, target, triangle, barycentric, destinations):
        """(hits, shade points on the sources) for samples (triangle, barycentric) of ``target``
        whose results go to ``destinations`` (pixels or loops)."""
        hits = self.cast(*self.rays(target, triangle, barycentric))
        return hits, s2a.source_shade_points(self.surfaces, hits, destinations)

    def texels(self, target, surface, texture_set, settings):
        """(samples, shade points) of one texture set: the texels' rays to the sources, misses left
        out; Cycles' footprint lies on the hit source triangle (see
        s2a.cycles_source_footprint); the whole-texel footprint sends a ray per sample."""
        cycles = settings.texel_footprint == "CYCLES" and settings.samples_per_axis > 1
        samples = rasterize_uv(surface.triangle_uvs(), texture_set.width, texture_set.height,
                               triangles=texture_set.triangles,
                               samples_per_axis=1 if cycles else settings.samples_per_axis,
                               uv_origin=texture_set.uv_origin, footprint=settings.texel_footprint)
        origins, directions = self.rays(target, samples.triangle, samples.barycentric)
        hits = self.cast(origins, directions)
        if cycles:
            kept, jittered = s2a.cycles_source_footprint(self.surfaces, hits, directions, surface, samples,
                                                         settings.samples_per_axis, texture_set.uv_origin)
            return samples, kept, s2a.source_shade_points(self.surfaces, jittered, kept.pixel)
        return samples, keep_samples(samples, hits.hit), s2a.source_shade_points(self.surfaces, hits, samples.pixel)

    def close(self) -> None:
        self.scene.close()


def checked_surface(obj, mesh, uv, limit, left_out: dict, notes, role: str = "target"):
    """defects.checked_surface, its ValueError (nothing left to bake) as a BakeError."""
    try:
        return defects.checked_surface(obj, mesh, uv, _terminator_offset(obj), limit, left_out, notes, role)
    except ValueError as error:
        raise BakeError(str(error)) from None


def _misses_note(work, settings: BakeSettings) -> str:
    what = "texels" if work.kind == "IMAGE" else "face corners"
    reach = (f"within the Max Ray Distance of {settings.max_ray_distance:g} m" if settings.max_ray_distance > 0
             else "along their rays")
    fill = ("they hold no value (alpha 0) and the margin fills them from their neighbours, as Cycles does"
            if work.kind == "IMAGE" else "their vertices average the corners that found one")
    return (f"selected to active: {work.missed:,} of {work.sampled:,} {what} of {work.object_name!r} found no "
            f"source {reach}; {fill}. Raise Extrusion or Max Ray Distance, or use a cage, to reach the sources")


def _prepare(scene, view_layer, depsgraph, settings, targets, sources=None) -> PreparedBake:
    if settings is None:
        settings = BakeSettings.from_properties(scene.silhouette_bake)
    selection = _selection(view_layer, settings, targets, sources)
    _check_cage(selection, depsgraph)
    objects = selection.targets
    # Check every target before any slow step (raises BakeError / NotImplementedError).
    for obj in objects:
        _target_plan(obj, obj.evaluated_get(depsgraph).data, settings)
    if settings.write_exr and not exr.available():
        raise BakeError("OpenEXR output needs the OpenImageIO Python module, which this Blender's Python "
                        "lacks; untick 'Write OpenEXR' or install it")
    the_plan = _plan(scene, view_layer, depsgraph, settings, objects, selection.sources or None)

    # World: only when an output needs radiance (plan_world says NOT_NEEDED otherwise).
    t0 = time.perf_counter()
    world_plan = world_module.plan_world(scene.world, settings.radiance)
    try:
        environment = world_module.environment(world_plan, scene)
    except ValueError as error:
        raise BakeError(str(error)) from None
    world_seconds = time.perf_counter() - t0

    occluders = export.collect_occluders(depsgraph, arrays=True, hidden=selection.hidden, shown=selection.shown,
                                         also=[export.world_vertices(ob, depsgraph) for ob in objects])
    light_plan = _lights(settings, depsgraph, selection, arrays=True)
    if len(occluders.triangles) == 0:
        raise BakeError("nothing to bake against: the scene has no visible mesh with shadow visibility"
                        + "".join(f"; {d.line()}" for d in occluders.defects))
    left_out = {(d.object_name, d.role): d for d in occluders.defects}

    mapper = (_SourceMapper(selection, settings, depsgraph, occluders.precision, left_out, the_plan.warnings)
              if selection.sources else None)
    works, positions, normals, surface_positions = [], [], [], []
    offset = 0
    try:
        for obj in objects:
            with export.evaluated_mesh(obj, depsgraph) as mesh:
                uv = _check_target(obj, mesh, settings)
                work = _TargetWork(obj.name, settings.target, np.array(obj.matrix_world))
                work.uv_map = uv or ""
                target_cage = export.cage_mesh(mesh, obj.matrix_world) if mapper is not None else None
                if settings.needs_tangents:
                    work.tangents = _tangent_space(obj, mesh, settings, uv)
                surface = checked_surface(obj, mesh, uv, occluders.precision, left_out,
                                          the_plan.warnings if mapper is None else None)
                if settings.target == "IMAGE":
                    sets = _texture_sets(obj, mesh, settings)
                    for texture_set in sets:
                        texture_set.triangles = surface.usable_subset(texture_set.triangles)
                        if mapper is None:
                            points, samples = texel_shade_points(surface, texture_set.width, texture_set.height,
                                                                 triangles=texture_set.triangles,
                                                                 samples_per_axis=settings.samples_per_axis,
                                                                 uv_origin=texture_set.uv_origin,
                                                                 footprint=settings.texel_footprint)
                        else:
                            every, samples, points = mapper.texels(target_cage, surface, texture_set, settings)
                            work.sampled += int(every.mask.sum())
                            work.missed += int(every.mask.sum() - samples.mask.sum())
                        texture_set.samples = samples
                        if work.tangents is not None:  # the target's own point of each sample
                            work.frames.append((samples.triangle, samples.barycentric))
                        texture_set.start, texture_set.stop = offset, offset + len(points)
                        offset += len(points)
                        positions.append(points.position)
                        normals.append(points.normal)
                        surface_positions.append(points.surface_position)
                    work.texture_sets = sets
                else:
                    points = corner_shade_points(surface)
                    frame = (points.triangle, points.barycentric)
                    if mapper is not None:
                        hits, points = mapper.map(target_cage, points.triangle, points.barycentric, points.target)
                        work.sampled, work.missed = len(hits.source), hits.misses
                        frame = (frame[0][hits.hit], frame[1][hits.hit])
                    if work.tangents is not None:
                        work.frames.append(frame)
                    work.points = points
                    work.loop_count = surface.loop_count
                    work.vertex_count = len(surface.positions)
                    work.loop_vertex = loop_vertices(surface)
                    work.start, work.stop = offset, offset + len(points)
                    offset += len(points)
                    positions.append(points.position)
                    normals.append(points.normal)
                    surface_positions.append(points.surface_position)
                works.append(work)
            if settings.target == "IMAGE":
                work.start, work.stop = work.texture_sets[0].start, work.texture_sets[-1].stop
    finally:
        if mapper is not None:
            mapper.close()
    if settings.target == "IMAGE" and settings.write_exr:
        _check_file_names(works, settings)
    # Exact counts now that the shade points exist.
    for target_plan, work in zip(the_plan.targets, works, strict=True):
        target_plan.shade_points, target_plan.exact = work.stop - work.start, True
    the_plan.occluder_triangles = len(occluders.triangles)
    the_plan.geometry_defects = list(left_out.values())
    the_plan.warnings.extend(defects.nothing_baked_note(work) for work in works if work.stop == work.start)
    # Again with the exact point count (the panorama term as in plan(), so the two agree).
    if light_plan is not None:  # exact counts now that the emissive faces are read
        the_plan.light_summary = light_plan.summary()
        the_plan.lights = list(light_plan.lines)
    the_plan.seconds = planning.estimate_seconds(offset, len(occluders.triangles), settings.core_resolution,
                                                 the_plan.textured, settings.threads,
                                                 passes=the_plan.core_passes(settings),
                                                 **_light_cost(light_plan, world_plan, settings,
                                                               the_plan.core_passes(settings)))
    if world_plan.kind == "PANORAMA":
        the_plan.seconds += planning.load_presets().get("panorama_render_seconds", 0.0)
    positions, core_scene = defects.cleared_lifts(occluders, positions, surface_positions, settings.threads)
    prepared = PreparedBake(
        settings=settings, plan=the_plan, scene_name=scene.name, vertices=occluders.vertices,
        triangles=occluders.triangles, environment=environment, positions=positions,
        normals=np.concatenate(normals) if normals else np.zeros((0, 3)), works=works, core_scene=core_scene,
        lights=list(light_plan.lights) if light_plan is not None else [],
        exr_directory=bpy.path.abspath(settings.exr_directory) if settings.write_exr else "",
        sources=[ob.name for ob in selection.sources])
    prepared.seconds["world"] = world_seconds
    return prepared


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
    results = prepared.compute(progress)
    return prepared.write(results)


# --------------------------------------------------------------------------- write-back

def _baked_outputs(works, settings: BakeSettings) -> list:
    out = []
    for work in works:
        for key in settings.outputs:
            layout = LAYOUTS[key]
            entry = BakedOutput(work.object_name, key, work.kind, uv_map=work.uv_map,
                                image_source=settings.image_source)
            for group in layout.groups:
                if work.kind == "IMAGE":
                    names = [t.image_name or layout.image_name(t.base, group) for t in work.texture_sets]
                    entry.images[group] = list(dict.fromkeys(names))
                else:
                    entry.attributes[group] = layout.attribute_name(settings.attribute_prefix, group)
            out.append(entry)
    return out


def tile_pixels(image) -> dict:
    """{tile number: (H, W, 4) float32 bottom-up pixels} of a UDIM image, through its tiles saved
    as OpenEXR files into a temporary folder (``Image.pixels`` reaches only the first tile)."""
    import shutil
    import tempfile

    folder = tempfile.mkdtemp(prefix="silhouette-bake-tiles-")
    file_format = image.file_format
    try:
        image.file_format = "OPEN_EXR"
        image.save(filepath=os.path.join(folder, "tile.<UDIM>.exr"))
        return {tile.number: np.asarray(exr.read_exr(os.path.join(folder, f"tile.{tile.number}.exr"))[0], np.float32)
                for tile in image.tiles}
    finally:
        image.file_format = file_format
        shutil.rmtree(folder, ignore_errors=True)


def _post_process(results: dict, prepared: PreparedBake) -> dict:
    """Object- or tangent-space bent normals and tangent-space irradiance directions, where asked
    for (per target slice)."""
    settings = prepared.settings
    out = dict(results)
    if "bent_normal" in results and settings.bent_normal_space != "WORLD":
        bent = np.array(results["bent_normal"], dtype=np.float64)
        for work in prepared.works:
            part = bent[work.start:work.stop]
            if settings.bent_normal_space == "TANGENT":
                bent[work.start:work.stop] = work.tangents.to_tangent(part, *work.frame_points())
                continue
            # Normals map with the inverse transpose; back to object space is its inverse: M^T.
            part = part @ work.matrix_world[:3, :3]
            length = np.linalg.norm(part, axis=1, keepdims=True)
            bent[work.start:work.stop] = np.divide(part, length, out=np.zeros_like(part), where=length > 0)
        out["bent_normal"] = bent
    if settings.irradiance_space == "TANGENT":
        for key in ("vector_irradiance", "sh1"):
            if key not in results:
                continue
            values = np.array(results[key], dtype=np.float64)
            for work in prepared.works:
                values[work.start:work.stop] = _directions_to_tangent(key, values[work.start:work.stop], work)
            out[key] = values
    return out


def _directions_to_tangent(key: str, values: np.ndarray, work) -> np.ndarray:
    """Vector irradiance (Q, 3, 3) or SH (Q, 3, 4) with their directions along the orthonormal
    tangent frame; SH's band 1 is (-y, z, -x) times a constant, so it turns like a vector."""
    triangle, barycentric = work.frame_points()
    if key == "vector_irradiance":
        return work.tangents.to_orthonormal(values, triangle, barycentric)
    vectors = np.stack([-values[..., 3], -values[..., 1], values[..., 2]], axis=-1)   # (Q, 3, xyz)
    turned = work.tangents.to_orthonormal(vectors, triangle, barycentric)
    out = values.copy()
    out[..., 1], out[..., 2], out[..., 3] = -turned[..., 1], turned[..., 2], -turned[..., 0]
    return out


def _tangent_space(obj, mesh, settings: BakeSettings, uv: str | None):
    """The target's tangent space for the bake's UV map (attributes: the chosen or active one)."""
    name = uv or export.uv_layer_name(mesh, settings.uv_map)
    if name is None:
        raise BakeError(f"'{obj.name}' has no UV map, which tangent space is built from: unwrap it, or bake "
                        "bent normals in world or object space")
    try:
        return export.tangent_space(mesh, obj.matrix_world, name)
    except ValueError as error:
        raise BakeError(f"'{obj.name}': {error}") from None


def _rgba(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, C) texel values, C in (1, 3), and the filled mask -> (H, W, 4) RGBA, alpha = mask."""
    h, w, c = values.shape
    rgba = np.zeros((h, w, 4), np.float32)
    rgba[..., :3] = values if c == 3 else values[..., :1]
    rgba[..., 3] = mask
    rgba[~mask] = 0.0
    return rgba


def _assemble_images(work: _TargetWork, results: dict, settings: BakeSettings, image_writes, file_writes,
                     exr_directory: str) -> None:
    for key in settings.outputs:
        layout: OutputLayout = LAYOUTS[key]
        values = results[key][work.start:work.stop]
        for texture_set in work.texture_sets:
            part = slice(texture_set.start - work.start, texture_set.stop - work.start)
            samples = texture_set.samples
            mask = None
            for group, group_values in layout.split(values[part]).items():
                image, _ = texel_image(group_values, samples, margin=settings.margin)
                if mask is None:
                    mask = _filled_mask(samples, settings.margin)
                name = texture_set.image_name or layout.image_name(texture_set.base, group)
                image_writes.append((name, texture_set.image_name is not None, _rgba(image, mask), layout,
                                     texture_set.tile))
            if settings.write_exr:
                channels, _ = texel_image(layout.exr_values(values[part]), samples, margin=settings.margin)
                pixels = np.concatenate([channels, mask[..., None].astype(np.float32)], axis=2)
                pixels[~mask] = 0.0
                path = os.path.join(exr_directory, _safe_file_name(texture_set.file_name(layout)))
                attributes = {"SilhouetteBake/output": key, "SilhouetteBake/object": work.object_name,
                              "SilhouetteBake/resolution": settings.core_resolution,
                              "SilhouetteBake/image": texture_set.image_name or texture_set.base}
                if texture_set.tile is not None:
                    attributes["SilhouetteBake/tile"] = texture_set.tile
                file_writes.append((path, pixels, layout.exr_channels + ("A",), attributes))


def _filled_mask(samples, margin: int) -> np.ndarray:
    from ..texels import extend_margin

    mask = samples.mask
    if margin:
        _, mask = extend_margin(np.zeros(mask.shape + (1,), np.float32), mask, margin)
    return mask


def _check_file_names(works, settings: BakeSettings) -> None:
    """Two targets whose names sanitise alike ("A B" and "A_B") would write the same OpenEXR file."""
    owner = {}
    for work in works:
        for texture_set in work.texture_sets:
            for key in settings.outputs:
                name = _safe_file_name(texture_set.file_name(LAYOUTS[key]))
                if owner.setdefault(name, work.object_name) != work.object_name:
                    raise BakeError(f"objects {owner[name]!r} and {work.object_name!r} would both write {name!r}; "
                                    f"rename one of them")


def _safe_file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-+" else "_" for c in name)


def _assemble_attributes(work: _TargetWork, results: dict, settings: BakeSettings, attribute_writes) -> None:
    for key in settings.outputs:
        layout = LAYOUTS[key]
        values = results[key][work.start:work.stop]
        for group, group_values in layout.split(values).items():
            corners, present = samples_to_corners(group_values, work.points, work.loop_count)
            if settings.attribute_domain == "POINT":
                data, _ = corners_to_vertices(corners, work.loop_vertex, work.vertex_count, present)
            else:
                data = corners
            attribute_writes.append((work.object_name, layout.attribute_name(settings.attribute_prefix, group),
                                     layout, settings.attribute_domain, data))


def _linear_to_srgb(values: np.ndarray) -> np.ndarray:
    v = np.clip(values, 0.0, 1.0)
    return np.where(v <= 0.0031308, v * 12.92, 1.055 * np.power(v, 1 / 2.4) - 0.055)


def _new_image(name: str, width: int, height: int, layout: OutputLayout):
    """The image ``name`` to bake into: reused when it is a float image of this size (a re-bake,
    also after it was saved to a file) or a generated one (resized), else a new float image."""
    image = bpy.data.images.get(name)
    reusable = image is not None and image.source in ("FILE", "GENERATED") and image.type in ("IMAGE", "UV_TEST")
    if reusable and image.source == "GENERATED":
        if tuple(image.size) != (width, height) or not image.is_float:
            image.generated_width, image.generated_height = width, height
            image.use_generated_float = True
    elif not (reusable and image.is_float and tuple(image.size) == (width, height)):
        image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True, is_data=not layout.colour_data)
    image.colorspace_settings.name = "Linear Rec.709" if layout.colour_data else "Non-Color"
    return image


def _write_images(image_writes, warnings: list) -> list[str]:
    written = []
    # Several objects may bake into one existing image: start from its pixels once.
    buffers: dict[str, np.ndarray] = {}
    tiled: dict[str, tuple] = {}
    for name, existing, rgba, layout, tile in image_writes:
        if tile is not None:  # UDIM tiles go in together, per image (see _write_tiles)
            entry = tiled.setdefault(name, (existing, layout, {}))
            tiles = entry[2]
            if tile in tiles:  # another object into the same tile: its baked texels on top
                filled = rgba[..., 3] > 0
                tiles[tile][filled] = rgba[filled]
            else:
                tiles[tile] = rgba.copy()
            continue
        height, width = rgba.shape[:2]
        if existing:
            image = bpy.data.images.get(name)
            if image is None:
                warnings.append(f"image '{name}' was removed during the bake; not written")
                continue
            if name not in buffers:
                current = np.empty(width * height * 4, np.float32)
                image.pixels.foreach_get(current)
                buffers[name] = current.reshape(height, width, 4)
            filled = rgba[..., 3] > 0
            out = rgba
            if not image.is_float:
                space = image.colorspace_settings.name
                if space == "sRGB":
                    out = rgba.copy()
                    out[..., :3] = _linear_to_srgb(rgba[..., :3])
                if np.any((rgba[filled, :3] < 0) | (rgba[filled, :3] > 1)):
                    warnings.append(f"image '{name}' is 8-bit: values outside [0, 1] were clipped; use a float image")
            buffers[name][filled] = out[filled]
            continue
        image = _new_image(name, width, height, layout)
        image.pixels.foreach_set(rgba.ravel())
        image.update()
        written.append(image.name)
    for name, pixels in buffers.items():
        image = bpy.data.images[name]
        image.pixels.foreach_set(pixels.ravel())
        image.update()
        written.append(name)
    for name, (existing, layout, tiles) in tiled.items():
        if existing:
            image = bpy.data.images.get(name)
            if image is None:
                warnings.append(f"image '{name}' was removed during the bake; not written")
                continue
            _write_tiles(image, tiles, layout, merge=True, warnings=warnings)
        else:
            image = _new_tiled_image(name, {t: (px.shape[1], px.shape[0]) for t, px in tiles.items()}, layout)
            _write_tiles(image, tiles, layout, merge=False, warnings=warnings)
        written.append(image.name)
    return written


def _new_tiled_image(name: str, sizes: dict, layout: OutputLayout):
    """A float UDIM image ``name`` with exactly the tiles ``sizes`` ({number: (width, height)}):
    reused when it already is one (a re-bake), else new."""
    image = bpy.data.images.get(name)
    reusable = (image is not None and image.source == "TILED" and image.is_float
                and {t.number: tuple(t.size) for t in image.tiles} == sizes)
    if not reusable:
        first = min(sizes)
        image = bpy.data.images.new(name, *sizes[first], alpha=True, float_buffer=True, is_data=not layout.colour_data,
                                    tiled=True)
        image.tiles[0].number = first
        for number in sorted(sizes):
            if number != first:
                image.tiles.new(tile_number=number)
        image.filepath_raw = f"//{image.name}.<UDIM>.exr"  # where Unpack writes the tiles
    image.colorspace_settings.name = "Linear Rec.709" if layout.colour_data else "Non-Color"
    return image


def _write_tiles(image, tiles: dict, layout: OutputLayout, merge: bool, warnings: list) -> None:
    """Put RGBA pixels (bottom-up, per tile number) into the tiles of a float UDIM image.

    ``Image.pixels`` reaches only a tiled image's first tile, so the tiles go in through files, as
    Blender loads UDIM sets: every tile is written as an OpenEXR file into a temporary folder, the
    image loads them (``reload``) and packs them into the .blend, and its file path is set back.
    With ``merge`` the image's own tiles are saved there first and only the baked texels (alpha >
    0) change, as in a non-tiled existing image."""
    import tempfile

    space = image.colorspace_settings.name
    if not (image.colorspace_settings.is_data or space in _LINEAR_SPACES):
        wanted = "Linear Rec.709" if layout.colour_data else "Non-Color"
        warnings.append(f"image '{image.name}' had colour space '{space}'; its tiles now hold linear values, so "
                        f"it is set to '{wanted}'")
        image.colorspace_settings.name = wanted
    folder = tempfile.mkdtemp(prefix="silhouette-bake-udim-")
    original_path, original_format = image.filepath_raw, image.file_format
    try:
        pattern = os.path.join(folder, "tile.<UDIM>.exr")
        current = {}
        if merge:
            image.file_format = "OPEN_EXR"
            image.save(filepath=os.path.join(folder, "current.<UDIM>.exr"))
            for tile in image.tiles:
                path = os.path.join(folder, f"current.{tile.number}.exr")
                if os.path.exists(path):
                    pixels, _ = exr.read_exr(path)  # bottom-up, as Image.pixels
                    current[tile.number] = np.asarray(pixels, np.float32)
        numbers = sorted(set(current) | set(tiles))
        for number in numbers:
            rgba = tiles.get(number)
            out = current.get(number)
            if out is None:
                out = rgba
            elif rgba is not None:
                if out.shape[:2] != rgba.shape[:2] or out.shape[2] < 4:
                    raise BakeError(f"tile {number} of image '{image.name}' changed size during the bake")
                out = out[..., :4].copy()
                filled = rgba[..., 3] > 0
                out[filled] = rgba[filled]
            exr.write_exr(os.path.join(folder, f"tile.{number}.exr"), out, ("R", "G", "B", "A"))
        image.filepath_raw = pattern
        image.reload()
        image.pack()
    except (OSError, RuntimeError) as error:
        raise BakeError(f"could not write the UDIM tiles of image '{image.name}': {error}") from None
    finally:
        image.filepath_raw = original_path
        image.file_format = original_format
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


_LINEAR_SPACES = ("Linear Rec.709", "Linear", "Non-Color", "Linear CIE-XYZ E", "Linear Rec.2020", "ACEScg")


def _write_attributes(attribute_writes, warnings: list) -> list[str]:
    written = []
    for object_name, name, layout, domain, data in attribute_writes:
        obj = bpy.data.objects.get(object_name)
        if obj is None or obj.type != "MESH":
            warnings.append(f"object '{object_name}' was removed during the bake; '{name}' not written")
            continue
        mesh = obj.data
        expected = len(mesh.vertices) if domain == "POINT" else len(mesh.loops)
        if len(data) != expected:
            warnings.append(f"'{object_name}' changed during the bake; '{name}' not written")
            continue
        attribute = mesh.attributes.get(name)
        if attribute is not None and (attribute.domain != domain or attribute.data_type != layout.attribute_type):
            mesh.attributes.remove(attribute)
            attribute = None
        if attribute is None:
            attribute = mesh.attributes.new(name, layout.attribute_type, domain)
        if layout.attribute_type == "FLOAT_COLOR":
            rgba = np.ones((len(data), 4), np.float32)
            rgba[:, :3] = data if data.shape[1] == 3 else data[:, :1]
            attribute.data.foreach_set("color", rgba.ravel())
            if mesh.color_attributes.active_color is None:
                mesh.color_attributes.active_color = mesh.color_attributes[name]
        else:
            attribute.data.foreach_set("vector", np.asarray(data, np.float32).ravel())
        mesh.update()
        written.append(f"{object_name}: {name}")
    return written


def describe_error(error: BaseException) -> str:
    """A one-line message for the user for any exception a bake can raise."""
    if isinstance(error, (BakeError, NotImplementedError)):
        return str(error)
    if isinstance(error, core.CoreLibraryError):
        return f"the Silhouette Bake core library is not built or cannot be loaded: {error}"
    if isinstance(error, MemoryError):
        return f"out of memory: {error}. Use a smaller image size or fewer outputs"
    if isinstance(error, Cancelled):
        return "Silhouette Bake cancelled; nothing was written"
    return f"{type(error).__name__}: {error}"


__all__ = ["BakeError", "BakeReport", "BakeSettings", "Cancelled", "PreparedBake", "bake", "plan", "prepare",
           "describe_error"]
