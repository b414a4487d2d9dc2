"""What Cycles' bakes mean, checked on tiny scenes: the facts blend_scenes/cycles_bake.py documents.

Every comparison in this project is against these bakes, so the conventions are tested rather
than assumed. Each scene is built in memory; each bake is at most 16 x 16 texels.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blend_scenes import cycles_bake  # noqa: E402


@pytest.fixture(autouse=True)
def empty_file():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _world(color=(1.0, 1.0, 1.0)):
    world = bpy.data.worlds.new("World")
    cycles_bake._ensure_nodes(world)
    bg = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    bg.inputs["Color"].default_value = (*color, 1.0)
    bpy.context.scene.world = world


def _plane(name, size=2.0, location=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0)):
    bpy.ops.mesh.primitive_plane_add(size=size, location=location, rotation=rotation)
    obj = bpy.context.active_object
    obj.name = name
    return obj


def _tilted_normals(obj, degrees):
    """Custom normals leaning towards +x by `degrees` on every corner."""
    t = math.radians(degrees)
    obj.data.shade_smooth()
    obj.data.normals_split_custom_set([(math.sin(t), 0.0, math.cos(t))] * len(obj.data.loops))


def _bake(name, bake_type, size=8, samples=16, **kwargs):
    pixels, _, _ = cycles_bake.bake_image(name, bake_type, size=size, samples=samples, **kwargs)
    return pixels


def test_values_are_linear_and_independent_of_the_material():
    colour = (0.25, 0.5, 0.75)
    _world(colour)
    plane = _plane("Plane")
    mat = bpy.data.materials.new("Dark")
    cycles_bake._ensure_nodes(mat)
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (0.2, 0.1, 0.05, 1.0)
    plane.data.materials.append(mat)
    diffuse = _bake("Plane", "DIFFUSE_DIRECT", samples=4)
    assert np.abs(diffuse[..., :3] - np.array(colour)).max() < 1e-6
    assert np.all(_bake("Plane", "AO", samples=4)[..., :3] == 1.0)
    assert len(mat.node_tree.nodes) == 2, "bake_image must remove its image node"


def test_texel_centres_and_row_order():
    _world()
    _plane("Plane")  # UVs [0, 1]^2 -> x, y in [-1, 1]
    size = 16
    pos = _bake("Plane", "POSITION", size=size, samples=1)
    centres = -1.0 + 2.0 * (np.arange(size) + 0.5) / size
    texel = 2.0 / size
    assert np.abs(pos[..., 0] - centres[None, :]).max() < 0.01 * texel  # column i -> x
    assert np.abs(pos[..., 1] - centres[:, None]).max() < 0.01 * texel  # row j (0 = bottom) -> y


def test_position_pass_sums_instead_of_averaging():
    _world()
    _plane("Plane")
    one = _bake("Plane", "POSITION", samples=1)
    four = _bake("Plane", "POSITION", samples=4)
    # Jittered samples average to the centre, but the pass is not divided by the count.
    assert np.abs(four[..., 0] / 4.0 - one[..., 0]).max() < 0.05


def test_samples_are_box_filtered_over_the_texel():
    _world()
    plane = _plane("Plane")
    mat = bpy.data.materials.new("Step")
    cycles_bake._ensure_nodes(mat)
    nt = mat.node_tree
    out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")
    geo, sep = nt.nodes.new("ShaderNodeNewGeometry"), nt.nodes.new("ShaderNodeSeparateXYZ")
    step, emit = nt.nodes.new("ShaderNodeMath"), nt.nodes.new("ShaderNodeEmission")
    step.operation = "GREATER_THAN"
    step.inputs[1].default_value = 0.125  # x of texel 4's centre at 8 texels over [-1, 1]
    nt.links.new(geo.outputs["Position"], sep.inputs[0])
    nt.links.new(sep.outputs["X"], step.inputs[0])
    nt.links.new(step.outputs[0], emit.inputs["Strength"])
    nt.links.new(emit.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    point = _bake("Plane", "EMIT", samples=1)[..., 0]
    assert np.all(point[:, :4] == 0.0) and np.all(point[:, 4:] == 1.0)  # 1 spp: the centre
    box = _bake("Plane", "EMIT", samples=256)[..., 0]
    assert np.all(box[:, :4] == 0.0) and np.all(box[:, 5:] == 1.0)
    # Half of texel column 4 is lit. Row 4 is the exception: the plane's diagonal (y = x)
    # runs through that texel's centre, and samples that leave the triangle owning the centre
    # are mirrored back into it, so only that triangle's half of the texel is averaged
    # (lit fraction 1/4 or 3/4, depending on which triangle owns it).
    rows = np.arange(8) != 4
    assert np.all(np.abs(box[rows, 4] - 0.5) < 0.06), box[:, 4]
    assert min(abs(box[4, 4] - 0.25), abs(box[4, 4] - 0.75)) < 0.06, box[4, 4]


def test_the_jitter_box_is_half_a_texel_wide():
    # Samples jitter by +-1/4 texel around the sample point (bake.cc halves the UV differentials
    # it hands to Cycles), not over the whole texel: with a step 0.1 texel past the point a texel
    # bakes (0.25 - 0.1) / 0.5 = 0.3, not 0.4; 0.3 texel past it, 0, not 0.2.
    _world()
    plane = _plane("Plane")  # v = (y + 1) / 2; row 3's sample point is at v = 3.502 / 8
    mat = bpy.data.materials.new("Steps")
    cycles_bake._ensure_nodes(mat)
    nt = mat.node_tree
    out = next(n for n in nt.nodes if n.type == "OUTPUT_MATERIAL")
    geo, sep = nt.nodes.new("ShaderNodeNewGeometry"), nt.nodes.new("ShaderNodeSeparateXYZ")
    emit = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(geo.outputs["Position"], sep.inputs[0])
    steps = []
    for offset in (0.1, 0.3):
        step = nt.nodes.new("ShaderNodeMath")
        step.operation = "GREATER_THAN"
        step.inputs[1].default_value = 2.0 * (3.502 + offset) / 8 - 1.0
        nt.links.new(sep.outputs["Y"], step.inputs[0])
        steps.append(step)
    # Columns 0-3 see the first step, columns 4-7 the second.
    pick = nt.nodes.new("ShaderNodeMix")
    right = nt.nodes.new("ShaderNodeMath")
    right.operation = "GREATER_THAN"
    right.inputs[1].default_value = 0.0
    nt.links.new(sep.outputs["X"], right.inputs[0])
    nt.links.new(right.outputs[0], pick.inputs["Factor"])
    nt.links.new(steps[0].outputs[0], pick.inputs["A"])
    nt.links.new(steps[1].outputs[0], pick.inputs["B"])
    nt.links.new(pick.outputs["Result"], emit.inputs["Strength"])
    nt.links.new(emit.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(mat)
    box = _bake("Plane", "EMIT", samples=256)[..., 0]
    assert np.all(box[:3] == 0.0) and np.all(box[4:] == 1.0), box
    # (Texel (3, 3) is left out: the plane's diagonal runs through it, see the test above.)
    assert np.all(np.abs(box[3, :3] - 0.3) < 0.03), box[3]
    assert np.all(box[3, 4:] == 0.0), box[3]


def _shrink_uvs(obj, factor=0.5):
    uv = obj.data.uv_layers["UVMap"].data
    co = np.empty(len(uv) * 2, dtype=np.float32)
    uv.foreach_get("uv", co)
    uv.foreach_set("uv", (co - 0.5) * factor + 0.5)


def test_coverage_mask_margin_and_the_use_clear_default():
    _world()
    plane = _plane("Plane")
    _shrink_uvs(plane)  # island [0.25, 0.75]^2: texel centres 2..5 of 8 are inside
    inside = np.zeros((8, 8), dtype=bool)
    inside[2:6, 2:6] = True
    baked = _bake("Plane", "AO", samples=4, margin=0)
    assert np.array_equal(baked[..., 3] == 1.0, inside) and np.all(baked[~inside] == 0.0)
    filled = _bake("Plane", "AO", samples=4, margin=2)
    grown = filled[..., 3] == 1.0
    assert grown.sum() > inside.sum() and np.all(filled[grown, 0] == 1.0)
    # Without use_clear=False the operator inherits scene.render.bake.use_clear (True), which
    # clears the image to opaque black: alpha no longer marks coverage.
    assert bpy.context.scene.render.bake.use_clear
    image = bpy.data.images.new("Probe", 8, 8, alpha=True, float_buffer=True, is_data=True)
    image.generated_color = (0.0, 0.0, 0.0, 0.0)
    mat = bpy.data.materials.new("M")
    cycles_bake._ensure_nodes(mat)
    node = mat.node_tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    mat.node_tree.nodes.active = node
    plane.data.materials.append(mat)
    cycles_bake._select_only(plane)
    bpy.ops.object.bake(type="AO", width=8, height=8, margin=0, target="IMAGE_TEXTURES")
    pixels = np.empty(8 * 8 * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    pixels = pixels.reshape(8, 8, 4)
    assert np.all(pixels[..., 3] == 1.0) and np.all(pixels[~inside, :3] == 0.0)


def test_ao_uses_the_shading_normal_and_diffuse_drops_light_from_below():
    _world()
    quad = _plane("Quad", size=0.2)
    _tilted_normals(quad, 45.0)
    lobe_above_surface = (1.0 + math.cos(math.radians(45.0))) / 2.0  # 0.854
    ao = _bake("Quad", "AO", size=4, samples=256)[..., 0]
    diffuse = _bake("Quad", "DIFFUSE_DIRECT", size=4, samples=256)[..., 0]
    assert np.all(ao == 1.0), "rays below the geometric surface escape, so they count as open"
    assert abs(diffuse.mean() - lobe_above_surface) < 0.02
    _plane("Floor", size=50.0, location=(0.0, 0.0, -0.1))
    ao_over_floor = _bake("Quad", "AO", size=4, samples=256)[..., 0]
    assert abs(ao_over_floor.mean() - lobe_above_surface) < 0.02  # the lower part hits the floor
    # A wall on the side the normal leans to blocks (1 + sin 45)/2 of the shading lobe.
    bpy.data.objects.remove(bpy.data.objects["Floor"])
    _plane("Wall", size=50.0, location=(0.3, 0.0, 0.0), rotation=(0.0, math.pi / 2, 0.0))
    walled = _bake("Quad", "AO", size=4, samples=256)[..., 0]
    assert abs(walled.mean() - (1.0 - math.sin(math.radians(45.0))) / 2.0) < 0.02


def _square_view_factor(side, height):
    """View factor from a point to a parallel square of the given side centred above it."""
    a = (side / 2.0) / height
    corner = (a / math.sqrt(1 + a * a) * math.atan(a / math.sqrt(1 + a * a))) / math.pi
    return 4.0 * corner


def test_ao_distance_is_a_ray_length_and_diffuse_ignores_it():
    _world()
    _plane("Quad", size=0.02)
    _plane("Occluder", size=0.5, location=(0.0, 0.0, 0.5))
    results = {}
    for distance in (0.4, 0.55, 1.0e4):
        ao = _bake("Quad", "AO", size=4, samples=256, ao_distance=distance)[..., 0].mean()
        diffuse = _bake("Quad", "DIFFUSE_DIRECT", size=4, samples=256, ao_distance=distance)
        results[distance] = (ao, diffuse[..., 0].mean())
    assert results[0.4][0] == 1.0  # nothing within 0.4
    closed = 1.0 - _square_view_factor(0.5, 0.5)  # 0.7605
    assert abs(results[1.0e4][0] - closed) < 0.02
    assert results[0.55][0] > results[1.0e4][0] + 0.02  # the outer part is farther than 0.55
    for distance in results:
        assert abs(results[distance][1] - closed) < 0.02


def test_point_domain_vertex_bake_is_the_mean_of_the_corners():
    _world()
    _plane("Floor", size=200.0)
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 1.0))
    cube = bpy.context.active_object
    cube.name = "Cube"
    colors = cube.data.color_attributes
    colors.new("P", "FLOAT_COLOR", "POINT")
    colors.new("C", "FLOAT_COLOR", "CORNER")
    corners, _, _, domain_c = cycles_bake.bake_vertex_colors("Cube", "AO", "C", samples=512)
    points, _, _, domain_p = cycles_bake.bake_vertex_colors("Cube", "AO", "P", samples=512)
    assert (domain_c, domain_p) == ("CORNER", "POINT")
    assert corners.shape == (24, 4) and points.shape == (8, 4)
    vertex_of_corner = np.array([loop.vertex_index for loop in cube.data.loops])
    mean = np.array([corners[vertex_of_corner == v, 0].mean() for v in range(8)])
    assert np.abs(points[:, 0] - mean).max() < 0.02
    # Bottom corners: the face looking down sees the floor only (0), the sides half the sky.
    z = np.array([v.co.z for v in cube.data.vertices])
    assert np.all(np.abs(points[z < 0, 0] - 1.0 / 3.0) < 0.03)
    assert np.all(np.abs(points[z > 0, 0] - 2.0 / 3.0) < 0.03)


# --------------------------------------------------------------------------- lamps
# Each case bakes a tiny receiver (4 x 4 texels, 1 cm to 5 cm) under one lamp, black world, and
# compares the mean E/pi with what the add-on's lamp model (addon/lights.py, read from the scene
# by addon/blender/lights.py) gives the core at the receiver's centre. Lamps with no extent are
# noise-free in Cycles; the others are averaged over 1024 samples (about 0.3 % noise).

def _lamp(kind, location=(0.0, 0.0, 2.0), rotation=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0), **props):
    data = bpy.data.lights.new(kind.title(), kind)
    for name, value in props.items():
        setattr(data, name, value)
    obj = bpy.data.objects.new(kind.title(), data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location, obj.rotation_euler, obj.scale = location, rotation, scale
    return obj


def _ours(receiver="Receiver"):
    """Our E/pi at the receiver's centre, through the add-on's own lamp and occluder export."""
    from addon.blender import export
    from addon.blender import lights as scene_lights
    from addon.core import Scene

    depsgraph = bpy.context.evaluated_depsgraph_get()
    occluders = export.collect_occluders(depsgraph)
    lamps = scene_lights.collect(depsgraph, [bpy.data.objects[receiver]])
    ob = bpy.data.objects[receiver]
    centre = np.array(ob.matrix_world.translation)
    normal = np.array(ob.matrix_world.to_3x3() @ ob.data.polygons[0].normal)
    with Scene(occluders.vertices, occluders.triangles) as scene:
        result = scene.integrate(centre[None], normal[None], outputs=("irradiance",), resolution=128,
                                 environment=(0.0, 0.0, 0.0), lights=lamps.lights)
    return result["irradiance"][0], lamps


def _cycles(receiver="Receiver", samples=1024):
    return _bake(receiver, "DIFFUSE_DIRECT", size=4, samples=samples)[..., :3].reshape(-1, 3).mean(axis=0)


def _receiver(location=(0.0, 0.0, 0.0), size=0.05, rotation=(0.0, 0.0, 0.0)):
    _world((0.0, 0.0, 0.0))
    return _plane("Receiver", size=size, location=location, rotation=rotation)


def _check(rel, samples=1024, receiver="Receiver"):
    ours, _ = _ours(receiver)
    cycles = _cycles(receiver, samples)
    np.testing.assert_allclose(ours, cycles, rtol=rel, atol=1e-4 * max(1.0, float(cycles.max())))
    return ours, cycles


@pytest.mark.parametrize("angle, tilt, normalize", [(0, 0, True), (30, 0, True), (60, 70, True), (30, 20, False)])
def test_sun_strength_angle_and_normalize(angle, tilt, normalize):
    _receiver(size=0.02)
    sun = _lamp("SUN", rotation=(math.radians(tilt), 0.0, 0.0), energy=3.0, angle=math.radians(angle))
    sun.data.normalize = normalize
    ours, _ = _check(1e-4 if angle == 0 else 0.01)
    if angle == 0 or (tilt == 0 and normalize):
        assert ours[0] == pytest.approx(3.0 / math.pi * math.cos(math.radians(tilt)), rel=1e-9)


@pytest.mark.parametrize("radius, soft, normalize", [(0.0, True, True), (0.5, True, True), (0.5, False, True),
                                                     (1.5, True, True), (0.5, True, False), (3.0, False, True)],
                         ids=["point", "disk", "sphere", "wide-disk", "not-normalized", "inside-sphere"])
def test_point_radius_soft_falloff_and_normalize(radius, soft, normalize):
    _receiver(size=0.02)
    lamp = _lamp("POINT", energy=100.0, shadow_soft_size=radius, use_soft_falloff=soft)
    lamp.data.normalize = normalize
    ours, _ = _check(1e-4 if radius == 0 else 0.01)
    if radius == 0 or not soft and radius < 2:
        assert ours[0] == pytest.approx(100.0 / (4 * math.pi ** 2 * 4.0), rel=1e-6)


@pytest.mark.parametrize("x, blend, scale", [(0.3, 0.4, 1.0), (0.85, 0.4, 1.0), (0.95, 0.4, 1.0),
                                            (1.3, 0.0, 1.0), (1.2, 0.0, 2.0)],
                         ids=["inside", "blend", "edge", "outside", "scaled"])
def test_spot_cone_blend_and_scale(x, blend, scale):
    """A 70 degree spot 1 m up: its edge is at x = tan 35 = 0.70 (1.40 when stretched x 2 along x)."""
    _receiver(location=(x, 0.0, 0.0), size=0.01)
    _lamp("SPOT", location=(0.0, 0.0, 1.0), scale=(scale, 1.0, 1.0), energy=100.0, spot_size=math.radians(70),
          spot_blend=blend, shadow_soft_size=0.0, use_square=True)  # Cycles ignores Square
    ours, cycles = _check(2e-3, samples=16)
    if x == 1.3:
        assert ours[0] == 0.0 == cycles[0]
    if scale != 1.0:
        assert ours[0] > 0.0


@pytest.mark.parametrize("shape, size_y, spread, normalize, scale", [
    ("SQUARE", 1.0, 180, True, 1.0), ("RECTANGLE", 0.5, 180, True, 1.0), ("DISK", 1.0, 180, True, 1.0),
    ("ELLIPSE", 0.5, 180, True, 1.0), ("SQUARE", 1.0, 180, False, 2.0), ("SQUARE", 1.0, 90, True, 1.0),
    ("SQUARE", 1.0, 30, True, 1.0), ("DISK", 1.0, 60, True, 1.0), ("SQUARE", 1.0, 0, True, 1.0)],
    ids=["square", "rectangle", "disk", "ellipse", "scaled-not-normalized", "spread-90", "spread-30",
         "disk-spread-60", "collimated"])
def test_area_shape_size_spread_and_normalize(shape, size_y, spread, normalize, scale):
    _receiver(location=(0.1, 0.05, 0.0), size=0.02)
    lamp = _lamp("AREA", scale=(scale, 1.0, 1.0), energy=100.0, shape=shape, size=1.0, size_y=size_y,
                 spread=math.radians(spread))
    lamp.data.normalize = normalize
    _check(1e-4 if spread == 0 else 0.01)


def test_area_lamp_emits_on_one_side_only():
    _receiver(size=0.02)
    _lamp("AREA", rotation=(math.pi, 0.0, 0.0), energy=100.0, size=1.0)
    ours, lamps = _ours()
    assert ours[0] == 0.0 and _cycles(samples=16)[0] == 0.0
    assert "faces away from every target" in "\n".join(lamps.lines)


def test_lamp_colour_exposure_temperature_nodes_and_visibility():
    _receiver(size=0.02)
    lamp = _lamp("POINT", energy=100.0, color=(0.5, 1.0, 1.0), exposure=-1.0)
    lamp.data.use_temperature, lamp.data.temperature = True, 3000.0
    lamp.data.use_nodes = True
    emission = next(n for n in lamp.data.node_tree.nodes if n.type == "EMISSION")
    emission.inputs["Strength"].default_value = 2.0
    emission.inputs["Color"].default_value = (1.0, 0.5, 0.5, 1.0)
    ours, cycles = _check(1e-4, samples=16)
    # colour x 2^exposure x the node's colour x strength x the blackbody colour of 3000 K
    expected = 100.0 / (4 * math.pi ** 2 * 4.0) * np.array([0.5, 1.0, 1.0]) * 0.5 * np.array([1.0, 0.5, 0.5]) * 2.0 \
        * np.array(lamp.data.temperature_color[:3])
    np.testing.assert_allclose(ours, expected, rtol=1e-6)
    lamp.visible_diffuse = False
    ours, lamps = _ours()
    assert np.all(ours == 0.0) and np.all(_cycles(samples=16) == 0.0)
    assert "not visible to diffuse rays" in "\n".join(lamps.lines)


def test_lamp_with_shadow_off_ignores_occluders():
    _receiver(size=0.02)
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.0, 0.0, 1.0))
    lamp = _lamp("SUN", energy=3.0)
    assert _ours()[0][0] == 0.0 and _cycles(samples=16)[0] == 0.0
    lamp.data.use_shadow = False
    _check(1e-4, samples=16)


def test_emission_is_two_sided_radiance():
    for facing_receiver in (True, False):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        _receiver(size=0.02)
        turn = (math.pi if facing_receiver else 0.0, 0.0, 0.0)
        panel = _plane("Panel", size=1.0, location=(0.0, 0.0, 2.0), rotation=turn)
        material = bpy.data.materials.new("Glow")
        cycles_bake._ensure_nodes(material)
        tree = material.node_tree
        tree.nodes.clear()
        emission = tree.nodes.new("ShaderNodeEmission")
        emission.inputs["Strength"].default_value = 5.0
        emission.inputs["Color"].default_value = (1.0, 0.8, 0.6, 1.0)
        output = tree.nodes.new("ShaderNodeOutputMaterial")
        tree.links.new(emission.outputs[0], output.inputs["Surface"])
        panel.data.materials.append(material)
        ours, _ = _check(0.01)
        # Lambert: radiance x the projected solid angle of a 1 m square 2 m above, over pi.
        assert ours[0] == pytest.approx(5.0 * 0.2308367977301706 / math.pi, rel=1e-6)


def _glossy_plane(roughness):
    from blend_scenes import glossy_references

    plane = _plane("Plane", size=0.2)
    plane.data.materials.append(glossy_references.glossy_material(roughness))
    return plane


@pytest.mark.parametrize("elevation", [90.0, 65.0, 40.0])
def test_glossy_bake_looks_along_the_shading_normal(elevation):
    # A white GGX Glossy BSDF under a sun of no angle (each sample is exact, no noise): the Glossy
    # direct bake (no colour) is S f(sun, view) cos = S D(h) / (4 (1 + Lambda(sun))) if the view
    # is the normal (Cycles' bake without View From Camera: integrator/init_from_bake.h casts each
    # point's ray from P + N along -N). A view along the geometric normal, or from any other
    # direction, would give another value at 65 and 40 degrees.
    from addon import glossy

    _world((0.0, 0.0, 0.0))
    _glossy_plane(0.5)
    _lamp("SUN", rotation=(0.0, math.radians(90.0 - elevation), 0.0), energy=2.0, angle=0.0)
    value = _bake("Plane", "GLOSSY_DIRECT", size=4, samples=4)[..., :3].mean()
    t = math.sin(math.radians(elevation))
    assert value == pytest.approx(2.0 * float(glossy.lobe(t, 0.5)), rel=2e-3)


def test_glossy_bake_view_follows_a_tilted_shading_normal():
    # Custom normals tilted 25 degrees towards +x, the sun overhead: the lobe is centred on the
    # shading normal (t = cos 25), not on the face's normal (t = 1, 4 x brighter here).
    from addon import glossy

    _world((0.0, 0.0, 0.0))
    plane = _glossy_plane(0.3)
    _tilted_normals(plane, 25.0)
    _lamp("SUN", energy=2.0, angle=0.0)
    value = _bake("Plane", "GLOSSY_DIRECT", size=4, samples=4)[..., :3].mean()
    shading = 2.0 * float(glossy.lobe(math.cos(math.radians(25.0)), 0.3))
    geometric = 2.0 * float(glossy.lobe(1.0, 0.3))
    assert value == pytest.approx(shading, rel=2e-3) and abs(value - geometric) > 0.5 * geometric
