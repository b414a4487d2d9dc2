"""What the materials change, against live Cycles bakes (issue 25): shading normals from bump and
normal maps for every target kind, what Cycles does where a normal leans below its face, occluders
that let light through (constant alpha, Transparent BSDFs, alpha-textured cards cut out as
geometry), and the albedo API against Cycles' Diffuse Color bake.

The references are Cycles bakes of the same scenes (blend_scenes/cycles_bake.py), each as two
halves of different seeds, so that their noise is known: a comparison is judged by its *excess*,
sqrt(RMSE^2 - noise^2), the part of the distance that the reference's noise does not explain.
Ours is baked with Cycles' own texel footprint (``texel_footprint="CYCLES"``, 4 x 4), as the other
regressions against Cycles are; where a material tilts the normal within a texel, Cycles' texels
average over that footprint and one point per texel does not (see docs/materials.md).  The bakes
are small (32-48 texels a side, 2 x 256 samples): a few seconds each.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import albedo  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.blender.errors import BakeError  # noqa: E402
from addon.outputs import SH_Y00  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake  # noqa: E402
from blend_scenes.generate import leaf_pixels, normal_map_pixels  # noqa: E402
from tests.addon_support import attribute_values, blank, image_pixels, select_only, uniform_world  # noqa: E402

__all__ = ["blank"]

K = 128
SAMPLES = 512            # two halves of 256


def _settings(**kwargs) -> BakeSettings:
    base = dict(outputs=("ao", "irradiance"), quality="CUSTOM", resolution=K, margin=0, threads=2,
                samples_per_axis=4, texel_footprint="CYCLES")
    base.update(kwargs)
    return BakeSettings(**base)


def _cycles(obj: str, kind: str, size: int, samples: int = SAMPLES, **kwargs):
    """(mean of two half bakes (H, W, 4), the mean's noise per texel)."""
    halves = [cycles_bake.bake_image(obj, kind, size=size, samples=samples // 2, seed=seed, **kwargs)[0]
              for seed in (1, 2)]
    mask = halves[0][..., 3] > 0.5
    noise = float(np.sqrt(np.mean((halves[0][..., 0] - halves[1][..., 0])[mask] ** 2)) / 2)
    return (halves[0] + halves[1]) / 2, noise


def _excess(ours: np.ndarray, reference: np.ndarray, noise: float, relative: bool = False) -> float:
    mask = reference[..., 3] > 0.5
    scale = float(reference[..., 0][mask].mean()) if relative else 1.0
    rmse = float(np.sqrt(np.mean((ours[..., 0] - reference[..., 0])[mask] ** 2))) / scale
    return math.sqrt(max(rmse ** 2 - (noise / scale) ** 2, 0.0))


def _ours(obj: str, size: int, **kwargs):
    ob = bpy.data.objects[obj]
    select_only(ob)
    report = engine.bake(bpy.context, _settings(width=size, height=size, **kwargs), targets=[obj])
    out = {}
    for kind in ("ao", "irradiance", "bent_normal", "vector_irradiance_R", "sh1_L00"):
        name = f"{obj}_{kind}"
        if name in bpy.data.images:
            out[kind] = image_pixels(name).copy()
            bpy.data.images.remove(bpy.data.images[name])
    return out, report


def _material_with_normal(obj, normal_socket_source):
    material = bpy.data.materials.new(f"{obj.name}Material")
    obj.data.materials.append(material)
    tree = material.node_tree
    normal_socket_source(tree, tree.nodes["Principled BSDF"])
    return material


def _bump(tree, bsdf, strength=1.0, distance=0.5):
    noise = tree.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 3.0
    bump = tree.nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = strength
    bump.inputs["Distance"].default_value = distance
    tree.links.new(noise.outputs["Fac"], bump.inputs["Height"])
    tree.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])


