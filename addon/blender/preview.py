"""Seeing the bake on the model: a viewport preview after a UI bake, a rendered picture for ``--previews``.

Both show an output's *display values* (``addon/previews.py``: what its 8-bit PNG preview shows,
e.g. AO as grey, bent normals as 0.5 + 0.5 xyz) on a *stand-in*: a copy of the target's evaluated
mesh with a material of its own (an Image Texture of a display image through the baked UV map, or
a colour attribute of the display values, into an Emission shader).  The user's objects, meshes
and materials are never changed; the target is only hidden in the viewport while its stand-in
shows, and the 3D Viewports are switched to Solid shading, Flat lighting and Texture (or
Attribute) colour, which show the display values as they are.

:func:`show` starts a preview and :func:`remove` ends it: everything it made is deleted and every
setting it changed is put back.  It also ends when a bake starts, before a file is saved or loaded
(so it is never saved), and when the add-on is unregistered.  :func:`render_picture` renders the
stand-in alone with Cycles (emission only, Standard view transform) into a PNG, in a scene of its
own that it deletes afterwards.
"""
from __future__ import annotations

import math

import bpy
import numpy as np

from .. import previews
from ..outputs import LINEAR, REGISTRY
from . import export, images
from .errors import BakeError

TAG = export.PREVIEW_TAG             # custom property on everything a preview makes
PREFIX = "SB Preview "
ATTRIBUTE = "sb_preview"

_STATE: dict = {"active": False, "output": None, "hidden": [], "shading": [], "objects": []}


# --------------------------------------------------------------------------- display values

def _image_pixels(image) -> dict:
    """{tile or None: (H, W, 4) float32} of an image (every tile of a UDIM set)."""
    if image.source == "TILED":
        return images.tile_pixels(image)
    width, height = image.size
    pixels = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(pixels)
    return {None: pixels.reshape(height, width, 4)}


def _display(output: str, groups: dict, settings=None) -> np.ndarray:
    """(H, W, 4) linear RGBA whose display (sRGB) encoding is the output's preview colours."""
    pixels, names = previews.channels_from_groups(output, groups, settings)
    shown = previews.preview_rgb(output, pixels, names)
    rgba = np.ones(shown.shape[:2] + (4,), np.float32)
    rgba[..., :3] = previews.srgb_decode(shown)
    return rgba


def _display_image(baked, image_names: dict, name: str):
    """A float image (tiled like the baked ones) of the display values of one set of images
    ({group: image name}), tagged as the preview's."""
    per_group = {group: _image_pixels(bpy.data.images[image_name]) for group, image_name in image_names.items()}
    tiles = sorted(next(iter(per_group.values())))
    display = {tile: _display(baked.output, {g: per_group[g][tile] for g in per_group}, baked.settings)
               for tile in tiles}
    if tiles == [None]:
        rgba = display[None]
        image = bpy.data.images.new(name, rgba.shape[1], rgba.shape[0], alpha=True, float_buffer=True)
        image.colorspace_settings.name = LINEAR  # display values are colours
        image.pixels.foreach_set(rgba.ravel())
        image.update()
    else:
        image = images.new_tiled_image(name, {t: (px.shape[1], px.shape[0]) for t, px in display.items()}, LINEAR)
        images.write_tiles(image, display, LINEAR, merge=False, warnings=[])
    image[TAG] = True
    return image


# --------------------------------------------------------------------------- the stand-in

def _material(name: str, image=None, uv_map: str = "", attribute: str = ""):
    material = bpy.data.materials.new(name)
    material[TAG] = True
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    emission = tree.nodes.new("ShaderNodeEmission")
    tree.links.new(emission.outputs["Emission"], output.inputs["Surface"])
    if image is not None:
        texture = tree.nodes.new("ShaderNodeTexImage")
        texture.image = image
        texture.interpolation = "Closest"
        if uv_map:
            coordinates = tree.nodes.new("ShaderNodeUVMap")
            coordinates.uv_map = uv_map
            tree.links.new(coordinates.outputs["UV"], texture.inputs["Vector"])
        tree.links.new(texture.outputs["Color"], emission.inputs["Color"])
        tree.nodes.active = texture   # what Solid shading's Texture colour shows
    else:
        source = tree.nodes.new("ShaderNodeAttribute")
        source.attribute_name = attribute
        tree.links.new(source.outputs["Color"], emission.inputs["Color"])
    return material


