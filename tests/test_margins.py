"""Bake margins of both of Blender's types (addon/margins.py), texel by texel against Cycles' own.

The margin is checked apart from what is baked: Cycles bakes an emission shader (the object's
coordinates as colour, noise-free at one sample) without a margin, ``addon.margins`` fills the
margin around that bake, and the result must equal Cycles' bake of the same with the margin, on
meshes whose UV maps have seams across islands (the default cube's cross, a UV sphere's seam and
poles).  Then the engine's own bakes are checked to use the margin they are asked for, and the
scene's Margin Type to be the default.
"""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import margins  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from addon.texels import rasterize_uv  # noqa: E402
from blend_scenes import cycles_bake  # noqa: E402
from tests import margin_reference  # noqa: E402
from tests.addon_support import blank, image_pixels, select_only, uniform_world  # noqa: E402

__all__ = ["blank"]


def _read(sequence, attribute, count, dtype, width=1):
    values = np.empty(count * width, dtype)
    sequence.foreach_get(attribute, values)
    return values.reshape(count, width) if width > 1 else values


def _emissive(obj):
    """The object's coordinates as emitted colour: smooth, different on every face."""
    material = bpy.data.materials.new("Coordinates")
    cycles_bake._ensure_nodes(material)
    tree = material.node_tree
    for node in list(tree.nodes):
        tree.nodes.remove(node)
    coordinates, emission = tree.nodes.new("ShaderNodeTexCoord"), tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(coordinates.outputs["Object"], emission.inputs["Color"])
    tree.links.new(emission.outputs[0], output.inputs[0])
    obj.data.materials.append(material)


def _ours_around(obj, baked, margin, margin_type, heap=None):
    """addon.margins around Cycles' margin-0 bake ``baked`` (H, W, 4) of ``obj`` (``heap``: the
    texel-by-texel reference of tests/margin_reference.py with that walk queue instead)."""
    mesh = obj.data
    mesh.calc_loop_triangles()
    loops, triangles = len(mesh.loops), len(mesh.loop_triangles)
    topology = margins.UVTopology(_read(mesh.polygons, "loop_start", len(mesh.polygons), np.int64),
                                  _read(mesh.polygons, "loop_total", len(mesh.polygons), np.int64),
                                  _read(mesh.uv_layers.active.data, "uv", loops, np.float32, 2),
                                  _read(mesh.loops, "edge_index", loops, np.int64))
    triangle_loops = _read(mesh.loop_triangles, "loops", triangles, np.int64, 3)
    polygons = _read(mesh.loop_triangles, "polygon_index", triangles, np.int64)
    height, width = baked.shape[:2]
    samples = rasterize_uv(topology.loop_uvs[triangle_loops], width, height)
    owner = np.full(width * height, -1, np.int64)
    owner[samples.pixel] = polygons[samples.triangle]
    mask = baked[..., 3] > 0
    assert np.array_equal(mask, samples.mask)  # our texels are Cycles' texels
    if heap is not None:
        return margin_reference.adjacent_faces(baked[..., :3], mask, margin, owner.reshape(height, width), topology,
                                               heap=heap)
    return margins.fill(baked[..., :3], mask, margin, margin_type, owner.reshape(height, width), topology)


@pytest.fixture
def empty():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.scene.world = bpy.data.worlds.new("World")
    yield
    bpy.ops.wm.read_factory_settings(use_empty=True)