def _normal_map(tree, bsdf):
    image = bpy.data.images.new("Domes", 256, 256, float_buffer=True, is_data=True)
    image.pixels.foreach_set(normal_map_pixels().astype(np.float32).ravel())
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = image
    node = tree.nodes.new("ShaderNodeNormalMap")
    node.uv_map = "UVMap"
    tree.links.new(texture.outputs["Color"], node.inputs["Color"])
    tree.links.new(node.outputs["Normal"], bsdf.inputs["Normal"])


def _plane_under_a_cube(normal_source, subdivisions: int = 0, turned: bool = False):
    """The issue's scene: a 2 m plane under a 0.5 m cube, white world; the plane's material tilts
    its normal.  ``turned``: the plane tilted 20 degrees and stretched unevenly (its object matrix
    is neither orthogonal nor the identity: object-space normals must become world ones right)."""
    world = uniform_world()
    world.light_settings.distance = 1000.0
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    plane.name = "Plane"
    if subdivisions:
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.subdivide(number_cuts=subdivisions)
        bpy.ops.object.mode_set(mode="OBJECT")
    if turned:
        plane.rotation_euler = (math.radians(20.0), 0.0, math.radians(25.0))
        plane.scale = (1.3, 0.8, 1.0)
    _material_with_normal(plane, normal_source)
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.2, -0.1, 0.55 if turned else 0.25))
    return plane


# --------------------------------------------------------------------------- shading normals

@pytest.mark.parametrize("source", ["bump", "normal map"])
def test_bump_and_normal_maps_match_cycles_where_the_mesh_normal_does_not(blank, source):
    _plane_under_a_cube(_bump if source == "bump" else _normal_map, turned=source == "normal map")
    size = 48
    ao, ao_noise = _cycles("Plane", "AO", size)
    diffuse, diffuse_noise = _cycles("Plane", "DIFFUSE_DIRECT", size)
    ours, report = _ours("Plane", size)
    mesh, _ = _ours("Plane", size, shading_normals="MESH")
    material = (_excess(ours["ao"], ao, ao_noise), _excess(ours["irradiance"], diffuse, diffuse_noise, True))
    meshed = (_excess(mesh["ao"], ao, ao_noise), _excess(mesh["irradiance"], diffuse, diffuse_noise, True))
    print(f"{source}: AO excess ours {material[0]:.4f} (mesh normals {meshed[0]:.4f}, noise {ao_noise:.4f}); "
          f"irradiance {100 * material[1]:.2f} % ({100 * meshed[1]:.2f} %)")
    assert material[0] <= 0.01 and material[1] <= 0.02
    assert meshed[0] >= max(3 * material[0], 0.015) and meshed[1] >= max(3 * material[1], 0.03)
    assert any("shading normals of 'Plane' from its material: 'PlaneMaterial'" in line for line in report.plan.lines())


def test_every_output_takes_the_material_normal(blank):
    """A lone bump-mapped plane under a white world: every direction is visible, so the bent normal
    is the shading normal, n . v = pi (1 + cos t) / 2 and L00 = Y00 (2 pi - 2 t), t the normal's tilt
    (light from below the face is cut off), with n from Cycles' own Normal bake."""
    world = uniform_world()
    world.light_settings.distance = 1000.0
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    plane.name = "Plane"
    _material_with_normal(plane, _bump)
    size = 24
    normals, _ = _cycles("Plane", "NORMAL", size, samples=2)
    n = normals[..., :3].reshape(-1, 3) * 2.0 - 1.0
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    tilt = np.arccos(np.clip(n[:, 2], -1, 1))
    assert tilt.max() > math.radians(25)
    ours, _ = _ours("Plane", size, samples_per_axis=1, texel_footprint="TEXEL",
                    outputs=("ao", "bent_normal", "vector_irradiance", "sh1"))
    bent = ours["bent_normal"][..., :3].reshape(-1, 3)
    np.testing.assert_allclose(bent, n, atol=2e-3)
    np.testing.assert_allclose(ours["ao"][..., 0].ravel(), 1.0, atol=1e-4)
    vector = ours["vector_irradiance_R"][..., :3].reshape(-1, 3)
    np.testing.assert_allclose(np.einsum("qj,qj->q", vector, n) / math.pi, (1 + np.cos(tilt)) / 2, atol=1e-3)
    np.testing.assert_allclose(ours["sh1_L00"][..., 0].ravel(), SH_Y00 * (2 * math.pi - 2 * tilt), atol=2e-3)


