"""Lamps through the add-on (pip bpy): what the plan says about every lamp, what is skipped or not
supported, and that the baked images are the core's lamp integrals (independently recomputed from
addon.lights objects built by the test itself from the lamp's settings)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.blender import lights as scene_lights  # noqa: E402
from addon.core import Scene  # noqa: E402
from addon.lights import AreaLight, PointLight, SpotLight, Sun  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import (  # noqa: E402
    blank,
    box_on_ground,
    image_pixels,
    reference_occluders,
    select_only,
    uniform_world,
)

__all__ = ["blank"]  # the fixture, imported for pytest
ROOT = Path(__file__).resolve().parents[1]


def _lamp(kind, location=(0.0, 0.0, 3.0), rotation=(0.0, 0.0, 0.0), name=None, **props):
    data = bpy.data.lights.new(name or kind.title(), kind)
    for key, value in props.items():
        setattr(data, key, value)
    obj = bpy.data.objects.new(name or kind.title(), data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location, obj.rotation_euler = location, rotation
    return obj


def _settings(**kwargs):
    # One point per texel, as the references here place them (adaptive anti-aliasing: tests/test_antialiasing.py).
    base = dict(outputs=("irradiance",), quality="CUSTOM", resolution=32, width=16, height=16, margin=0,
                samples_per_axis=1)
    base.update(kwargs)
    return BakeSettings(**base)


def _plan_text(targets=("Ground",), **kwargs):
    return "\n".join(engine.plan(bpy.context, _settings(**kwargs), list(targets)).lines())


def _emissive(name, strength=5.0, colour=(1.0, 0.8, 0.6), linked=False):
    material = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    emission = tree.nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = strength
    emission.inputs["Color"].default_value = (*colour, 1.0)
    if linked:
        texture = tree.nodes.new("ShaderNodeTexChecker")
        tree.links.new(texture.outputs["Color"], emission.inputs["Color"])
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(emission.outputs[0], output.inputs["Surface"])
    return material


def test_the_plan_lists_every_lamp_and_how_it_is_computed(blank):
    ground, _ = box_on_ground()
    uniform_world((0.0, 0.0, 0.0))
    _lamp("SUN", name="Key", energy=3.0, angle=math.radians(2))
    _lamp("POINT", name="Fill", energy=50.0, shadow_soft_size=0.0)
    _lamp("POINT", name="Off", energy=0.0)
    hidden = _lamp("POINT", name="Hidden", energy=10.0)
    hidden.hide_render = True
    shy = _lamp("POINT", name="Shy", energy=10.0)
    shy.visible_diffuse = False
    _lamp("AREA", name="Away", location=(0, 0, 3), rotation=(math.pi, 0, 0), energy=100.0, size=1.0)
    _lamp("SPOT", name="Elsewhere", location=(20, 0, 3), rotation=(0, 0, 0), energy=100.0,
          spot_size=math.radians(20))
    portal = _lamp("AREA", name="Window", energy=100.0)
    portal.data.cycles.is_portal = True
    select_only(ground)
    text = _plan_text()
    assert "Lamps: 2 lamps (1 with soft shadows, 1 with no extent)" in text
    assert "Lamp 'Key' (sun, 3 W/m^2, angle 2 deg): soft shadows, integrated over its extent" in text
    assert "Lamp 'Fill' (point, 50 W): one shadow ray per point" in text
    assert "Lamp 'Off' (point, 0 W): skipped (no power)" in text
    assert "Lamp 'Hidden': skipped (hidden from render)" in text
    assert "Lamp 'Shy': skipped (not visible to diffuse rays)" in text
    assert "'Away' (area square 1 m, 100 W): skipped (it faces away from every target)" in text
    assert "'Elsewhere'" in text and "skipped (its cone misses every target)" in text
    assert "Lamp 'Window': skipped (a portal emits no light)" in text
    assert "Skipped: the world's integral (a black world: only the lamps light the targets)" in text
    # AO needs the world's integral: then it is not skipped.
    # AO in the same (unbounded) pass needs the world's integral; within the world's AO distance
    # it has a pass of its own, and the radiance pass skips the world.
    assert "world's integral" not in _plan_text(outputs=("ao", "irradiance"), ao_distance=math.inf)
    assert "Skipped: the world's integral for the radiance outputs (a black world: only the lamps light them)" in \
        _plan_text(outputs=("ao", "irradiance"), ao_distance=1.0)
    none = _plan_text(lights="NONE")
    assert "Lamps: not baked (Lights: None)" in none and "Skipped: lamps and emissive materials" in none


def test_unsupported_lamp_features_are_said_not_dropped(blank):
    ground, _ = box_on_ground()
    uniform_world((0.1, 0.1, 0.1))
    linked = _lamp("POINT", name="Linked", energy=100.0)
    collection = bpy.data.collections.new("Receivers")
    linked.light_linking.receiver_collection = collection
    textured = _lamp("POINT", name="Textured", location=(1, 0, 3), energy=100.0)
    textured.data.use_nodes = True
    tree = textured.data.node_tree
    emission = next(n for n in tree.nodes if n.type == "EMISSION")
    tree.links.new(tree.nodes.new("ShaderNodeTexNoise").outputs["Color"], emission.inputs["Color"])
    ies = _lamp("SPOT", name="Profiled", location=(-1, 0, 3), energy=100.0)
    ies.data.use_nodes = True
    ies_tree = ies.data.node_tree
    ies_node = ies_tree.nodes.new("ShaderNodeTexIES")
    ies_tree.links.new(ies_node.outputs[0], next(n for n in ies_tree.nodes if n.type == "EMISSION").inputs["Strength"])
    select_only(ground)
    text = _plan_text()
    assert "lamp 'Profiled': it has an IES profile (IES Texture node): node trees other than a constant" in text
    assert "lamp 'Linked' uses light linking, which is not supported: it lights every target" in text
    assert "lamp 'Textured': its Emission node's Color is linked: node trees other than a constant Emission" in text
    assert "Lamps: 3 lamps" in text  # all still light the bake


def test_emissive_materials_are_polygon_lamps_and_textured_emission_is_named(blank):
    ground, box = box_on_ground()
    uniform_world((0.0, 0.0, 0.0))
    box.data.materials.append(_emissive("Glow"))
    bpy.ops.mesh.primitive_plane_add(size=0.5, location=(1.5, 0.0, 2.0))
    neon = bpy.context.active_object
    neon.name = "Neon"
    neon.data.materials.append(_emissive("Sign", linked=True))
    select_only(ground)
    text = _plan_text()
    assert "Emission of 'Cube' material 'Glow' (6 faces, radiance (5, 4, 3)): polygon lamps with soft shadows" in text
    assert "Emission of 'Neon' material 'Sign' (1 face): not baked (its Emission node's Color is linked)" in text
    assert "Lamps: 6 emissive polygons" in text
    prepared = engine.prepare(bpy.context, _settings(), ["Ground"])
    assert len(prepared.lights) == 6 and all(len(p.vertices) == 4 for p in prepared.lights)


def test_selected_to_actives_hidden_target_emits_nothing_and_its_sources_emit(blank):
    """The objects a selected-to-active bake hides from the occluders (its target and cage) emit
    nothing either; its sources emit even when hidden from render, as they occlude."""
    ground, box = box_on_ground()
    box.data.materials.append(_emissive("Glow"))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    assert any("'Glow'" in line for line in scene_lights.collect(depsgraph, [ground], arrays=False).lines)
    hidden = scene_lights.collect(depsgraph, [ground], arrays=False, hidden={box.name})
    assert hidden.emissive_faces == 0 and not any("'Glow'" in line for line in hidden.lines)
    box.hide_render = True
    bpy.context.view_layer.update()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    assert scene_lights.collect(depsgraph, [ground], arrays=False).emissive_faces == 0
    assert scene_lights.collect(depsgraph, [ground], arrays=False, shown={box.name}).emissive_faces == 6


def test_baked_images_are_the_cores_lamp_integrals(blank):
    ground, box = box_on_ground()
    uniform_world((0.2, 0.3, 0.4))
    _lamp("SUN", name="Sun", rotation=(math.radians(30), 0, 0), energy=2.0, angle=math.radians(10))
    spot = _lamp("SPOT", name="Spot", location=(1.0, -1.0, 2.5), energy=300.0, shadow_soft_size=0.1,
                 spot_size=math.radians(60), spot_blend=0.2)
    spot.rotation_euler = (math.radians(20), 0.0, 0.0)
    area = _lamp("AREA", name="Panel", location=(-1.0, 0.5, 2.0), energy=150.0, shape="RECTANGLE", size=0.6,
                 size_y=0.3, spread=math.radians(100))
    select_only(ground)
    report = engine.bake(bpy.context, _settings(resolution=48))
    assert "3 lamps" in report.core_path
    # The same integral, from lamps the test builds itself from the settings above.
    bpy.context.view_layer.update()
    lights = [Sun(direction=tuple(-np.array(bpy.data.objects["Sun"].matrix_world.to_3x3().col[2])), strength=2.0,
                  angle=math.radians(10)),
              SpotLight(position=(1.0, -1.0, 2.5), power=300.0, radius=0.1, matrix=np.array(spot.matrix_world),
                        spot_size=math.radians(60), spot_blend=0.2),
              AreaLight(position=(-1.0, 0.5, 2.0), matrix=np.array(area.matrix_world), power=150.0,
                        shape="RECTANGLE", size=0.6, size_y=0.3, spread=math.radians(100))]
    prepared = engine.prepare(bpy.context, _settings(resolution=48), ["Ground"])
    vertices, triangles = reference_occluders()
    with Scene(vertices, triangles) as scene:
        expected = scene.integrate(prepared.positions, prepared.normals, outputs=("irradiance",), resolution=48,
                                   environment=(0.2, 0.3, 0.4), lights=lights)["irradiance"]
    (texture_set,) = prepared.works[0].texture_sets
    ours = image_pixels("Ground_irradiance").reshape(-1, 4)[texture_set.samples.pixel, :3]
    np.testing.assert_allclose(ours, expected, rtol=1e-6, atol=1e-7)
    assert np.ptp(ours[:, 0]) > 0.1  # lamps and shadows show


def test_lights_none_bakes_the_world_alone(blank):
    ground, _ = box_on_ground()
    uniform_world((0.5, 0.5, 0.5))
    _lamp("POINT", name="Bulb", energy=500.0)
    select_only(ground)
    engine.bake(bpy.context, _settings(lights="NONE"))
    world_only = image_pixels("Ground_irradiance").copy()
    engine.bake(bpy.context, _settings(lights="SCENE"))
    lit = image_pixels("Ground_irradiance")
    assert np.all(lit[..., :3] >= world_only[..., :3]) and lit[..., 0].max() > world_only[..., 0].max() + 0.1


def test_collect_reads_lamps_instanced_by_collections(blank):
    uniform_world((0.0, 0.0, 0.0))
    ground, _ = box_on_ground()
    source = bpy.data.collections.new("Lamps")
    data = bpy.data.lights.new("Bulb", "POINT")
    data.energy = 10.0
    lamp = bpy.data.objects.new("Bulb", data)
    source.objects.link(lamp)
    for x in (-1.0, 1.0):
        empty = bpy.data.objects.new(f"Instance{x:+.0f}", None)
        empty.instance_type = "COLLECTION"
        empty.instance_collection = source
        empty.location = (x, 0.0, 3.0)
        bpy.context.scene.collection.objects.link(empty)
    plan = scene_lights.collect(bpy.context.evaluated_depsgraph_get(), [ground])
    positions = sorted(tuple(round(c, 6) for c in light.position) for light in plan.lights)
    assert positions == [(-1.0, 0.0, 3.0), (1.0, 0.0, 3.0)]
    assert all(isinstance(light, PointLight) for light in plan.lights)


def test_command_line_lights_flag(tmp_path):
    from blend_scenes import generate

    (blend,) = generate.generate(["lamp_point"], tmp_path)
    outputs = {}
    for value in ("scene", "none"):
        out = tmp_path / value
        result = subprocess.run([sys.executable, "-m", "addon.batch", str(blend), "--objects", "Ground", "--outputs",
                                 "irradiance", "--size", "16", "--resolution", "16", "--lights", value, "--out",
                                 str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr[-2000:]
        outputs[value] = result.stderr
        report = json.loads((out / "report.json").read_text())
        assert report["settings"]["lights"] == value
    assert "Lamp 'Warm' (point, 150 W, radius 0.25 m, colour (1, 0.8, 0.6))" in outputs["scene"]
    assert "Lamps: not baked (Lights: None)" in outputs["none"]
    bad = subprocess.run([sys.executable, "-m", "addon.batch", str(blend), "--lights", "some"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "--lights" in bad.stderr