@pytest.mark.parametrize("mesh, size, margin", [("cube", 64, 4), ("sphere", 96, 8)])
def test_both_margin_types_equal_cycles_texel_by_texel(empty, mesh, size, margin):
    if mesh == "cube":
        bpy.ops.mesh.primitive_cube_add()
    else:
        bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8)
    obj = bpy.context.active_object
    obj.name = "Target"
    _emissive(obj)
    baked, _, _ = cycles_bake.bake_image("Target", "EMIT", size=size, samples=1, margin=0)
    inside = baked[..., 3] > 0
    results = {}
    for margin_type in margins.MARGIN_TYPES:
        theirs, _, _ = cycles_bake.bake_image("Target", "EMIT", size=size, samples=1, margin=margin,
                                              margin_type=margin_type)
        ours, filled = _ours_around(obj, baked, margin, margin_type)
        assert np.array_equal(filled, theirs[..., 3] > 0), margin_type  # the same texels filled
        ring = filled & ~inside
        difference = np.abs(ours[ring] - theirs[ring, :3]).max(axis=1)
        assert ring.sum() > 200 and difference.max() < 1e-5, (margin_type, int((difference > 1e-5).sum()))
        results[margin_type] = theirs
    # The two types differ in every margin texel: the check tells them apart.
    differ = np.abs(results["ADJACENT_FACES"][..., :3] - results["EXTEND"][..., :3]).max(axis=2) > 1e-3
    assert differ[filled & ~inside].mean() > 0.9


def test_ties_of_blenders_walk_follow_its_heap(empty):
    """On the cube's cross, texels at the cross's inner corners lie as far from two islands: a walk
    that breaks ties otherwise than Blender's heap mirrors them across the other island's edge."""
    bpy.ops.mesh.primitive_cube_add()
    obj = bpy.context.active_object
    obj.name = "Target"
    _emissive(obj)
    baked, _, _ = cycles_bake.bake_image("Target", "EMIT", size=64, samples=1, margin=0)
    theirs, _, _ = cycles_bake.bake_image("Target", "EMIT", size=64, samples=1, margin=4,
                                          margin_type="ADJACENT_FACES")
    plain, _ = _ours_around(obj, baked, 4, "ADJACENT_FACES", heap=margin_reference.PlainHeap)
    exact, _ = _ours_around(obj, baked, 4, "ADJACENT_FACES")
    reference, _ = _ours_around(obj, baked, 4, "ADJACENT_FACES", heap=margin_reference.LibstdcxxHeap)
    assert np.array_equal(exact.view(np.uint32), reference.view(np.uint32))
    ring = (theirs[..., 3] > 0) & (baked[..., 3] == 0)
    assert np.abs(exact[ring] - theirs[ring, :3]).max() < 1e-5
    assert (np.abs(plain[ring] - theirs[ring, :3]).max(axis=1) > 1e-2).sum() >= 1


def test_the_engine_bakes_the_margin_type_it_is_given_and_the_scenes_by_default(blank):
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    cube.name = "Cube"
    bpy.ops.mesh.primitive_plane_add(size=6.0, location=(0.0, 0.0, -1.0))
    uniform_world()
    select_only(cube)
    scene = bpy.context.scene
    # The panel's Margin Type follows Blender's bake setting unless it is set.
    assert scene.silhouette_bake.margin_type == "SCENE" and scene.render.bake.margin_type == "ADJACENT_FACES"
    assert BakeSettings.from_scene(scene).margin_type == "ADJACENT_FACES"
    scene.render.bake.margin_type = "EXTEND"
    assert BakeSettings.from_scene(scene).margin_type == "EXTEND"
    scene.silhouette_bake.margin_type = "ADJACENT_FACES"
    assert BakeSettings.from_scene(scene).margin_type == "ADJACENT_FACES"
    # A bake with the margin equals addon.margins around the same bake without it.
    base = dict(outputs=("ao",), quality="DRAFT", width=48, height=48, samples_per_axis=1)
    engine.bake(bpy.context, BakeSettings(**base, margin=0), ["Cube"])
    bare = image_pixels("Cube_ao").copy()
    for margin_type in margins.MARGIN_TYPES:
        report = engine.bake(bpy.context, BakeSettings(**base, margin=3, margin_type=margin_type), ["Cube"])
        assert report.images == ["Cube_ao"]
        expected, filled = _ours_around(cube, bare, 3, margin_type)
        baked = image_pixels("Cube_ao")
        np.testing.assert_array_equal(baked[..., 3] > 0, filled)
        np.testing.assert_allclose(baked[filled, 0], expected[filled, 0], atol=1e-6)