def test_vertex_target_takes_the_material_normals(blank):
    """Into colour attributes: a normal map changes Cycles' vertex bake (a Bump node does not: a
    vertex sample has no footprint to take the bump's differences over, so Cycles' own Normal bake
    of the corners is the plain normal, and ours follows it)."""
    plane = _plane_under_a_cube(_normal_map, subdivisions=12)
    plane.data.color_attributes.new("AO", "FLOAT_COLOR", "POINT")
    halves = [cycles_bake.bake_vertex_colors("Plane", "AO", "AO", samples=SAMPLES // 2, seed=seed)[0]
              for seed in (1, 2)]
    reference = (halves[0] + halves[1]) / 2
    noise = float(np.sqrt(np.mean((halves[0] - halves[1])[:, 0] ** 2)) / 2)
    errors = {}
    for mode in ("MATERIAL", "MESH"):
        select_only(plane)
        engine.bake(bpy.context, _settings(outputs=("ao",), target="ATTRIBUTE", attribute_prefix="t_",
                                           shading_normals=mode), targets=["Plane"])
        ours = attribute_values(plane, "t_ao")[:, 0]
        rmse = float(np.sqrt(np.mean((ours - reference[:, 0]) ** 2)))
        errors[mode] = math.sqrt(max(rmse ** 2 - noise ** 2, 0.0))
    print(f"vertices: AO excess {errors}, noise {noise:.4f}")
    assert errors["MATERIAL"] <= 0.01 and errors["MESH"] >= max(3 * errors["MATERIAL"], 0.015)


def test_selected_to_active_takes_the_sources_normals(blank):
    high = _plane_under_a_cube(_bump)
    high.name = "High"
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0, 0, 0.01))
    low = bpy.context.active_object
    low.name = "Low"
    size = 32
    s2a = {"sources": ["High"], "extrusion": 0.05, "max_ray_distance": 0.2}
    ao, noise = _cycles("Low", "AO", size, selected_to_active=s2a)
    errors, plans = {}, {}
    for mode in ("MATERIAL", "MESH"):
        select_only(low, high)
        plans[mode] = engine.bake(bpy.context, _settings(outputs=("ao",), width=size, height=size,
                                                    use_selected_to_active=True, cage_extrusion=0.05,
                                                    max_ray_distance=0.2, shading_normals=mode),
                             targets=["Low"], sources=["High"]).plan.lines()
        errors[mode] = _excess(image_pixels("Low_ao"), ao, noise)
    print(f"selected to active: AO excess {errors}, noise {noise:.4f}")
    assert any("'Low' from its material (from the sources): 'PlaneMaterial'" in line for line in plans["MATERIAL"])
    assert errors["MATERIAL"] <= 0.01 and errors["MESH"] >= max(3 * errors["MATERIAL"], 0.015)


