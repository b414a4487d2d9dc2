"""The world as the core sees it: uniform colours, environment images (float and 8-bit sRGB,
strength, Mapping rotation) and worlds rendered as a panorama, checked against closed forms and
Cycles' Diffuse direct bake.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import environment_maps  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.blender import world as world_module  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import (  # noqa: E402
    attribute_values,
    blank,
    box_on_ground,
    environment_world,
    float_image,
    select_only,
    uniform_world,
)

__all__ = ["blank"]

COLOUR = np.array([0.9, 0.5, 0.2])


def _irradiance(ob, resolution=128, **kwargs):
    select_only(ob)
    settings = BakeSettings(outputs=("irradiance",), quality="CUSTOM", resolution=resolution, target="ATTRIBUTE",
                            attribute_domain="CORNER", **kwargs)
    report = engine.bake(bpy.context, settings)
    return attribute_values(ob, "sb_irradiance")[:, :3].copy(), report


def test_constant_image_equals_uniform_background(blank):
    ground, cube = box_on_ground()
    uniform_world(tuple(COLOUR), strength=1.0)
    uniform, report = _irradiance(cube)
    assert report.plan.world_kind == "UNIFORM" and report.core_path == "tangent-frame closed form"
    environment_world(float_image("constant", np.broadcast_to(COLOUR, (16, 32, 3))), strength=1.0)
    textured, report = _irradiance(cube)
    assert report.plan.world_kind == "ENVIRONMENT_TEXTURE" and report.core_path == "world-frame tables"
    assert (uniform / COLOUR).min() < 0.6  # the ground occludes: not a trivial comparison
    # Two discretisations of one integral (the core's tests bound their difference at this K).
    np.testing.assert_allclose(textured, uniform, atol=0.004 * COLOUR.max())


def test_strength_scales_linearly(blank):
    ground, cube = box_on_ground()
    rng = np.random.default_rng(3)
    image = float_image("sky", rng.uniform(0.1, 2.0, (32, 64, 3)))
    environment_world(image, strength=1.0)
    one, _ = _irradiance(cube, resolution=32)
    environment_world(image, strength=2.5)
    scaled, _ = _irradiance(cube, resolution=32)
    np.testing.assert_allclose(scaled, 2.5 * one, rtol=1e-6)
    uniform_world(tuple(COLOUR), strength=1.0)
    one, _ = _irradiance(cube, resolution=32)
    uniform_world(tuple(COLOUR), strength=3.0)
    scaled, _ = _irradiance(cube, resolution=32)
    np.testing.assert_allclose(scaled, 3.0 * one, rtol=1e-6)


def test_negative_texels_are_clamped(blank):
    # Blender's bundled sunset.exr has a few negative texels; the bake must not fail on them.
    ground, cube = box_on_ground()
    sky = np.broadcast_to(COLOUR, (16, 32, 3)).copy()
    sky[3, 5] = (-0.01, 0.2, -1e-4)
    environment_world(float_image("ringing", sky))
    plan = world_module.plan_world(bpy.context.scene.world)
    assert world_module.environment(plan, bpy.context.scene).min() >= 0.0
    values, report = _irradiance(cube, resolution=16)
    assert report.core_path == "world-frame tables" and np.all(np.isfinite(values))


def test_byte_srgb_image_is_decoded(blank, tmp_path):
    oiio = pytest.importorskip("OpenImageIO")
    path = str(tmp_path / "grey.png")
    value = np.array([200, 128, 40], np.uint8)
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(16, 8, 3, "uint8"))
    out.write_image(np.broadcast_to(value, (8, 16, 3)).copy())
    out.close()
    image = bpy.data.images.load(path)
    assert image.colorspace_settings.name == "sRGB" and not image.is_float
    ground, cube = box_on_ground()
    environment_world(image)
    textured, report = _irradiance(cube)
    linear = environment_maps.srgb_to_linear(value / 255.0)
    uniform_world(tuple(linear))
    uniform, _ = _irradiance(cube)
    np.testing.assert_allclose(textured, uniform, atol=0.004 * linear.max())
    # In a colour space the add-on cannot decode, the world is rendered instead.
    image.colorspace_settings.name = "Filmic Log" if "Filmic Log" in _spaces() else "AgX Log"
    environment_world(image)
    assert world_module.plan_world(bpy.context.scene.world).kind == "PANORAMA"


def _spaces():
    prop = bpy.types.ColorManagedInputColorspaceSettings.bl_rna.properties["name"]
    return {item.identifier for item in prop.enum_items}


def test_world_plans(blank):
    assert world_module.plan_world(None).colour == (0.0, 0.0, 0.0)
    assert world_module.plan_world(None, needed=False).kind == "NOT_NEEDED"
    world = uniform_world((0.2, 0.4, 0.6), strength=2.0)
    plan = world_module.plan_world(world)
    assert plan.kind == "UNIFORM" and np.allclose(plan.colour, (0.4, 0.8, 1.2))
    image = float_image("sky", np.ones((8, 16, 3)))
    plan = world_module.plan_world(environment_world(image, strength=0.5, rotation=(0, 0, 90)))
    assert plan.kind == "ENVIRONMENT_TEXTURE" and plan.strength == 0.5
    assert plan.mapping["vector_type"] == "POINT" and np.allclose(plan.mapping["rotation"], (0, 0, math.pi / 2))
    # A sky texture, and a strength driven by a node, both need the panorama.
    world = uniform_world()
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    world.node_tree.links.new(sky.outputs["Color"], background.inputs["Color"])
    scenes = len(bpy.data.scenes)
    assert world_module.plan_world(world).kind == "PANORAMA"
    assert len(bpy.data.scenes) == scenes  # planning renders nothing
    world = uniform_world()
    light_path = world.node_tree.nodes.new("ShaderNodeLightPath")
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    world.node_tree.links.new(light_path.outputs["Is Camera Ray"], background.inputs["Strength"])
    assert world_module.plan_world(world).kind == "PANORAMA"


def linear_world(offset, slope):
    """A world whose radiance is offset + slope * d per channel (d the view direction): its
    irradiance over an open hemisphere is E/pi = offset + (2/3) slope * n, exactly."""
    world = uniform_world()
    tree = world.node_tree
    background = next(n for n in tree.nodes if n.type == "BACKGROUND")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    fma = tree.nodes.new("ShaderNodeVectorMath")
    fma.operation = "MULTIPLY_ADD"
    fma.inputs[1].default_value = slope
    fma.inputs[2].default_value = offset
    tree.links.new(coords.outputs["Generated"], fma.inputs[0])
    tree.links.new(fma.outputs["Vector"], background.inputs["Color"])
    return world


def oriented_quads(count=20, seed=2):
    """One object of small, far-apart quads facing many directions; returns it and the normals."""
    rng = np.random.default_rng(seed)
    normals = np.vstack([np.eye(3), -np.eye(3), rng.normal(size=(count - 6, 3))])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    vertices, faces = [], []
    for k, n in enumerate(normals):
        a = np.cross(n, [0.3, 0.5, 0.8])
        a /= np.linalg.norm(a)
        b = np.cross(n, a)
        centre = np.array([50.0 * k, 0.0, 0.0])
        base = len(vertices)
        vertices += [tuple(centre + 0.05 * (sa * a + sb * b)) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        faces.append((base, base + 1, base + 2, base + 3))
    mesh = bpy.data.meshes.new("Quads")
    mesh.from_pydata(vertices, [], faces)
    mesh.update()
    ob = bpy.data.objects.new("Quads", mesh)
    bpy.context.scene.collection.objects.link(ob)
    return ob, normals


def test_rendered_panorama_matches_closed_form(blank):
    offset, slope = np.array([0.5, 0.4, 0.6]), np.array([0.4, -0.3, 0.35])
    linear_world(tuple(offset), tuple(slope))
    quads, normals = oriented_quads()
    ours, report = _irradiance(quads, resolution=64)
    assert report.plan.world_kind == "PANORAMA"
    assert set(bpy.data.scenes.keys()) == {"Scene"} and "SB_WorldPanoramaCamera" not in bpy.data.objects
    expected = offset + (2.0 / 3.0) * slope * normals
    per_face = ours.reshape(-1, 4, 3).mean(axis=1)
    np.testing.assert_allclose(per_face, expected, rtol=0.01)


def cycles_diffuse_direct_corners(ob, samples):
    """Cycles' DIFFUSE bake (direct only, no colour) into a corner-domain colour attribute."""
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.seed = 0
    attribute = ob.data.color_attributes.new("cycles", "FLOAT_COLOR", "CORNER")
    ob.data.color_attributes.active_color = attribute
    if not ob.data.materials:
        ob.data.materials.append(bpy.data.materials.new("Material"))
    select_only(ob)
    bpy.ops.object.bake(type="DIFFUSE", pass_filter={"DIRECT"}, target="VERTEX_COLORS")
    values = np.empty(len(ob.data.loops) * 4, np.float32)
    ob.data.color_attributes["cycles"].data.foreach_get("color", values)
    return values.reshape(-1, 4)[:, :3]


