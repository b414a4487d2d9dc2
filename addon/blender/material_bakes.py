"""Blender's own baker as the evaluator of materials: one-sample Cycles bakes of what a node tree
gives at each texel or face corner (the shading normal, the diffuse colour, a transmittance).

No node is reimplemented: whatever the tree does (Bump, Normal Map, image textures, math) Cycles
evaluates at the points where its bakes sample, which are the points our texels and corners
lie on (``addon/texels.py``, ``addon/vertex_samples.py``).  Each bake leaves the file as it found
it: render settings, selection, active object and nodes, the temporary image nodes, images, UV
maps and colour attributes are restored or removed, also when the bake fails.

- :func:`bake_texels`: into a float image of W x H through a UV map (shifted by a UDIM tile's
  origin through a temporary UV map), for all of an object's materials or some of them;
- :func:`bake_corners`: into a temporary float colour attribute on the face corners.

Pass types: ``NORMAL`` (Cycles' Normal bake in object space, n * 0.5 + 0.5), ``DIFFUSE_COLOR``
(Diffuse with the Color pass only: the diffuse albedo) and ``EMIT`` (what an Emission shader
gives, for the transmittance trees of ``transmittance_material``).
"""
from __future__ import annotations

import contextlib

import bpy
import numpy as np

from . import material_trees
from .errors import BakeError

PASS_TYPES = {"NORMAL": ("NORMAL", set()), "DIFFUSE_COLOR": ("DIFFUSE", {"COLOR"}), "EMIT": ("EMIT", set())}
_IMAGE = "SB_MaterialBake"
_NODE = "SB_MaterialBakeTarget"
_UV = "SB_MaterialBakeUV"
_ATTRIBUTE = "SB_MaterialBake"
_MATERIAL = "SB_MaterialBakeSlot"


@contextlib.contextmanager
def _swapped(owner, **values):
    """Sets attributes of ``owner`` for the duration, then restores them."""
    before = {name: getattr(owner, name) for name in values}
    try:
        for name, value in values.items():
            setattr(owner, name, value)
        yield
    finally:
        for name, value in before.items():
            setattr(owner, name, value)


@contextlib.contextmanager
def one_sample_cycles(scene, samples: int = 1):
    """The scene set up for a Cycles bake of ``samples`` samples (CPU, no adaptive sampling or
    denoising), as it was afterwards."""
    cycles = scene.cycles
    with _swapped(scene.render, engine="CYCLES"), \
            _swapped(cycles, device="CPU", samples=int(samples), use_adaptive_sampling=False, use_denoising=False):
        yield


@contextlib.contextmanager
def _selection(view_layer, active, others=()):
    """``active`` selected and active (with ``others`` selected too), as before afterwards."""
    before = [ob for ob in view_layer.objects if ob.select_get(view_layer=view_layer)]
    previous = view_layer.objects.active
    hidden = [ob for ob in (active, *others) if ob.hide_get(view_layer=view_layer)]
    try:
        for ob in hidden:
            ob.hide_set(False, view_layer=view_layer)
        for ob in before:
            ob.select_set(False, view_layer=view_layer)
        for ob in (active, *others):
            ob.select_set(True, view_layer=view_layer)
        view_layer.objects.active = active
        yield
    finally:
        for ob in (active, *others):
            if ob.name in view_layer.objects:
                ob.select_set(False, view_layer=view_layer)
        for ob in before:
            if ob.name in view_layer.objects:
                ob.select_set(True, view_layer=view_layer)
        for ob in hidden:
            ob.hide_set(True, view_layer=view_layer)
        view_layer.objects.active = previous


@contextlib.contextmanager
def _image_nodes(obj, image_of):
    """An Image Texture node, active, in every material of ``obj`` (``image_of(material)`` gives its
    image); an empty object gets a temporary slot and material.  All removed afterwards."""
    mesh = obj.data
    added_slot = None
    if not obj.material_slots:
        material = bpy.data.materials.new(_MATERIAL)
        if bpy.app.version < (5, 0, 0):
            material.use_nodes = True
        mesh.materials.append(material)
        added_slot = material
    placed, empty, seen = [], [], set()
    try:
        for index, slot in enumerate(obj.material_slots):
            material = slot.material
            if material is None:
                material = bpy.data.materials.new(_MATERIAL)
                if bpy.app.version < (5, 0, 0):
                    material.use_nodes = True
                slot.material = material
                empty.append((index, material))
            if bpy.app.version < (5, 0, 0) and not material.use_nodes:
                material.use_nodes = True
            tree = material.node_tree
            if material.as_pointer() in seen:   # one material in several slots
                continue
            seen.add(material.as_pointer())
            node = tree.nodes.new("ShaderNodeTexImage")
            node.name = _NODE
            node.image = image_of(material)
            placed.append((material, tree.nodes.active, node, tree))
            tree.nodes.active = node
        yield
    finally:
        for _material, previous, node, tree in placed:
            tree.nodes.remove(node)
            if previous is not None:
                tree.nodes.active = previous
        for index, material in empty:
            obj.material_slots[index].material = None
            bpy.data.materials.remove(material)
        if added_slot is not None:
            mesh.materials.pop()
            bpy.data.materials.remove(added_slot)