def test_adaptive_refined_texels_get_the_material_normal_and_the_pass_behind_the_face(blank):
    """Adaptive anti-aliasing's extra points go through the surface integration of the one-point
    pass: a refined texel holds what the 4 x 4 *As Cycles* bake (every texel) gives it, material
    normal and pass behind the face included, where integrating its footprint plainly around the
    mesh's normal, or around the material's without that pass, gives something else."""
    from addon import antialiasing, core
    from addon.texels import texel_image

    _plane_under_a_cube(_normal_map)
    select_only(bpy.data.objects["Plane"])
    size = 32
    prepared = engine.prepare(bpy.context, _settings(width=size, height=size, outputs=("ao",)), ["Plane"])
    assert prepared.adaptive is not None
    prepared.parts()  # the one-pass view: every tile's points, texture_set.samples, the refiners
    first = prepared.compute_points(points=np.arange(prepared.shade_points))  # one point per texel
    with prepared.core_scene() as scene, prepared.sessions(scene) as sessions:
        refinement = antialiasing.refine(prepared.adaptive, first, prepared.surface_integrator(sessions),
                                         clear_lifts=antialiasing.lift_clearer(scene, 2))
    (part,) = refinement.footprints.sets
    candidates = np.flatnonzero(refinement.refined)
    assert len(candidates) > 0
    pixels = prepared.works[0].texture_sets[0].samples.pixel[part.texels[candidates]]
    works, merged = antialiasing.combine(prepared.works, first, refinement)

    every = engine.prepare(bpy.context, _settings(width=size, height=size, outputs=("ao",),
                                                  antialiasing="EVERY_TEXEL"), ["Plane"])
    every.parts()
    every_works, every_values = every.works, every.compute_points()

    def image(texture_set, values):
        found, _ = texel_image(np.asarray(values)[texture_set.start:texture_set.stop], texture_set.samples)
        return found.reshape(size * size, -1)[pixels, 0]

    ours = image(works[0].texture_sets[0], merged["ao"])
    reference = image(every_works[0].texture_sets[0], every_values["ao"])

    # The refined texels' footprints integrated plainly (one pass from where the points lie).
    rows = np.flatnonzero(refinement.refined[refinement.footprints.owner()])
    points = refinement.footprints.points.subset(rows)
    owner = refinement.footprints.owner()[rows]
    weight = part.samples.weight[rows]
    arguments = prepared.integrate_arguments()

    def plain(normals):
        with core.Scene(prepared.vertices, prepared.triangles) as scene:
            values = np.asarray(scene.integrate(points.position, normals, **arguments)["ao"])
        count = len(refinement.refined)
        return np.bincount(owner, weight * values, count)[candidates] / np.bincount(owner, weight, count)[candidates]

    assert points.mesh_normal is not None and points.tilted.any()
    mesh_normals, one_pass = plain(points.mesh_normal), plain(points.normal)
    differences = [float(np.abs(v - reference).max()) for v in (ours, mesh_normals, one_pass)]
    print(f"{len(candidates)} refined texels: largest difference to the 4 x 4 bake {differences[0]:.2g}; "
          f"plainly around the mesh's normals {differences[1]:.3f}, around the material's in one pass "
          f"{differences[2]:.3f}")
    np.testing.assert_allclose(ours, reference, atol=2e-6)
    assert differences[1] > 0.02 and differences[2] > 0.02


@pytest.mark.parametrize("offset", [0.0, 0.1])
@pytest.mark.parametrize("ground", [False, True])
def test_a_normal_leaning_below_its_face_bakes_as_in_cycles(blank, offset, ground):
    """A quad with custom normals tilted 45 degrees (Shadow Terminator > Geometry Offset 0 or 0.1),
    alone or 0.1 above a ground: Cycles' AO sees through the quad (1.0 alone) where the offset does
    not lift its rays, its Diffuse bake stops at the quad ((1 + cos 45) / 2 either way)."""
    world = uniform_world()
    world.light_settings.distance = 1000.0
    bpy.ops.mesh.primitive_plane_add(size=1.0)
    quad = bpy.context.active_object
    quad.name = "Quad"
    for polygon in quad.data.polygons:
        polygon.use_smooth = True
    quad.data.normals_split_custom_set([(math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))] * len(quad.data.loops))
    quad.shadow_terminator_geometry_offset = offset
    if ground:
        bpy.ops.mesh.primitive_plane_add(size=20.0, location=(0, 0, -0.1))
    size = 8
    ao, ao_noise = _cycles("Quad", "AO", size, samples=256)
    diffuse, diffuse_noise = _cycles("Quad", "DIFFUSE_DIRECT", size, samples=256)
    ours, _ = _ours("Quad", size, samples_per_axis=1, texel_footprint="TEXEL")
    assert _excess(ours["ao"], ao, ao_noise) <= 0.005
    assert _excess(ours["irradiance"], diffuse, diffuse_noise, True) <= 0.005
    np.testing.assert_allclose(ours["irradiance"][..., 0], (1 + math.cos(math.pi / 4)) / 2, atol=2e-3)
    if not ground:
        np.testing.assert_allclose(ours["ao"][..., 0], 1.0, atol=1e-4)


