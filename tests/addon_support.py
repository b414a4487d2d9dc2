"""Fixtures and plumbing references for the add-on tests (tests/test_addon_*.py).

MolecularNodes' habit: pytest against the pip ``bpy`` module, the add-on registered once, and
every test starting from an empty file (``read_homefile``).  Scenes are built from primitives.

:func:`core_on_texels` and :func:`core_on_corners` are *plumbing* references, not independent
ones: they place shade points with the add-on's own texel and vertex code (``addon.texels``,
``addon.vertex_samples``) on the test's own reading of the mesh (tests/test_shade_points.py's
``read_surface_mesh``), read the occluders object by object with ``to_mesh`` (not through the
bake's ``depsgraph.object_instances`` export: :func:`reference_occluders` is independent) and run
``addon.core`` on them. A test that compares a bake with them checks the bake's plumbing -- the
occluder export, the core call, the write-back into images, attributes and files -- and not where
the shade points lie: that is checked independently by tests/test_shade_points.py (hand-derived
barycentrics, an exact point-in-triangle scan, real Cycles bakes), tests/test_cycles_conventions.py
and the Cycles regressions (tests/test_regression_cycles.py).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import addon  # noqa: E402
from addon.core import Scene  # noqa: E402
from addon.texels import texel_image, texel_shade_points  # noqa: E402
from addon.vertex_samples import corner_shade_points, corners_to_vertices, loop_vertices, samples_to_corners  # noqa: E402
from tests.test_shade_points import read_surface_mesh  # noqa: E402

_registered = False


def ensure_registered() -> None:
    global _registered
    if not _registered:
        addon.register()
        _registered = True


def ensure_unregistered() -> None:
    global _registered
    if _registered:
        addon.unregister()
        _registered = False


@pytest.fixture
def blank():
    """The add-on registered, an empty file before and after the test.  The file's Cycles diffuse
    bounce limit is 0: these suites check the direct light against direct-only references, and a
    bake's default bounces follow that limit (the bounced light's own tests set it or ``bounces``:
    tests/test_bounce_bake.py, tests/test_bounce_cycles.py)."""
    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    bpy.context.scene.cycles.diffuse_bounces = 0
    yield bpy
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


# --------------------------------------------------------------------------- scene builders

def uniform_world(colour=(1.0, 1.0, 1.0), strength=1.0):
    world = bpy.data.worlds.new("World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    background.inputs["Color"].default_value = (*colour, 1.0)
    background.inputs["Strength"].default_value = strength
    bpy.context.scene.world = world
    return world


def environment_world(image, strength=1.0, rotation=None):
    """A world: Environment Texture (image) [-> through a Mapping node rotated by ``rotation``
    degrees] -> Background."""
    world = uniform_world(strength=strength)
    tree = world.node_tree
    background = next(n for n in tree.nodes if n.type == "BACKGROUND")
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = image
    tree.links.new(texture.outputs["Color"], background.inputs["Color"])
    if rotation is not None:
        mapping = tree.nodes.new("ShaderNodeMapping")
        coords = tree.nodes.new("ShaderNodeTexCoord")
        mapping.inputs["Rotation"].default_value = [math.radians(a) for a in rotation]
        tree.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
        tree.links.new(mapping.outputs["Vector"], texture.inputs["Vector"])
    return world


def sky_and_ground_world():
    """An environment world of a warm sky over a blue patch low on one side (a 32 x 16 float
    image): light that changes with direction, so irradiance is unbounded and uneven."""
    sky = np.zeros((16, 32, 3), np.float32)
    sky[:6] = [2.0, 1.5, 1.0]
    sky[6:, :8] = [0.2, 0.4, 0.9]
    return environment_world(float_image("Sky", sky))


def float_image(name, pixels_top_down):
    """A float Blender image from (H, W, 3) top-down pixels (as a file stores them)."""
    pixels = np.asarray(pixels_top_down, np.float32)
    height, width = pixels.shape[:2]
    image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True)
    rgba = np.ones((height, width, 4), np.float32)
    rgba[..., :3] = pixels[::-1]
    image.pixels.foreach_set(rgba.ravel())
    image.pack()
    return image


def select_only(*objects):
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)
    bpy.context.view_layer.objects.active = objects[0] if objects else None


def box_on_ground(ground_size=4.0):
    """A ground plane (UVs from the primitive) with a cube standing on it; returns (ground, cube)."""
    bpy.ops.mesh.primitive_plane_add(size=ground_size, location=(0.0, 0.0, 0.0))
    ground = bpy.context.active_object
    ground.name = "Ground"
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.3, -0.2, 0.5))
    cube = bpy.context.active_object
    cube.name = "Cube"
    return ground, cube


# --------------------------------------------------------------------------- plumbing references

def reference_occluders():
    """World-space triangles of every render- and shadow-visible mesh object, one by one."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    vertices, triangles, offset = [], [], 0
    for ob in bpy.context.scene.objects:
        if ob.type != "MESH" or ob.hide_render or not ob.visible_shadow or not ob.visible_get():
            continue
        evaluated = ob.evaluated_get(depsgraph)
        mesh = evaluated.to_mesh()
        mesh.calc_loop_triangles()
        co = np.array([v.co[:] for v in mesh.vertices], np.float64)
        tri = np.array([t.vertices[:] for t in mesh.loop_triangles], np.int64).reshape(-1, 3)
        matrix = np.array(ob.matrix_world)
        vertices.append(co @ matrix[:3, :3].T + matrix[:3, 3])
        triangles.append(tri + offset)
        offset += len(co)
        evaluated.to_mesh_clear()
    return np.concatenate(vertices), np.concatenate(triangles)