def _new_image(name: str, width: int, height: int):
    image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True, is_data=True)
    image.colorspace_settings.name = "Non-Color"
    image.generated_color = (0.0, 0.0, 0.0, 0.0)
    return image


def _operator_arguments(pass_type: str, selected_to_active) -> dict:
    if pass_type not in PASS_TYPES:
        raise ValueError(f"pass_type must be one of {tuple(PASS_TYPES)}, got {pass_type!r}")
    kind, pass_filter = PASS_TYPES[pass_type]
    arguments = {"type": kind, "use_selected_to_active": False}
    if pass_filter:
        arguments["pass_filter"] = pass_filter
    if kind == "NORMAL":
        arguments["normal_space"] = "OBJECT"
    if selected_to_active is not None:
        arguments.update(use_selected_to_active=True, cage_extrusion=float(selected_to_active.extrusion),
                         max_ray_distance=float(selected_to_active.max_ray_distance),
                         use_cage=bool(selected_to_active.use_cage), cage_object=selected_to_active.cage or "")
    return arguments


def _run(arguments: dict, what: str) -> None:
    try:
        result = bpy.ops.object.bake(**arguments)
    except RuntimeError as error:
        raise BakeError(f"Blender's baker could not evaluate the materials of {what}: "
                        f"{str(error).replace('Error: ', '').strip()}") from None
    if result != {"FINISHED"}:
        raise BakeError(f"Blender's baker could not evaluate the materials of {what} ({result})")


def bake_texels(context, obj, pass_type: str, width: int, height: int, uv_map: str, *, uv_origin=(0, 0),
                materials=None, selected_to_active=None, margin: int = 2, samples: int = 1) -> np.ndarray:
    """(H, W, 4) float32 of ``obj``'s texels (row 0 at the bottom; alpha 1 where baked or in the
    margin, 0 elsewhere) through UV map ``uv_map`` shifted by ``uv_origin`` (a UDIM tile's).
    ``materials``: the materials whose triangles are baked (None: all); ``selected_to_active``: a
    :class:`SelectedToActive` (the sources' materials, seen from this target)."""
    scene, view_layer = context.scene, context.view_layer
    mesh = obj.data
    if uv_map not in mesh.uv_layers:
        raise BakeError(f"'{obj.name}' has no UV map '{uv_map}' to evaluate its materials through")
    image = _new_image(_IMAGE, int(width), int(height))
    spare = _new_image(_IMAGE + "Spare", 1, 1)
    wanted = None if materials is None else {m.name for m in materials if m is not None}
    layer = uv_map
    added_uv = None
    try:
        if tuple(uv_origin) != (0, 0):
            added_uv = _shifted_uv_map(mesh, uv_map, uv_origin)
            layer = added_uv
        arguments = _operator_arguments(pass_type, selected_to_active)
        arguments.update(margin=int(margin), margin_type="EXTEND", use_clear=False, target="IMAGE_TEXTURES",
                         save_mode="INTERNAL", uv_layer=layer)
        others = [] if selected_to_active is None else list(selected_to_active.sources)
        with one_sample_cycles(scene, samples), _selection(view_layer, obj, others), \
                _image_nodes(obj, lambda m: image if wanted is None or m.name in wanted else spare):
            _run(arguments, f"'{obj.name}'")
        pixels = np.empty(int(width) * int(height) * 4, np.float32)
        image.pixels.foreach_get(pixels)
        return pixels.reshape(int(height), int(width), 4)
    finally:
        if added_uv is not None and added_uv in mesh.uv_layers:
            mesh.uv_layers.remove(mesh.uv_layers[added_uv])
        bpy.data.images.remove(image)
        bpy.data.images.remove(spare)


def _shifted_uv_map(mesh, uv_map: str, origin) -> str:
    """A temporary UV map: ``uv_map`` minus ``origin`` (a UDIM tile's lower-left corner)."""
    source = mesh.uv_layers[uv_map]
    uv = np.empty(len(mesh.loops) * 2, np.float32)
    source.data.foreach_get("uv", uv)
    active, render = mesh.uv_layers.active, next((u for u in mesh.uv_layers if u.active_render), None)
    layer = mesh.uv_layers.new(name=_UV, do_init=False)
    if layer is None:
        raise BakeError(f"'{mesh.name}' has the most UV maps Blender allows: remove one to bake its materials")
    name = layer.name
    shifted = uv.reshape(-1, 2) - np.asarray(origin, np.float32)
    mesh.uv_layers[name].data.foreach_set("uv", shifted.ravel())
    if active is not None:
        mesh.uv_layers.active = mesh.uv_layers[active.name]
    if render is not None:
        mesh.uv_layers[render.name].active_render = True
    return name