def _stand_in(obj, baked, depsgraph, collection):
    """A tagged copy of ``obj``'s evaluated mesh showing ``baked``'s display values."""
    mesh = bpy.data.meshes.new_from_object(obj.evaluated_get(depsgraph))
    mesh.name = PREFIX + obj.name
    mesh[TAG] = True
    if baked.target == "IMAGE":
        slots = [slot.material for slot in obj.material_slots] or [None]
        by_image = {}
        for group in REGISTRY[baked.output].groups(baked.settings):
            for index, image_name in enumerate(baked.images[group]):
                by_image.setdefault(index, {})[group] = image_name
        made = {}
        for index, names in by_image.items():
            made[names[REGISTRY[baked.output].groups(baked.settings)[0]]] = _material(
                f"{PREFIX}{obj.name} {baked.output} {index}",
                _display_image(baked, names, f"{PREFIX}{obj.name} {baked.output} {index}"), baked.uv_map)
        first = next(iter(made.values()))
        if baked.uv_map and baked.uv_map in mesh.uv_layers:
            mesh.uv_layers.active = mesh.uv_layers[baked.uv_map]
        mesh.materials.clear()
        for material in slots:
            image = images.active_image(material) if baked.image_source == "ACTIVE_NODE" else None
            mesh.materials.append(made.get(image.name, first) if image is not None else first)
    else:
        _display_attribute(mesh, obj, baked)
        mesh.materials.clear()
        mesh.materials.append(_material(f"{PREFIX}{obj.name} {baked.output}", attribute=ATTRIBUTE))
    stand_in = bpy.data.objects.new(PREFIX + obj.name, mesh)
    stand_in[TAG] = True
    stand_in.matrix_world = obj.matrix_world
    stand_in.hide_render = True          # nothing renders or bakes it by accident
    stand_in.visible_shadow = False
    collection.objects.link(stand_in)
    return stand_in


def _display_attribute(mesh, obj, baked) -> None:
    """The display values of attribute outputs as a colour attribute of the stand-in's mesh."""
    source = obj.data
    groups, domain = {}, None
    for group, name in baked.attributes.items():
        attribute = source.attributes[name]
        domain = attribute.domain
        width, key = (4, "color") if attribute.data_type == "FLOAT_COLOR" else (3, "vector")
        values = np.empty(len(attribute.data) * width, np.float32)
        attribute.data.foreach_get(key, values)
        values = values.reshape(-1, width)
        rgba = np.ones((1, len(values), 4), np.float32)
        rgba[0, :, :3] = values[:, :3]
        groups[group] = rgba
    display = _display(baked.output, groups, baked.settings)[0]
    colours = mesh.color_attributes.new(ATTRIBUTE, "FLOAT_COLOR", domain)
    colours.data.foreach_set("color", display.ravel())
    mesh.color_attributes.active_color = colours


# --------------------------------------------------------------------------- the viewport preview

#: What the last bake from the UI wrote (BakedOutput list), which its Preview buttons show.
_LAST: dict = {"baked": [], "scene": ""}


def remember(scene, baked_outputs) -> None:
    """Keep what a bake wrote, for the panel's Preview buttons (in memory only)."""
    _LAST.update(baked=list(baked_outputs), scene=scene.name)


def _still_there(baked) -> bool:
    obj = bpy.data.objects.get(baked.object_name)
    if obj is None or obj.type != "MESH":
        return False
    if baked.target == "IMAGE":
        return all(name in bpy.data.images for names in baked.images.values() for name in names)
    return all(name in obj.data.attributes for name in baked.attributes.values())


def last_outputs(scene) -> list[str]:
    """The outputs of the last bake in ``scene`` that can still be shown, in bake order."""
    if _LAST["scene"] != scene.name:
        return []
    return list(dict.fromkeys(b.output for b in _LAST["baked"] if _still_there(b)))


def last_baked() -> list:
    return list(_LAST["baked"])


def forget() -> None:
    _LAST.update(baked=[], scene="")


@bpy.app.handlers.persistent
def end_before_saving(*_args) -> None:
    """save_pre: a preview is never saved with the file."""
    remove()


@bpy.app.handlers.persistent
def end_before_loading(*_args) -> None:
    """load_pre: nor carried into another file, whose bakes are not the last one's."""
    remove()
    forget()


def is_active() -> bool:
    return bool(_STATE["active"])


def active_output() -> str | None:
    return _STATE["output"] if _STATE["active"] else None


def _viewports():
    for screen in bpy.data.screens:
        for area in screen.areas:
            if area.type == "VIEW_3D":
                for space in area.spaces:
                    if space.type == "VIEW_3D":
                        yield space


def show(context, baked_outputs, output: str) -> list[str]:
    """Show ``output`` of every target in ``baked_outputs`` (BakedOutput) on the model in the 3D
    Viewports, ending any preview first; returns the stand-ins' names."""
    remove()
    chosen = [b for b in baked_outputs if b.output == output and _still_there(b)]
    if not chosen:
        raise BakeError(f"nothing baked to preview for {output!r}: bake first")
    depsgraph = context.evaluated_depsgraph_get()
    view_layer = context.view_layer
    made = []
    try:
        for baked in chosen:
            obj = bpy.data.objects[baked.object_name]
            stand_in = _stand_in(obj, baked, depsgraph, context.scene.collection)
            made.append(stand_in.name)
            if not obj.hide_get(view_layer=view_layer):
                # Hiding deselects; the selection (what the next bake bakes) comes back with it.
                _STATE["hidden"].append((obj.name, view_layer.name, obj.select_get(view_layer=view_layer)))
                obj.hide_set(True, view_layer=view_layer)
    except Exception:
        _STATE["objects"] = made
        _STATE["active"] = True
        remove()
        raise
    colour = "TEXTURE" if chosen[0].target == "IMAGE" else "VERTEX"
    for space in _viewports():
        shading = space.shading
        _STATE["shading"].append((space, shading.type, shading.light, shading.color_type))
        shading.type, shading.light, shading.color_type = "SOLID", "FLAT", colour
    _STATE.update(active=True, output=output, objects=made)
    return made


