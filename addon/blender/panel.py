"""Panels: Properties > Render > Silhouette Bake, and the 3D Viewport sidebar tab "Silhouette".

Both draw the same thing (:func:`draw_bake_ui`): outputs, quality (each preset states its cost),
target, image or attribute options, the Bake button (a progress bar and Cancel while baking) and
the Plan box (the last plan, or the last bake's report; refreshed on demand, marked stale when
the settings changed since).
"""
from __future__ import annotations

import textwrap

import bpy

from .. import core, outputs, planning


def _library_problem() -> str | None:
    try:
        core.library_version()  # loads the library
    except core.CoreLibraryError:
        return "Core library not built: run 'python3 build.py build' or install the packaged add-on"
    return None


def _plan_is_current(context, props) -> bool:
    from ..settings import BakeSettings

    state = context.window_manager.silhouette_bake
    if state.plan_scene != context.scene.name:
        return False
    try:
        return state.plan_key == repr(BakeSettings.from_scene(context.scene).key())
    except ValueError:
        return False


def _line_width(context) -> int:
    """Characters that fit on a line of the region being drawn (labels are not wrapped by Blender)."""
    region = getattr(context, "region", None)
    width = region.width if region is not None and region.width > 1 else 300
    scale = context.preferences.view.ui_scale if context.preferences is not None else 1.0
    return max(24, int(width / (7.0 * scale)) - 4)


def _wrapped(layout, text: str, width: int, icon: str = "NONE") -> None:
    lines = textwrap.wrap(text, width, subsequent_indent="    ") or [""]
    for i, line in enumerate(lines):
        layout.label(text=line, icon=icon if i == 0 else "BLANK1" if icon != "NONE" else "NONE")


def draw_bake_ui(layout, context) -> None:
    props = context.scene.silhouette_bake
    state = context.window_manager.silhouette_bake
    layout.use_property_split = True
    layout.use_property_decorate = False

    width = _line_width(context)
    problem = _library_problem()
    if problem:
        box = layout.box()
        box.alert = True
        _wrapped(box, problem, width, icon="ERROR")

    # The button (or the bake's progress) first, as in Cycles' Bake panel: the settings below it
    # outgrow a laptop's sidebar.
    row = layout.row()
    row.scale_y = 1.4
    if state.is_baking:
        row.progress(factor=state.progress, type="BAR", text=f"{100 * state.progress:.0f}%")
        row.operator("silhouette_bake.cancel", text="", icon="CANCEL")
        if state.status:
            _wrapped(layout.column(align=True), state.status.replace("Silhouette Bake: ", ""), width)
    else:
        row.operator("silhouette_bake.bake", icon="RENDER_STILL")

    chosen = [o for o in outputs.REGISTRY.values() if getattr(props, o.property_name, False)]
    col = layout.column(heading="Outputs", align=True)
    for output in outputs.REGISTRY.values():
        col.prop(props, output.property_name)
    if any(o.radiance for o in chosen):
        layout.column().prop(props, "lights")
        col = layout.column(align=True)
        col.prop(props, "bounces_mode")
        if props.bounces_mode == "CUSTOM":
            col.prop(props, "bounces")
    col = layout.column()
    col.prop(props, "shading_normals")
    col.prop(props, "transparency")

    col = layout.column()
    col.prop(props, "quality")
    resolution = props.resolution if props.quality == "CUSTOM" else planning.preset(props.quality)["resolution"]
    if props.quality == "CUSTOM":
        col.prop(props, "resolution")
    cost = col.column(align=True)
    cost.scale_y = 0.8
    ao = planning.figure(resolution, "seconds_per_point_thread")
    sky = planning.figure(resolution, "seconds_per_point_thread_environment")
    cost.label(text=f"K = {resolution}: ~{ao * 1e6:.0f} us/point/thread ({sky * 1e6:.0f} HDR)", icon="INFO")
    cost.label(text=f"AO RMSE {planning.figure(resolution, 'ao_rmse'):.1e} against K = 1024, no noise",
               icon="BLANK1")
    cycles = planning.cycles_figures(resolution, "ao_rmse")
    if cycles is not None:
        cost.label(text=f"{cycles[0]:.1e} typical, {cycles[1]:.1e} worst against Cycles", icon="BLANK1")

    col = layout.column()
    col.prop(props, "target", expand=True)
    if props.target == "IMAGE":
        col.prop(props, "image_source")
        if props.image_source == "NEW":
            col.prop(props, "image_layout")
            if props.image_layout != "PER_OBJECT":
                col.prop(props, "atlas_name")
            col.prop(props, "texel_density")
            sub = col.column(align=True)
            sub.active = props.texel_density == 0.0
            sub.prop(props, "width")
            sub.prop(props, "height")
            if props.image_layout == "PER_OBJECT":
                col.prop(props, "use_udim")
        obj = context.active_object
        if obj is not None and obj.type == "MESH":
            col.prop_search(props, "uv_map", obj.data, "uv_layers", icon="GROUP_UVS")
        else:
            col.prop(props, "uv_map", icon="GROUP_UVS")
        col.prop(props, "margin")
        col.prop(props, "margin_type")
        col.prop(props, "antialiasing")
        col.prop(props, "samples_per_axis")
        if props.samples_per_axis > 1 and props.antialiasing == "EVERY_TEXEL":
            col.prop(props, "texel_footprint")
        col.prop(props, "write_exr")
        if props.write_exr:
            col.prop(props, "file_format")
            col.prop(props, "exr_directory")
        col.prop(props, "pack")
        if props.pack:
            col.prop_search(props, "pack_into", bpy.data, "images", icon="IMAGE_DATA")
    else:
        col.prop(props, "attribute_domain")
        col.prop(props, "attribute_prefix")
        col.prop(props, "pack")
        obj = context.active_object
        if props.pack and obj is not None and obj.type == "MESH":
            col.prop_search(props, "pack_into", obj.data, "color_attributes", icon="GROUP_VCOL")
        elif props.pack:
            col.prop(props, "pack_into")
    if any(o.bounded for o in chosen):
        col.prop(props, "ao_distance_mode")
        if props.ao_distance_mode == "CUSTOM":
            col.prop(props, "ao_distance")
        elif props.ao_distance_mode == "WORLD":
            world = context.scene.world
            text = (f"{world.light_settings.distance:g} m (World > Ambient Occlusion)" if world
                    else "no world: unbounded")
            col.label(text=text, icon="WORLD")
    for setting in dict.fromkeys(o.space_setting for o in chosen if o.space_setting):
        col.prop(props, setting)
    if props.target == "IMAGE":
        for setting in dict.fromkeys(o.encoding_setting for o in chosen if o.encoding_setting):
            col.prop(props, setting)
    for setting in dict.fromkeys(s for o in chosen for s in o.settings_used):  # SH order, layout, roughness
        col.prop(props, setting)
    col.prop(props, "threads")

    draw_selected_to_active(layout, props)

    draw_preview(layout, context)

    box = layout.box()
    header = box.row()
    current = _plan_is_current(context, props)
    header.label(text="Plan" if current or not state.plan_text else "Plan (settings changed)",
                 icon="PRESET" if current else "TIME")
    header.operator("silhouette_bake.plan", text="", icon="FILE_REFRESH")
    if not state.plan_text:
        _wrapped(box.column(align=True), "Press refresh to see what a bake would compute and cost", width)
    else:
        col = box.column(align=True)
        col.scale_y = 0.8
        for line in state.plan_text.splitlines():
            _wrapped(col, line, width)


