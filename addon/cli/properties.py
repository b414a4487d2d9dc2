"""Each panel setting for this run: from its flag, else the file's Silhouette Bake setting, else
Blender's own setting (CYCLES_FALLBACKS), else the default; and where each one came from."""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from pathlib import Path

from .arguments import COMPOSITE_FLAGS, property_flags
from .scene import bpy_module

DEFAULT_OUT = "bake_output"


#: Blender's own settings that stand in for a property the file did not set: Cycles' bake
#: settings (Properties > Render > Bake) and the render threads.  Each maps the scene to the
#: value in the property's terms, or None where Blender's setting does not apply.
CYCLES_FALLBACKS = {
    "margin": ("render.bake.margin", lambda scene: int(scene.render.bake.margin)),
    "margin_type": ("render.bake.margin_type", lambda scene: str(scene.render.bake.margin_type)),
    "target": ("render.bake.target", lambda scene: {"IMAGE_TEXTURES": "IMAGE", "VERTEX_COLORS": "ATTRIBUTE"}.get(
        scene.render.bake.target)),
    "threads": ("render.threads", lambda scene: _render_threads(scene)),
    "use_selected_to_active": ("render.bake.use_selected_to_active",
                               lambda scene: bool(scene.render.bake.use_selected_to_active)),
    "use_cage": ("render.bake.use_cage", lambda scene: bool(scene.render.bake.use_cage)),
    "cage_object": ("render.bake.cage_object", lambda scene: scene.render.bake.cage_object.name
                    if scene.render.bake.cage_object is not None else None),
    "cage_extrusion": ("render.bake.cage_extrusion", lambda scene: float(scene.render.bake.cage_extrusion)),
    "max_ray_distance": ("render.bake.max_ray_distance", lambda scene: float(scene.render.bake.max_ray_distance)),
}

def _render_threads(scene) -> int | None:
    from ..settings import render_threads  # the panel's rule too (numpy is imported only now)

    return render_threads(scene.render)


#: Where the command line's defaults differ from the panel's (exr_directory: see below); the
#: quality is the panel's (the presets file's default), so one .blend bakes alike in both.
CLI_DEFAULTS = {"write_exr": True}


@dataclass
class ResolvedSettings:
    """The value of every panel property for this run, and where each came from."""

    values: dict      # property name -> value in the property's terms (an object as its name)
    sources: dict     # property name -> "--flag", "scene", "Blender (render.bake.margin)" or "default"

    def properties(self):
        """An object with the property group's attribute names (for BakeSettings.from_properties)."""
        import types

        return types.SimpleNamespace(**self.values)


@contextlib.contextmanager
def scene_properties(scene):
    """The scene's Silhouette Bake properties, registered for the read if nobody has (they are
    Blender properties, stored apart from custom properties, so they exist only when registered)."""
    bpy = bpy_module()
    from ..blender import props

    registered_here = not hasattr(bpy.types.Scene, "silhouette_bake")
    if registered_here:
        for cls in props.classes:
            bpy.utils.register_class(cls)
        props.register_properties()
    try:
        yield scene.silhouette_bake
    finally:
        if registered_here:
            props.unregister_properties()
            for cls in reversed(props.classes):
                bpy.utils.unregister_class(cls)


def _given_values(options) -> dict:
    """{property: value} for the flags on the command line."""
    from .. import planning
    from ..outputs import REGISTRY

    given = {}
    if options.outputs is not None:
        given.update({o.property_name: o.key in options.outputs for o in REGISTRY.values()})
    if isinstance(options.resolution, str):
        given["quality"] = options.resolution
    elif options.resolution is not None:
        named = [n for n in planning.preset_names() if planning.preset(n)["resolution"] == options.resolution]
        given["quality"] = named[0] if named else "CUSTOM"
        given["resolution"] = options.resolution
    if options.size is not None:
        given["width"], given["height"] = options.size
    if options.out is not None:
        given["exr_directory"] = str(Path(options.out).expanduser().absolute())
    for name, flag in property_flags().items():
        if flag not in COMPOSITE_FLAGS and getattr(options, name, None) is not None:
            given[name] = getattr(options, name)
    if options.ao_distance_option is not None:  # --ao-distance D: a custom distance, or inf: unbounded
        unbounded = math.isinf(options.ao_distance_option)
        given["ao_distance_mode"] = "UNBOUNDED" if unbounded else "CUSTOM"
        if not unbounded:
            given["ao_distance"] = options.ao_distance_option
    if options.bounces_option == "cycles":  # --bounces cycles: Cycles' limit
        given["bounces_mode"] = "CYCLES"
    elif options.bounces_option is not None:  # --bounces N: that many
        given["bounces_mode"], given["bounces"] = "CUSTOM", options.bounces_option
    if given.get("cage_object") and "use_cage" not in given:  # --cage OBJ means: use it
        given["use_cage"] = True
    return given


def _stored_value(stored, name: str):
    value = getattr(stored, name)
    if hasattr(value, "bl_rna") and hasattr(value, "name"):  # a pointer to an ID: its name
        return value.name
    return value


def resolve_properties(options, scene, blend: Path) -> ResolvedSettings:
    """Each panel property from its flag, else the file's Silhouette Bake settings (where the file
    set them), else Blender's setting (CYCLES_FALLBACKS), else the default (CLI_DEFAULTS, then the
    property's own).  The output folder defaults to bake_output/ next to the .blend; the file's
    folder setting (``//`` = beside the .blend) is used where the file set it."""
    bpy = bpy_module()
    given = _given_values(options)
    values, sources = {}, {}
    with scene_properties(scene) as stored:
        rna = stored.bl_rna.properties
        for name, flag in property_flags().items():
            if name in given:
                values[name], sources[name] = given[name], flag
                continue
            if name in rna and stored.is_property_set(name):
                values[name], sources[name] = _stored_value(stored, name), "scene"
                if name == "exr_directory":
                    values[name] = str(Path(bpy.path.abspath(values[name])).absolute())
                continue
            fallback = CYCLES_FALLBACKS.get(name)
            value = fallback[1](scene) if fallback is not None else None
            if value is not None:
                values[name], sources[name] = value, f"Blender ({fallback[0]})"
            elif name == "exr_directory":
                values[name], sources[name] = str(blend.parent / DEFAULT_OUT), "default"
            elif name in CLI_DEFAULTS:
                values[name], sources[name] = CLI_DEFAULTS[name], "default"
            elif name in rna:
                default = rna[name].default if rna[name].type != "POINTER" else None
                values[name], sources[name] = default, "default"
            else:  # a table entry without a property (an add-on older than this file)
                values[name], sources[name] = None, "default"
    return ResolvedSettings(values, sources)


def ao_distance_source(resolved: ResolvedSettings | None) -> str:
    """Where the AO distance came from, as report.json's settings.ao_distance_source says it."""
    source = resolved.sources.get("ao_distance_mode", "default") if resolved else "default"
    return "default (the world's AO distance)" if source == "default" else source


def quality_source(resolved: ResolvedSettings) -> str:
    """Where the quality came from, as report.json's settings.quality_source says it."""
    from .. import planning

    source = resolved.sources["quality"]
    if source == "default":
        return f"default ({planning.preset(planning.default_preset())['label']})"
    return source