def asymmetric_sky(height=64, width=128):
    """A sky with a bright blob 40 degrees round from +X, 30 degrees up, and a tinted half."""
    d = environment_maps.pixel_directions(height, width)
    centre = np.array([math.cos(math.radians(30)) * math.cos(math.radians(40)),
                       math.cos(math.radians(30)) * math.sin(math.radians(40)), math.sin(math.radians(30))])
    blob = np.exp((d @ centre - 1.0) / 0.02)
    return np.stack([0.2 + 5 * blob, 0.1 + 0.1 * d[..., 0] + 3 * blob, 0.1 + 0.1 * (d[..., 1] > 0) + blob], axis=-1)


@pytest.mark.parametrize("rotation", [None, (20.0, -35.0, 70.0)])
def test_environment_convention_matches_cycles(blank, rotation):
    # The verdict on the core's equirectangular convention: a lit blob on one side of an
    # asymmetric sky, seen by quads facing every way, against Cycles.  A flipped azimuth, a
    # half-turn or a flipped latitude would be off by 50 % or more (checked by hand).
    environment_world(float_image("sky", asymmetric_sky()), rotation=rotation)
    quads, _ = oriented_quads()
    cycles = cycles_diffuse_direct_corners(quads, samples=256).reshape(-1, 4, 3).mean(axis=1)
    ours, report = _irradiance(quads, resolution=128)
    assert report.plan.world_kind == "ENVIRONMENT_TEXTURE"
    ours = ours.reshape(-1, 4, 3).mean(axis=1)
    np.testing.assert_allclose(ours, cycles, rtol=0.02)


def test_panorama_world_matches_cycles(blank):
    linear_world((0.5, 0.4, 0.6), (0.4, -0.3, 0.35))
    quads, _ = oriented_quads(12)
    cycles = cycles_diffuse_direct_corners(quads, samples=256).reshape(-1, 4, 3).mean(axis=1)
    ours, _ = _irradiance(quads, resolution=64)
    np.testing.assert_allclose(ours.reshape(-1, 4, 3).mean(axis=1), cycles, rtol=0.02)