def draw_preview(layout, context) -> None:
    """After a bake: a toggle per baked output that shows it on the model (addon/blender/preview.py)."""
    from . import preview

    baked = preview.last_outputs(context.scene)
    if not baked and not preview.is_active():
        return
    col = layout.column(align=True)
    col.label(text="Preview on Model", icon="HIDE_OFF")
    row = col.row(align=True)
    for key in baked:
        row.operator("silhouette_bake.preview", text=outputs.REGISTRY[key].label, depress=preview.active_output() == key
                     ).output = key
    if preview.is_active():
        row.operator("silhouette_bake.preview", text="", icon="X").output = ""


def draw_selected_to_active(layout, props) -> None:
    """As Cycles' Bake > Selected to Active: the switch, then Cage (its object), Extrusion (unused
    with a cage object) and Max Ray Distance."""
    box = layout.box()
    box.prop(props, "use_selected_to_active")
    if not props.use_selected_to_active:
        return
    col = box.column()
    col.prop(props, "use_cage", text="Cage")
    if props.use_cage:
        col.prop(props, "cage_object")
        sub = col.column()
        sub.prop(props, "cage_extrusion")
        sub.active = props.cage_object is None
    else:
        col.prop(props, "cage_extrusion", text="Extrusion")
    col.prop(props, "max_ray_distance")
    hint = col.column(align=True)
    hint.scale_y = 0.8
    hint.label(text="Bakes the selected objects into the active one", icon="INFO")


class SILHOUETTE_BAKE_PT_render(bpy.types.Panel):
    bl_label = "Silhouette Bake"
    bl_idname = "SILHOUETTE_BAKE_PT_render"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "silhouette_bake")

    def draw(self, context):
        draw_bake_ui(self.layout, context)


class SILHOUETTE_BAKE_PT_view3d(bpy.types.Panel):
    bl_label = "Silhouette Bake"
    bl_idname = "SILHOUETTE_BAKE_PT_view3d"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Silhouette"

    @classmethod
    def poll(cls, context):
        return context.scene is not None and hasattr(context.scene, "silhouette_bake")

    def draw(self, context):
        draw_bake_ui(self.layout, context)


classes = (SILHOUETTE_BAKE_PT_render, SILHOUETTE_BAKE_PT_view3d)