def bake_corners(context, obj, pass_type: str, *, selected_to_active=None, samples: int = 1) -> np.ndarray:
    """(L, 4) float32 of ``obj``'s face corners (Cycles samples each at its vertex, nudged into the
    face), through a temporary float colour attribute on the corners."""
    scene, view_layer = context.scene, context.view_layer
    mesh = obj.data
    colors = mesh.color_attributes
    previous = colors.active_color.name if colors.active_color is not None else None
    previous_render = next((a.name for a in colors if colors.render_color_index >= 0
                            and colors[colors.render_color_index] == a), None)
    attribute = colors.new(_ATTRIBUTE, "FLOAT_COLOR", "CORNER")
    name = attribute.name
    try:
        colors.active_color = colors[name]
        arguments = _operator_arguments(pass_type, selected_to_active)
        arguments.update(target="VERTEX_COLORS", use_clear=True)
        others = [] if selected_to_active is None else list(selected_to_active.sources)
        with one_sample_cycles(scene, samples), _selection(view_layer, obj, others):
            _run(arguments, f"'{obj.name}'")
        values = np.empty(len(mesh.loops) * 4, np.float32)
        colors[name].data.foreach_get("color", values)
        return values.reshape(-1, 4)
    finally:
        if name in colors:
            colors.remove(colors[name])
        if previous is not None and previous in colors:
            colors.active_color = colors[previous]
        if previous_render is not None and previous_render in colors:
            colors.render_color_index = list(colors).index(colors[previous_render])


class SelectedToActive:
    """What a selected-to-active material bake needs: the sources and Cycles' ray settings."""

    def __init__(self, sources, settings):
        self.sources = list(sources)
        self.extrusion = settings.cage_extrusion
        self.max_ray_distance = settings.max_ray_distance
        self.use_cage = settings.use_cage
        self.cage = settings.cage_in_use


# --------------------------------------------------------------------------- transmittance

@contextlib.contextmanager
def transmittance_materials(obj):
    """``obj``'s materials replaced, for the duration, by copies that emit their transparent weight
    (what Cycles' shadow rays pass through): each Principled BSDF by an Emission of 1 - Alpha, each
    Transparent BSDF by one of its (grey) colour, every other shader by black; Mix and Add Shaders
    mix them as they mixed the shaders.  An EMIT bake then gives the transmittance per texel.
    Yields {material name: its copy}."""
    swapped = []
    try:
        for slot in obj.material_slots:
            material = slot.material
            if material is None or material.node_tree is None:
                continue
            copy = material.copy()
            _emit_transparent_weight(copy.node_tree)
            swapped.append((slot, material, copy))
            slot.material = copy
        yield {material.name: copy for _, material, copy in swapped}
    finally:
        for slot, material, copy in swapped:
            slot.material = material
            bpy.data.materials.remove(copy)


def _emit_transparent_weight(tree) -> None:
    out = material_trees.output_node(tree)
    if out is None:
        return
    stack, seen = [out.inputs["Surface"]], set()
    while stack:
        socket = stack.pop()
        if not socket.is_linked:
            continue
        link = socket.links[0]
        node = link.from_node
        if node.as_pointer() in seen:
            continue
        seen.add(node.as_pointer())
        if node.type == "REROUTE":
            stack.append(node.inputs[0])
            continue
        if node.type in ("MIX_SHADER", "ADD_SHADER"):
            stack.extend(s for s in node.inputs if s.type == "SHADER")
            continue
        emission = tree.nodes.new("ShaderNodeEmission")
        emission.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        strength = emission.inputs["Strength"]
        if node.type == "BSDF_PRINCIPLED":
            alpha = node.inputs["Alpha"]
            if alpha.is_linked:
                minus = tree.nodes.new("ShaderNodeMath")
                minus.operation = "SUBTRACT"
                minus.inputs[0].default_value = 1.0
                tree.links.new(alpha.links[0].from_socket, minus.inputs[1])
                tree.links.new(minus.outputs[0], strength)
            else:
                strength.default_value = 1.0 - float(alpha.default_value)
        elif node.type == "BSDF_TRANSPARENT":
            strength.default_value = float(node.inputs["Color"].default_value[0])
        else:
            strength.default_value = 0.0
        for target in [out.to_socket for out in node.outputs[link.from_socket.name].links]:
            tree.links.new(emission.outputs[0], target)