def remove(*_args) -> bool:
    """End the preview: delete what it made, unhide the targets, put the viewports back.  Returns
    whether one was showing.  (Also a load/save handler, hence the ignored arguments.)"""
    was = bool(_STATE["active"]) or _tagged_data_exists()
    for space, kind, light, colour in _STATE["shading"]:
        try:
            space.shading.type, space.shading.light, space.shading.color_type = kind, light, colour
        except ReferenceError:  # the screen went away
            pass
    for name, layer_name, selected in _STATE["hidden"]:
        obj = bpy.data.objects.get(name)
        layer = next((layer for scene in bpy.data.scenes for layer in scene.view_layers if layer.name == layer_name),
                     None)
        if obj is not None and layer is not None:
            try:
                obj.hide_set(False, view_layer=layer)
                obj.select_set(selected, view_layer=layer)
            except RuntimeError:  # not in that view layer any more
                pass
    _remove_tagged()
    _STATE.update(active=False, output=None, hidden=[], shading=[], objects=[])
    return was


def _tagged_data_exists() -> bool:
    return any(TAG in block for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.materials,
                                               bpy.data.images) for block in collection)


def _remove_tagged() -> None:
    for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.images, bpy.data.cameras,
                       bpy.data.worlds):
        for block in [b for b in collection if TAG in b]:
            collection.remove(block)


# --------------------------------------------------------------------------- the rendered picture

def render_picture(context, baked, path, size=(480, 360), samples=8) -> None:
    """Render ``baked`` (one BakedOutput) on its stand-in alone into the PNG ``path``: Cycles,
    emission only, Standard view transform (so the picture shows the display values), a camera
    framing the model from the front right above, transparent background.  For the command line:
    the render goes through Blender's Render Result, which an earlier render in the session held."""
    scene = bpy.data.scenes.new(PREFIX + "Render")
    scene[TAG] = True
    had_result = any(image.type == "RENDER_RESULT" for image in bpy.data.images)
    try:
        obj = bpy.data.objects[baked.object_name]
        stand_in = _stand_in(obj, baked, context.evaluated_depsgraph_get(), scene.collection)
        stand_in.hide_render = False
        world = bpy.data.worlds.new(PREFIX + "World")
        world[TAG] = True
        world.color = (0.0, 0.0, 0.0)
        scene.world = world
        camera = bpy.data.objects.new(PREFIX + "Camera", bpy.data.cameras.new(PREFIX + "Camera"))
        camera[TAG] = True
        camera.data[TAG] = True
        scene.collection.objects.link(camera)
        scene.camera = camera
        _frame(camera, stand_in, size)
        render = scene.render
        render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.samples = samples
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.use_denoising = False
        scene.cycles.max_bounces = 0
        render.resolution_x, render.resolution_y = size
        render.resolution_percentage = 100
        render.film_transparent = True
        render.image_settings.file_format = "PNG"
        render.image_settings.color_mode = "RGBA"
        render.filepath = str(path)
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.view_settings.exposure = 0.0
        scene.view_settings.gamma = 1.0
        scene.display_settings.display_device = "sRGB"
        bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        bpy.data.scenes.remove(scene)
        _remove_tagged()
        if not had_result:  # the render leaves its Render Result image behind
            for image in [i for i in bpy.data.images if i.type == "RENDER_RESULT"]:
                bpy.data.images.remove(image)


def _frame(camera, target, size) -> None:
    from mathutils import Vector

    corners = [target.matrix_world @ Vector(c) for c in target.bound_box]
    centre = sum(corners, Vector()) / 8.0
    co = np.empty(len(target.data.vertices) * 3)
    target.data.vertices.foreach_get("co", co)
    world = co.reshape(-1, 3) @ np.array(target.matrix_world)[:3, :3].T + np.array(target.matrix_world)[:3, 3]
    radius = float(np.linalg.norm(world - np.array(centre), axis=1).max()) or 1.0
    camera.data.lens = 50.0
    aspect = size[0] / size[1]
    half = math.atan(camera.data.sensor_width / (2.0 * camera.data.lens))
    half = min(half, math.atan(math.tan(half) / aspect)) if aspect > 1 else half
    distance = 1.05 * radius / math.sin(half)
    direction = Vector((0.65, -0.75, 0.45)).normalized()
    camera.location = centre + direction * distance
    camera.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    camera.data.clip_start = max(distance - 2 * radius, 1e-3) * 0.5
    camera.data.clip_end = distance + 2 * radius
