"""Held-out scenes for adaptive anti-aliasing (tests/test_antialiasing.py, tests/benchmarks/antialiasing.py).

They were made for this check and were not used to tune anything else (the regression scenes of
blend_scenes/ are): built from Blender primitives in memory, each a floor (the target, its own 0-1
UV square) with what makes texels bend.

- ``contact``: a box, a lying cylinder, a sphere and a leaning plank resting on the floor, under a
  uniform white world: contact shadows (AO and irradiance).
- ``lamps``: a floating torus, an ico sphere and a cone over the floor, lit by four lamps (a
  hard point lamp, a spot with a radius, a square area lamp, a sun with a 2 degree disc) under a
  black world: sharp and soft shadow edges (irradiance).
- ``thin``: rods 0.4 to 1 texel thick lying on the floor, and a fence of thin posts and wires
  above it, under a dim sky and a sun with a half-degree disc: thin geometry (AO and irradiance).
"""
from __future__ import annotations

import math

import bpy

SCENES = ("contact", "lamps", "thin")
#: Outputs compared per scene.
OUTPUTS = {"contact": ("ao", "irradiance"), "lamps": ("irradiance",), "thin": ("ao", "irradiance")}
FLOOR_SIZE = 4.0


def _world(colour):
    from tests.addon_support import uniform_world

    uniform_world(colour).light_settings.distance = 1000.0   # AO unbounded within these scenes


def _floor():
    bpy.ops.mesh.primitive_plane_add(size=FLOOR_SIZE)
    floor = bpy.context.active_object
    floor.name = "Floor"
    return floor


def _add(op, name, **kwargs):
    op(**kwargs)
    obj = bpy.context.active_object
    obj.name = name
    return obj


def _lamp(name, kind, location, rotation=(0.0, 0.0, 0.0), **settings):
    data = bpy.data.lights.new(name, kind)
    for key, value in settings.items():
        setattr(data, key, value)
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    obj.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(obj)
    return obj


def build_contact() -> None:
    _world((1.0, 1.0, 1.0))
    _floor()
    _add(bpy.ops.mesh.primitive_cube_add, "Box", size=0.8, location=(-0.9, 0.6, 0.4), rotation=(0, 0, 0.4))
    _add(bpy.ops.mesh.primitive_cylinder_add, "Log", radius=0.25, depth=1.6, vertices=24,
         location=(0.7, 0.9, 0.25), rotation=(0, math.pi / 2, 0.3))
    _add(bpy.ops.mesh.primitive_uv_sphere_add, "Ball", radius=0.35, location=(0.8, -0.8, 0.35))
    plank = _add(bpy.ops.mesh.primitive_cube_add, "Plank", size=1.0, location=(-0.7, -0.9, 0.38),
                 rotation=(0.0, math.radians(62), -0.5))
    plank.scale = (1.0, 0.3, 0.04)


def build_lamps() -> None:
    _world((0.0, 0.0, 0.0))
    _floor()
    _add(bpy.ops.mesh.primitive_torus_add, "Torus", major_radius=0.45, minor_radius=0.12, location=(-0.6, 0.5, 0.6),
         rotation=(0.5, 0.2, 0))
    _add(bpy.ops.mesh.primitive_ico_sphere_add, "Ico", radius=0.3, subdivisions=2, location=(0.7, 0.4, 0.5))
    _add(bpy.ops.mesh.primitive_cone_add, "Cone", radius1=0.35, depth=0.8, location=(0.1, -0.7, 0.7),
         rotation=(0.6, 0, 0))
    _lamp("Point", "POINT", (-1.0, 1.2, 2.2), energy=250.0, shadow_soft_size=0.0)
    _lamp("Spot", "SPOT", (1.4, 1.0, 2.0), rotation=(math.radians(-30), math.radians(30), 0), energy=400.0,
          shadow_soft_size=0.1, spot_size=math.radians(70), spot_blend=0.2)
    _lamp("Area", "AREA", (0.0, -1.2, 2.5), rotation=(math.radians(20), 0, 0), energy=150.0, size=1.0)
    _lamp("Sun", "SUN", (0, 0, 5), rotation=(math.radians(35), math.radians(-20), 0), energy=1.5,
          angle=math.radians(2.0))


def build_thin() -> None:
    _world((0.4, 0.5, 0.6))
    _floor()
    texel = FLOOR_SIZE / 128.0
    for k, (thickness, y, yaw) in enumerate(((0.4, -1.2, 0.1), (0.7, -0.7, -0.25), (1.0, -0.2, 0.5))):
        radius = 0.5 * thickness * texel
        _add(bpy.ops.mesh.primitive_cylinder_add, f"Rod{k}", radius=radius, depth=2.6, vertices=8,
             location=(0.0, y, radius), rotation=(0, math.pi / 2, yaw))
    for k in range(5):  # posts of a fence, and two wires along it
        _add(bpy.ops.mesh.primitive_cylinder_add, f"Post{k}", radius=0.015, depth=0.8, vertices=8,
             location=(-1.2 + 0.6 * k, 0.9, 0.4))
    for k, z in enumerate((0.35, 0.7)):
        _add(bpy.ops.mesh.primitive_cylinder_add, f"Wire{k}", radius=0.004, depth=2.6, vertices=6,
             location=(0.0, 0.9, z), rotation=(0, math.pi / 2, 0))
    _lamp("Sun", "SUN", (0, 0, 5), rotation=(math.radians(40), math.radians(25), 0), energy=2.0,
          angle=math.radians(0.5))


