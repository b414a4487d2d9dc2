"""Bent normals as engines take them: a tangent-space bent normal baked as an OpenGL normal map
(0.5 + 0.5 xyz, green Y up), fed into Blender's Normal Map node, must give back the direction the
core computed.

The torus of tests/test_tangent_space.py (rotated and unevenly scaled, over a ground; here smooth
all over) is baked twice with one point per texel: its bent normal in tangent space,
encoded, into an image, and its bent normal in world space, signed, as it came from the core.
The encoded image then drives a material (Image Texture, Closest, Non-Color -> Normal Map,
tangent space of the UV map -> Diffuse BSDF), and Cycles bakes that material's normal (in object
space, which Blender's bake writes as M^-1 n: turned back to world with M): texel by texel it must
point where ours does.  Cycles' Normal Map node bends normals that lean more than about 45
degrees from the surface back towards it (``ensure_valid_specular_reflection`` in its kernel), so
the comparison is over the texels whose bent normal leans less than 40 degrees.
"""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake  # noqa: E402
from tests.addon_support import blank, image_pixels, select_only  # noqa: E402
from tests.test_tangent_space import _scene  # noqa: E402

__all__ = ["blank"]
SIZE = 64
LEAN = 40.0


def _world(encoded, matrix):
    """Blender's object-space normal bake (0.5 + 0.5 of M^-1 n) back to unit world normals (M n)."""
    world = (2.0 * np.asarray(encoded, dtype=np.float64) - 1.0) @ matrix.T
    return world / np.linalg.norm(world, axis=-1, keepdims=True)


def _normal_map_material(obj, image):
    material = bpy.data.materials.new("BentNormalMap")
    cycles_bake._ensure_nodes(material)
    tree = material.node_tree
    for node in list(tree.nodes):
        tree.nodes.remove(node)
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image, texture.interpolation = image, "Closest"
    # The bake made it Non-Color (data); setting the colour space now would reload it from nothing.
    assert image.colorspace_settings.name == "Non-Color"
    normal_map = tree.nodes.new("ShaderNodeNormalMap")
    normal_map.space, normal_map.uv_map = "TANGENT", obj.data.uv_layers.active.name
    diffuse, output = tree.nodes.new("ShaderNodeBsdfDiffuse"), tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(texture.outputs["Color"], normal_map.inputs["Color"])
    tree.links.new(normal_map.outputs["Normal"], diffuse.inputs["Normal"])
    tree.links.new(diffuse.outputs[0], output.inputs[0])
    obj.data.materials.clear()
    obj.data.materials.append(material)


def test_a_tangent_space_bent_normal_map_through_the_normal_map_node_is_the_cores_direction(blank):
    torus = _scene()
    # Smooth all over: on a flat face Blender's bake frames use the polygon's normal and Cycles'
    # Normal Map node the triangle's, which differ where a quad is not planar (as the torus's are).
    torus.data.shade_smooth()
    select_only(torus)
    base = dict(outputs=("bent_normal",), quality="DRAFT", width=SIZE, height=SIZE, margin=0, samples_per_axis=1)
    engine.bake(bpy.context, BakeSettings(**base), ["Torus"])          # world space, signed
    direction = image_pixels("Torus_bent_normal")[..., :3].copy()
    bpy.data.images["Torus_bent_normal"].name = "Direction"
    engine.bake(bpy.context, BakeSettings(**base, bent_normal_space="TANGENT", bent_normal_encoding="OPENGL"),
                ["Torus"])
    encoded = bpy.data.images["Torus_bent_normal"]
    mapped = image_pixels("Torus_bent_normal")
    covered = mapped[..., 3] > 0
    assert covered.sum() > 1000 and mapped[covered, :3].min() >= 0.0 and mapped[covered, :3].max() <= 1.0
    matrix = np.array(torus.matrix_world)[:3, :3]
    surface, _, _ = cycles_bake.bake_image("Torus", "NORMAL", size=SIZE, samples=1, margin=0)
    surface = _world(surface[..., :3], matrix)               # the shading normal, without a normal map
    _normal_map_material(torus, encoded)
    cycles, _, _ = cycles_bake.bake_image("Torus", "NORMAL", size=SIZE, samples=1, margin=0)
    assert np.array_equal(cycles[..., 3] > 0, covered)
    through_node = _world(cycles[covered, :3], matrix)
    ours = direction[covered]
    angle = np.degrees(np.arccos(np.clip(np.einsum("qj,qj->q", through_node, ours), -1.0, 1.0)))
    # Cycles bends a normal map's normals that lean more than about 45 degrees from the surface
    # back towards it (ensure_valid_specular_reflection), so those texels are compared apart.
    lean = np.degrees(np.arccos(np.clip(np.einsum("qj,qj->q", surface[covered], ours), -1.0, 1.0)))
    upright = lean < LEAN
    assert upright.sum() > 500, upright.sum()
    assert angle[upright].max() < 0.1, angle[upright].max()      # measured: 0.016 degrees (float32 images)
    # The bent normals lean away from the surface where the torus and the ground see each other,
    # and the map's directions are not the world's: the comparison can fail.
    assert np.median(lean) > 15.0
    assert np.median(np.abs(2.0 * mapped[covered, :3] - 1.0 - ours)) > 0.1