# --------------------------------------------------------------------------- transparency

def _quad_over_ground(z: float, name: str, surface):
    bpy.ops.mesh.primitive_plane_add(size=1.5, location=(0, 0, z))
    quad = bpy.context.active_object
    quad.name = name
    material = bpy.data.materials.new(f"{name}Material")
    quad.data.materials.append(material)
    tree = material.node_tree
    surface(tree, tree.nodes["Principled BSDF"], tree.nodes["Material Output"])
    return quad


def _alpha(value):
    def surface(tree, bsdf, out):
        bsdf.inputs["Alpha"].default_value = value
    return surface


def _transparent_bsdf(tree, bsdf, out):
    tree.links.new(tree.nodes.new("ShaderNodeBsdfTransparent").outputs[0], out.inputs["Surface"])


def _mix_with_transparent(factor):
    def surface(tree, bsdf, out):
        mix = tree.nodes.new("ShaderNodeMixShader")
        mix.inputs["Fac"].default_value = factor
        tree.links.new(bsdf.outputs[0], mix.inputs[1])
        tree.links.new(tree.nodes.new("ShaderNodeBsdfTransparent").outputs[0], mix.inputs[2])
        tree.links.new(mix.outputs[0], out.inputs["Surface"])
    return surface


TRANSPARENT = {
    "alpha 0": [_alpha(0.0)],
    "alpha 0.4": [_alpha(0.4)],
    "Transparent BSDF": [_transparent_bsdf],
    "Mix Shader 0.3 with a Transparent BSDF": [_mix_with_transparent(0.3)],
    "alpha 0.5 over alpha 0.25": [_alpha(0.5), _alpha(0.25)],
}


@pytest.mark.parametrize("case", list(TRANSPARENT))
def test_transparent_occluders_attenuate_as_cycles_shadows(blank, case):
    world = uniform_world()
    world.light_settings.distance = 1000.0
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.context.active_object.name = "Ground"
    for k, surface in enumerate(TRANSPARENT[case]):
        _quad_over_ground(0.3 + 0.3 * k, f"Quad{k}", surface)
    size = 16
    ao, ao_noise = _cycles("Ground", "AO", size)
    diffuse, diffuse_noise = _cycles("Ground", "DIFFUSE_DIRECT", size)
    ours, report = _ours("Ground", size, samples_per_axis=1, texel_footprint="TEXEL")
    opaque, _ = _ours("Ground", size, samples_per_axis=1, texel_footprint="TEXEL", transparency="OPAQUE")
    assert _excess(ours["ao"], ao, ao_noise) <= 0.004
    assert _excess(ours["irradiance"], diffuse, diffuse_noise, True) <= 0.006
    assert _excess(opaque["ao"], ao, ao_noise) > 0.1
    assert any(line.startswith("Materials: transparent 'Quad0Material'") for line in report.plan.lines())