BUILDERS = {"contact": build_contact, "lamps": build_lamps, "thin": build_thin}


def build(name: str) -> None:
    """Replace the open file's contents by the scene ``name`` (the add-on must be registered)."""
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    BUILDERS[name]()
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob.name == "Floor")
    bpy.context.view_layer.objects.active = bpy.data.objects["Floor"]


# --------------------------------------------------------------------------- measuring


#: The goals of issue 27 against the 4 x 4 *As Cycles* bake: AO RMSE, irradiance RMSE / its mean,
#: and the shade points of the adaptive bake against the one-point bake's.
GOALS = {"ao": 0.003, "irradiance": 0.005, "points": 1.5}


def measure(name: str, size: int = 256, stride: int = 1, quality: str = "HIGH", threads: int = 2,
            target: str = "Floor", outputs=None) -> dict:
    """Scene ``name`` (one of SCENES, built now; else the open file) baked at ``size`` x ``size``
    three ways on the same shade points of ``target``, in one core scene: one point per texel,
    adaptive (the default), and the 4 x 4 *As Cycles* footprint in every ``stride``-th texel of
    every ``stride``-th row (all texels for 1).  Returns the errors of the first two against the
    third (AO RMSE; irradiance RMSE over the reference's mean) over those texels, the point
    counts, the refined and probed texels and the core seconds of the one-point pass and of the
    refinement."""
    import time

    import numpy as np

    from addon import antialiasing, core
    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from addon.texels import texel_image

    if name in BUILDERS:
        build(name)
    outputs = tuple(outputs or OUTPUTS[name])
    settings = BakeSettings(outputs=outputs, quality=quality, width=size, height=size, margin=0, threads=threads,
                            bounces=0)  # edges of direct light and shadow: what anti-aliasing is about
    prepared = engine.prepare(bpy.context, settings, [target])
    prepared.parts()  # every tile's points at once (the one-pass view): texture_set.samples, the refiners
    arguments = prepared.integrate_arguments()
    adaptive = prepared.adaptive
    texture_set = prepared.works[0].texture_sets[0]
    samples = texture_set.samples
    x, y = samples.pixel % size, samples.pixel // size
    lattice = np.flatnonzero((x % stride == 0) & (y % stride == 0))
    with core.Scene(prepared.vertices, prepared.triangles) as scene:
        started = time.perf_counter()
        first = scene.integrate(prepared.positions, prepared.normals, **arguments)
        first_seconds = time.perf_counter() - started
        started = time.perf_counter()
        clear = antialiasing.lift_clearer(scene, threads)  # as the engine's compute() does
        refinement = antialiasing.refine(adaptive, first,
                                         lambda p: scene.integrate(p.position, p.normal, **arguments),
                                         clear_lifts=clear)
        refine_seconds = time.perf_counter() - started
        reference = adaptive.footprints({(0, 0): lattice})
        values = scene.integrate(clear(reference.surface_positions, reference.positions), reference.normals,
                                 **arguments)
    works, merged = antialiasing.combine(prepared.works, first, refinement)
    merged_set = works[0].texture_sets[0]
    owner = np.repeat(np.arange(len(lattice)), reference.sets[0].counts)
    weight = reference.sets[0].samples.weight
    summary = adaptive.summary(refinement)
    out = {"scene": name, "size": size, "stride": stride, "texels": len(samples), "compared": len(lattice),
           "one_point_points": len(samples), "adaptive_points": len(samples) + summary.extra_points,
           "refined": summary.refined, "probed": summary.candidates, "tolerances": summary.tolerances,
           "one_point_seconds": first_seconds, "refine_seconds": refine_seconds, "errors": {}}
    for key in outputs:
        flat = np.asarray(values[key]).reshape(len(reference), -1)
        four = np.stack([np.bincount(owner, weight * flat[:, c], len(lattice)) for c in range(flat.shape[1])], 1)
        four /= np.bincount(owner, weight, len(lattice))[:, None]
        image, _ = texel_image(np.asarray(merged[key])[merged_set.start:merged_set.stop], merged_set.samples)
        ours = image.reshape(size * size, -1)[samples.pixel[lattice]]
        one = np.asarray(first[key]).reshape(len(samples), -1)[lattice]
        scale = 1.0 if key == "ao" else float(four.mean())
        out["errors"][key] = {"one_point": float(np.sqrt(((one - four) ** 2).mean())) / scale,
                              "adaptive": float(np.sqrt(((ours - four) ** 2).mean())) / scale}
    out["points_ratio"] = out["adaptive_points"] / out["one_point_points"]
    return out