def core_on_texels(ob, outputs, resolution, environment, width, height, margin=0, samples_per_axis=1,
                     max_distance=None):
    """{output: (H, W, C) texel image} and the samples: the core on the add-on's own texel shade
    points (a plumbing reference, see the module's docstring)."""
    surface = read_surface_mesh(bpy, ob)
    points, samples = texel_shade_points(surface, width, height, samples_per_axis=samples_per_axis)
    with Scene(*reference_occluders()) as scene:
        result = scene.integrate(points.position, points.normal, outputs=outputs, resolution=resolution,
                                 environment=environment, max_distance=max_distance)
    images = {}
    for name in outputs:
        values = np.asarray(result[name]).reshape(len(points), -1)
        images[name], _ = texel_image(values, samples, margin=margin)
    return images, samples


def core_on_corners(ob, outputs, resolution, environment, domain):
    """{output: (V or L, C)} per vertex (POINT) or corner (CORNER): the core on the add-on's own
    vertex samples (a plumbing reference, see the module's docstring)."""
    surface = read_surface_mesh(bpy, ob)
    points = corner_shade_points(surface)
    with Scene(*reference_occluders()) as scene:
        result = scene.integrate(points.position, points.normal, outputs=outputs, resolution=resolution,
                                 environment=environment)
    out = {}
    for name in outputs:
        corners, present = samples_to_corners(np.asarray(result[name]).reshape(len(points), -1), points,
                                              surface.loop_count)
        if domain == "POINT":
            corners, _ = corners_to_vertices(corners, loop_vertices(surface), len(surface.positions), present)
        out[name] = corners
    return out


def image_pixels(name):
    image = bpy.data.images[name]
    width, height = image.size
    pixels = np.empty(width * height * 4, np.float32)
    image.pixels.foreach_get(pixels)
    return pixels.reshape(height, width, 4)


def attribute_values(ob, name):
    attribute = ob.data.attributes[name]
    width = 4 if attribute.data_type == "FLOAT_COLOR" else 3
    key = "color" if attribute.data_type == "FLOAT_COLOR" else "vector"
    values = np.empty(len(attribute.data) * width, np.float32)
    attribute.data.foreach_get(key, values)
    return values.reshape(-1, width)
