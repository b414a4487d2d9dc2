"""Plan the world's radiance for the core: a uniform colour, an environment image, or a render.

- No world, or a world whose output is unlinked: black (what Cycles renders).
- Background (or Emission) with unlinked Color and Strength: a uniform colour, integrated in
  closed form; no table is built.
- Background fed by an equirectangular Environment Texture, directly or through one Mapping
  node fed by Texture Coordinate > Generated, with an unlinked Strength: the image's pixels
  (scene linear; byte images decoded from sRGB) resampled through the mapping
  (:mod:`addon.environment_maps`).
- Anything else (sky textures, gradients, mixes, node groups, light-path tricks, muted nodes,
  byte images in other colour spaces): Cycles renders the world once to an equirectangular
  panorama (a panoramic camera at the origin in a temporary scene with no objects) and that
  image is used.  Note that a world that shows camera rays something other than diffuse rays
  (Light Path > Is Camera Ray) is then seen as the camera sees it.

:func:`plan_world` only inspects nodes (cheap, for the plan); :func:`environment` reads or
renders the map.
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import environment_maps

#: Panorama size for a rendered world (width; height is half), and its samples per pixel.
PANORAMA_WIDTH = 512
PANORAMA_SAMPLES = 16
#: Map width beyond which images are box-filtered down: the core samples at most 32 points per
#: table cell of ~pi/K radians, i.e. it resolves maps up to about 32 K pixels wide.
MAX_MAP_WIDTH = 4096


@dataclass
class WorldPlan:
    """How the world will be given to the core."""

    kind: str                        # NOT_NEEDED, UNIFORM, ENVIRONMENT_TEXTURE, PANORAMA
    description: str
    colour: tuple = (0.0, 0.0, 0.0)  # UNIFORM: linear RGB (colour x strength)
    image: object = None             # ENVIRONMENT_TEXTURE: the bpy Image
    strength: float = 1.0
    mapping: dict | None = None      # ENVIRONMENT_TEXTURE: Mapping node values, or None
    interpolation: str = "Linear"
    world_name: str = ""
    notes: list[str] = field(default_factory=list)


def _ensure_world_nodes(world) -> bool:
    """Whether the world uses its node tree (always in Blender 5; a flag before)."""
    if bpy.app.version >= (5, 0, 0):
        return world.node_tree is not None
    return bool(world.use_nodes) and world.node_tree is not None


def linked_from(socket):
    """(node, output socket) feeding ``socket`` through reroutes, or (None, None) if unlinked."""
    seen = 0
    while socket.is_linked and seen < 64:
        link = socket.links[0]
        if not link.is_valid or link.is_muted:
            return None, None
        node = link.from_node
        if node.type == "REROUTE":
            socket = node.inputs[0]
            seen += 1
            continue
        return node, link.from_socket
    return None, None


def _active_output(tree):
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_WORLD" and n.target in ("ALL", "CYCLES")]
    for node in outputs:
        if node.is_active_output:
            return node
    return outputs[0] if outputs else None


def _rgb(socket) -> np.ndarray:
    return np.asarray(socket.default_value[:3], dtype=np.float64)


def _panorama(world, reason: str) -> WorldPlan:
    return WorldPlan("PANORAMA", f"'{world.name}' rendered by Cycles as a {PANORAMA_WIDTH}x{PANORAMA_WIDTH // 2} "
                     f"panorama ({reason})", world_name=world.name)


def _uniform(colour, why: str) -> WorldPlan:
    colour = tuple(float(c) for c in np.maximum(colour, 0.0))
    return WorldPlan("UNIFORM", f"uniform colour ({colour[0]:.3g}, {colour[1]:.3g}, {colour[2]:.3g}) {why}, "
                     "closed form", colour=colour)


def plan_world(world, needed: bool = True) -> WorldPlan:
    """Inspect ``world`` (may be None) and decide how its radiance reaches the core."""
    if not needed:
        return WorldPlan("NOT_NEEDED", "not needed (no output depends on the world's radiance)")
    if world is None:
        return _uniform((0, 0, 0), "(the scene has no world: black)")
    if not _ensure_world_nodes(world):
        return _uniform(world.color, f"of world '{world.name}' (no nodes)")
    tree = world.node_tree
    output = _active_output(tree)
    if output is None:
        return _uniform((0, 0, 0), f"(world '{world.name}' has no World Output: black)")
    shader, _ = linked_from(output.inputs["Surface"])
    if shader is None:
        return _uniform((0, 0, 0), f"(world '{world.name}' output is unlinked: black)")
    if shader.mute or shader.type not in ("BACKGROUND", "EMISSION"):
        return _panorama(world, f"its surface is a {shader.bl_label} node")
    strength_socket, colour_socket = shader.inputs["Strength"], shader.inputs["Color"]
    if strength_socket.is_linked:
        return _panorama(world, "its Strength is linked")
    strength = float(strength_socket.default_value)
    if not colour_socket.is_linked:
        return _uniform(_rgb(colour_socket) * strength, f"of world '{world.name}'")
    texture, socket = linked_from(colour_socket)
    if texture is None:
        return _uniform(_rgb(colour_socket) * strength, f"of world '{world.name}'")
    if texture.mute or texture.type != "TEX_ENVIRONMENT" or socket.name != "Color":
        return _panorama(world, f"its colour comes from a {texture.bl_label} node")
    if texture.projection != "EQUIRECTANGULAR":
        return _panorama(world, f"its environment texture uses the {texture.projection.lower()} projection")
    image = texture.image
    if image is None:
        return _panorama(world, "its environment texture has no image")
    if image.source not in ("FILE", "GENERATED"):
        return _panorama(world, f"its environment image is a {image.source.lower()}")
    space = image.colorspace_settings.name
    if not image.is_float and space not in environment_maps.LINEAR_SPACES | environment_maps.SRGB_SPACES:
        return _panorama(world, f"its byte image is in colour space '{space}'")
    mapping = None
    vector_node, vector_socket = linked_from(texture.inputs["Vector"])
    if vector_node is not None:
        if vector_node.type == "TEX_COORD" and vector_socket.name == "Generated":
            pass
        elif vector_node.type == "MAPPING" and not vector_node.mute:
            source, source_socket = linked_from(vector_node.inputs["Vector"])
            if source is None or source.type != "TEX_COORD" or source_socket.name != "Generated":
                return _panorama(world, "its Mapping node is not fed by Texture Coordinate > Generated")
            names = ("Location", "Rotation", "Scale")
            if any(vector_node.inputs[n].is_linked for n in names if n in vector_node.inputs):
                return _panorama(world, "its Mapping node has linked inputs")
            mapping = {"vector_type": vector_node.vector_type}
            for n in names:
                mapping[n.lower()] = (tuple(vector_node.inputs[n].default_value) if n in vector_node.inputs
                                      else ((1.0, 1.0, 1.0) if n == "Scale" else (0.0, 0.0, 0.0)))
        else:
            return _panorama(world, f"its environment texture's vector comes from a {vector_node.bl_label} node")
    rotation = ""
    if mapping is not None:
        degrees = ", ".join(f"{math.degrees(a):.4g}" for a in mapping["rotation"])
        rotation = f", {mapping['vector_type'].lower()} mapping rotated ({degrees}) deg"
    plan = WorldPlan("ENVIRONMENT_TEXTURE",
                     f"environment image '{image.name}' {image.size[0]}x{image.size[1]} "
                     f"({'float' if image.is_float else space}) x {strength:.4g}{rotation}",
                     image=image, strength=strength, mapping=mapping, interpolation=texture.interpolation,
                     world_name=world.name)
    if any(n.type == "LIGHT_PATH" for n in tree.nodes):
        plan.notes.append("the world has a Light Path node that does not feed the background")
    return plan


def _image_pixels(image) -> np.ndarray:
    """(H, W, 3) float32 top-down scene-linear pixels of a bpy Image."""
    width, height = image.size
    channels = image.channels
    if width == 0 or height == 0 or len(image.pixels) == 0:
        where = image.filepath or "(packed)"
        raise ValueError(f"environment image '{image.name}' could not be loaded ({where}): Cycles would "
                         "render it magenta. Fix the path or pack the image")
    buffer = np.empty(width * height * channels, np.float32)
    image.pixels.foreach_get(buffer)
    buffer = buffer.reshape(height, width, channels)[::-1]
    if channels == 1:
        buffer = np.repeat(buffer, 3, axis=2)
    rgb = np.ascontiguousarray(buffer[..., :3])
    return environment_maps.to_linear(rgb, image.colorspace_settings.name, image.is_float)


def environment(plan: WorldPlan, scene=None):
    """The core's ``environment`` argument for a plan: None (not needed), an RGB triple, or an
    (H, W, 3) float32 array (read from the image, or rendered: this may take a second)."""
    if plan.kind == "NOT_NEEDED":
        return None
    if plan.kind == "UNIFORM":
        return np.asarray(plan.colour, dtype=np.float64)
    if plan.kind == "ENVIRONMENT_TEXTURE":
        pixels = _image_pixels(plan.image)
        transform = None
        if plan.mapping is not None:
            m = plan.mapping
            transform = environment_maps.mapping_transform(m["vector_type"], m["location"], m["rotation"], m["scale"])
        array = environment_maps.resample(pixels, transform, plan.interpolation, max_width=MAX_MAP_WIDTH)
        # Note: HDR files can hold slightly negative texels (ringing around the sun in Blender's
        # own sunset.exr: 4 texels down to -8e-4); the core takes radiance >= 0 only, so clamp
        # them, as the panorama path does.
        return np.maximum(array * np.float32(plan.strength), np.float32(0.0))
    if plan.kind == "PANORAMA":
        return render_panorama(bpy.data.worlds[plan.world_name])
    raise ValueError(f"unknown world plan {plan.kind!r}")


# Camera rotation (XYZ Euler, radians) under which Cycles' equirectangular panorama has the
# core's layout: image centre along +X, +Y a quarter to the left, +Z at the top.  Cycles' panorama
# camera looks along its local -Z with +Y up, like every Blender camera; rotating it so local -Z
# maps to +X and local +Y to +Z gives the world's own equirectangular layout.
PANORAMA_CAMERA_ROTATION = (math.pi / 2, 0.0, -math.pi / 2)


def render_panorama(world, width: int = PANORAMA_WIDTH, samples: int = PANORAMA_SAMPLES) -> np.ndarray:
    """Render ``world`` alone with Cycles as a (width/2, width, 3) float32 equirectangular
    panorama in the core's convention (row 0 up, centre +X).  Leaves no data behind."""
    height = max(1, width // 2)
    scene = bpy.data.scenes.new("SB_WorldPanorama")
    camera_data = bpy.data.cameras.new("SB_WorldPanoramaCamera")
    camera = bpy.data.objects.new("SB_WorldPanoramaCamera", camera_data)
    handle, path = tempfile.mkstemp(suffix=".exr", prefix="sb_world_")
    os.close(handle)
    image = None
    had_render_result = any(i.type == "RENDER_RESULT" for i in bpy.data.images)
    try:
        scene.world = world
        scene.collection.objects.link(camera)
        scene.camera = camera
        camera.location = (0.0, 0.0, 0.0)
        camera.rotation_mode = "XYZ"
        camera.rotation_euler = PANORAMA_CAMERA_ROTATION
        camera_data.type = "PANO"
        if hasattr(camera_data, "panorama_type"):
            camera_data.panorama_type = "EQUIRECTANGULAR"
            camera_data.longitude_min, camera_data.longitude_max = -math.pi, math.pi
            camera_data.latitude_min, camera_data.latitude_max = -math.pi / 2, math.pi / 2
        else:  # Blender before 4.0 kept these in the Cycles settings
            camera_data.cycles.panorama_type = "EQUIRECTANGULAR"
        render = scene.render
        render.engine = "CYCLES"
        render.resolution_x, render.resolution_y, render.resolution_percentage = width, height, 100
        render.film_transparent = False
        render.use_compositing = False
        render.use_sequencer = False
        cycles = scene.cycles
        cycles.device = "CPU"
        cycles.samples = int(samples)
        cycles.use_adaptive_sampling = False
        cycles.use_denoising = False
        cycles.pixel_filter_type = "BOX"
        cycles.filter_width = 1.0
        cycles.seed = 0
        settings = render.image_settings
        settings.file_format = "OPEN_EXR"
        settings.color_depth = "32"
        settings.color_mode = "RGB"
        render.filepath = path
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.exposure = 0.0
        scene.view_settings.gamma = 1.0
        with bpy.context.temp_override(scene=scene):
            bpy.ops.render.render(write_still=True, scene=scene.name)
        image = bpy.data.images.load(path, check_existing=False)
        image.colorspace_settings.name = "Non-Color"  # EXR pixels are scene linear already
        pixels = np.empty(width * height * image.channels, np.float32)
        image.pixels.foreach_get(pixels)
        pixels = pixels.reshape(height, width, image.channels)[::-1, :, :3]
        return np.ascontiguousarray(np.maximum(pixels, 0.0), dtype=np.float32)
    finally:
        if image is not None:
            bpy.data.images.remove(image)
        if not had_render_result:  # rendering created it; leave the file as it was
            for leftover in [i for i in bpy.data.images if i.type == "RENDER_RESULT"]:
                bpy.data.images.remove(leftover)
        bpy.data.objects.remove(camera)
        bpy.data.cameras.remove(camera_data)
        bpy.data.scenes.remove(scene)
        try:
            os.remove(path)
        except OSError:
            pass