def test_transparency_a_bake_cannot_weigh_is_refused_with_the_material_named(blank):
    uniform_world()
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    ground = bpy.context.active_object
    ground.name = "Ground"
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0, 0, 0.5))
    cube = bpy.context.active_object
    material = bpy.data.materials.new("HalfGlass")
    material.node_tree.nodes["Principled BSDF"].inputs["Alpha"].default_value = 0.5
    cube.data.materials.append(material)
    select_only(ground)
    settings = _settings(outputs=("ao",), width=8, height=8, samples_per_axis=1, texel_footprint="TEXEL")
    with pytest.raises(BakeError, match="'HalfGlass' on 'Cube'.*not planar.*NotImplementedError"):
        engine.bake(bpy.context, settings, targets=["Ground"])
    assert engine.bake(bpy.context, settings.replace(transparency="OPAQUE"), targets=["Ground"]).shade_points == 64
    # Coloured transparency: named in the plan as a problem.
    tree = material.node_tree
    transparent = tree.nodes.new("ShaderNodeBsdfTransparent")
    transparent.inputs["Color"].default_value = (1.0, 0.5, 0.2, 1.0)
    tree.links.new(transparent.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    plan = engine.plan(bpy.context, settings, targets=["Ground"])
    assert any("'HalfGlass'" in p and "coloured" in p and "NotImplementedError" in p for p in plan.problems)


def _leaf_material():
    material = bpy.data.materials.new("Leaf")
    tree = material.node_tree
    bsdf = tree.nodes["Principled BSDF"]
    image = bpy.data.images.new("LeafImage", 256, 256, alpha=True, float_buffer=True)
    image.pixels.foreach_set(leaf_pixels().astype(np.float32).ravel())
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = image
    tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
    tree.links.new(texture.outputs["Alpha"], bsdf.inputs["Alpha"])
    return material


def test_alpha_textured_cards_are_cut_out_and_match_cycles(blank):
    world = uniform_world()
    world.light_settings.distance = 1000.0
    bpy.context.scene.cycles.transparent_max_bounces = 64
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.context.active_object.name = "Ground"
    leaf = _leaf_material()
    for k, (x, y, z, tilt) in enumerate([(-0.3, -0.2, 0.35, 20), (0.35, 0.1, 0.5, -35), (0.0, 0.45, 0.25, 60),
                                         (-0.1, 0.0, 0.8, 0)]):
        bpy.ops.mesh.primitive_plane_add(size=0.8, location=(x, y, z), rotation=(math.radians(tilt), 0, k))
        bpy.context.active_object.data.materials.append(leaf)
    size = 32
    ao, noise = _cycles("Ground", "AO", size)
    ours, report = _ours("Ground", size, outputs=("ao",))
    opaque, _ = _ours("Ground", size, outputs=("ao",), transparency="OPAQUE")
    excess, opaque_excess = _excess(ours["ao"], ao, noise), _excess(opaque["ao"], ao, noise)
    print(f"foliage: AO excess {excess:.4f} (cards opaque {opaque_excess:.4f}), noise {noise:.4f}")
    assert excess <= 0.01 and opaque_excess > 0.05
    line = next(line for line in report.plan.lines() if "transparent 'Leaf'" in line)
    assert "cut to its alpha = 0.5 contour" in line and "8 triangles cut into" in line


def test_transparent_occluders_leave_out_unusable_triangles_as_opaque_ones(blank):
    """A card whose mesh also holds a triangle with a NaN corner (before its leaf faces, so the
    occluder soup's rows are not the mesh's loop triangles) and an opaque quad: the NaN triangle is
    left out and said (addon/mesh_checks.py), the leaf faces are still found by their material
    slot and cut, and the ground's AO matches Cycles' (which skips triangles with NaN corners)."""
    world = uniform_world()
    world.light_settings.distance = 1000.0
    bpy.context.scene.cycles.transparent_max_bounces = 64
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.context.active_object.name = "Ground"
    nan = float("nan")
    vertices = [(nan, 0.0, 0.6), (0.5, 0.5, 0.6), (0.6, 0.6, 0.6),                          # NaN triangle
                (-0.5, -0.4, 0.4), (0.3, -0.4, 0.4), (0.3, 0.4, 0.4), (-0.5, 0.4, 0.4),    # leaf card
                (0.45, -0.6, 0.3), (0.8, -0.6, 0.3), (0.8, -0.25, 0.3), (0.45, -0.25, 0.3)]  # opaque quad
    faces = [(0, 1, 2), (3, 4, 5, 6), (7, 8, 9, 10)]
    mesh = bpy.data.meshes.new("Card")
    mesh.from_pydata(vertices, [], faces)
    uv = mesh.uv_layers.new(name="UVMap")
    corners = [(0.5, 0.5)] * 3 + [(0, 0), (1, 0), (1, 1), (0, 1)] + [(0.5, 0.5)] * 4
    uv.data.foreach_set("uv", np.array(corners, np.float32).ravel())
    mesh.materials.append(bpy.data.materials.new("Opaque"))
    mesh.materials.append(_leaf_material())
    mesh.polygons.foreach_set("material_index", np.array([0, 1, 0], np.int32))
    card = bpy.data.objects.new("Card", mesh)
    bpy.context.scene.collection.objects.link(card)
    size = 32
    ao, noise = _cycles("Ground", "AO", size)
    ours, report = _ours("Ground", size, outputs=("ao",))
    excess = _excess(ours["ao"], ao, noise)
    print(f"card with a NaN triangle: AO excess {excess:.4f}, noise {noise:.4f}")
    assert excess <= 0.01
    lines = report.plan.lines()
    assert any(line.startswith("Left out: 'Card': 1 of 5 triangles") and "NaN" in line for line in lines)
    assert any("transparent 'Leaf'" in line and "2 triangles cut into" in line for line in lines)


# --------------------------------------------------------------------------- albedo

def _albedo_plane(metallic: float):
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    rng = np.random.default_rng(25)
    pixels = np.ones((16, 16, 4), np.float32)
    pixels[..., :3] = rng.random((16, 16, 3))
    image = bpy.data.images.new("Colours", 16, 16, float_buffer=True)
    image.pixels.foreach_set(pixels.ravel())
    material = bpy.data.materials.new("Painted")
    tree = material.node_tree
    bsdf = tree.nodes["Principled BSDF"]
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = image
    texture.interpolation = "Closest"
    tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Metallic"].default_value = metallic
    plane.data.materials.append(material)
    return plane, pixels


def test_albedo_matches_cycles_diffuse_color_bake(blank):
    uniform_world(strength=0.5)     # the albedo does not depend on the light
    plane, pixels = _albedo_plane(0.3)
    ours = albedo.texel_albedo(plane, 32, 32)
    reference, _, _ = cycles_bake.bake_image(plane.name, "DIFFUSE_COLOR", size=32, samples=1)
    assert ours.mask.all()
    rmse = np.sqrt(np.mean((ours.rgb - reference[..., :3]) ** 2)) / reference[..., :3].mean()
    assert rmse <= 0.01
    # Base colour x (1 - metallic) x the specular layer's share, the same for every texel and channel.
    texel = pixels.repeat(2, axis=0).repeat(2, axis=1)[..., :3]
    ratio = ours.rgb / (texel * 0.7)
    assert 0.9 < ratio.mean() < 1.0 and ratio.std() < 1e-4
    corners = albedo.corner_albedo(plane)
    plane.data.color_attributes.new("Albedo", "FLOAT_COLOR", "CORNER")
    values, _, _, _ = cycles_bake.bake_vertex_colors(plane.name, "DIFFUSE_COLOR", "Albedo", samples=1)
    np.testing.assert_allclose(corners.rgb, values[:, :3], atol=1e-4)
    assert corners.per_vertex().shape == (4, 3)


def test_albedo_of_a_diffuse_bsdf_is_its_colour(blank):
    uniform_world(colour=(0.3, 0.6, 0.9))
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    material = bpy.data.materials.new("Flat")
    tree = material.node_tree
    diffuse = tree.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (0.2, 0.5, 0.7, 1.0)
    tree.links.new(diffuse.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    plane.data.materials.append(material)
    ours = albedo.texel_albedo(plane, 8, 8)
    np.testing.assert_allclose(ours.rgb.reshape(-1, 3), np.tile([0.2, 0.5, 0.7], (64, 1)), atol=1e-5)
    np.testing.assert_allclose(ours.at([[0.3, 0.3]]), [[0.2, 0.5, 0.7]], atol=1e-5)
    assert not bpy.data.images and [m.name for m in bpy.data.materials] == ["Flat"]
