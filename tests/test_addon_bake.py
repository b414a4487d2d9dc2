"""The bake engine through the pip bpy module: its plumbing (what it exports, computes and writes).

Images, colour/vector attributes and OpenEXR files are compared with addon.core run on the
add-on's own shade points (tests/addon_support.py's plumbing references: the same texel and vertex
code, the mesh and the occluders read by the test); where those shade points lie is tested
independently in tests/test_shade_points.py and against Cycles. Occluders (curves, text,
geometry-nodes instances, hidden and shadowless objects) are checked against the depsgraph; a
cancelled bake must leave nothing behind.
"""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.blender.export import collect_occluders  # noqa: E402
from addon.outputs import REGISTRY  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import (  # noqa: E402
    attribute_values,
    blank,
    box_on_ground,
    image_pixels,
    core_on_corners,
    core_on_texels,
    select_only,
    uniform_world,
)

__all__ = ["blank"]  # the fixture, imported for pytest

ALL = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")
COLOUR = (0.8, 0.6, 0.4)


def _settings(**kwargs):
    # One point per texel and the EXTEND margin, as the plumbing references make them (adaptive
    # anti-aliasing and the adjacent-faces margin, the defaults, are checked in
    # tests/test_antialiasing.py and tests/test_margins.py).
    base = dict(outputs=ALL, quality="CUSTOM", resolution=48, width=24, height=24, margin=2, samples_per_axis=1,
                margin_type="EXTEND")
    base.update(kwargs)
    return BakeSettings(**base)


def test_images_equal_the_core(blank):
    ground, cube = box_on_ground()
    uniform_world(COLOUR, strength=1.5)
    select_only(ground)
    report = engine.bake(bpy.context, _settings())
    expected_names = {REGISTRY[o].image_name("Ground", g) for o in ALL for g in REGISTRY[o].groups()}
    assert set(report.images) == expected_names and len(expected_names) == 1 + 1 + 1 + 3 + 4
    colour = np.array(COLOUR) * 1.5
    reference, samples = core_on_texels(ground, ALL, 48, colour, 24, 24, margin=2)
    assert np.all(image_pixels("Ground_ao")[..., 3] == 1.0) and samples.mask.all()  # the UVs span the image
    np.testing.assert_allclose(image_pixels("Ground_ao")[..., 0], reference["ao"][..., 0], atol=1e-6)
    np.testing.assert_allclose(image_pixels("Ground_ao")[..., 1], reference["ao"][..., 0], atol=1e-6)
    np.testing.assert_allclose(image_pixels("Ground_irradiance")[..., :3], reference["irradiance"], atol=1e-6)
    np.testing.assert_allclose(image_pixels("Ground_bent_normal")[..., :3], reference["bent_normal"], atol=1e-6)
    vector = reference["vector_irradiance"].reshape(24, 24, 3, 3)   # [colour, xyz]
    for c, colour_name in enumerate("RGB"):
        np.testing.assert_allclose(image_pixels(f"Ground_vector_irradiance_{colour_name}")[..., :3],
                                   vector[..., c, :], atol=1e-5)
    sh = reference["sh1"].reshape(24, 24, 3, 4)                       # [colour, coefficient]
    for k, coefficient in enumerate(("L00", "L1m1", "L10", "L11")):
        np.testing.assert_allclose(image_pixels(f"Ground_sh1_{coefficient}")[..., :3], sh[..., :, k], atol=1e-5)
    # Physically: the cube darkens the ground next to it; open ground sees the whole sky colour.
    ao = image_pixels("Ground_ao")[..., 0]
    assert ao.min() < 0.6 and ao.max() > 0.9
    assert np.all(image_pixels("Ground_irradiance")[..., :3] <= colour + 1e-6)
    assert bpy.data.images["Ground_irradiance"].colorspace_settings.name == "Linear Rec.709"
    assert bpy.data.images["Ground_ao"].colorspace_settings.name == "Non-Color"


def test_margin_and_alpha(blank):
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    uv = plane.data.uv_layers.active.data
    co = np.empty(len(uv) * 2, np.float32)
    uv.foreach_get("uv", co)
    uv.foreach_set("uv", (co - 0.5) * 0.5 + 0.5)  # the island covers [0.25, 0.75]^2
    plane.data.update()
    select_only(plane)
    engine.bake(bpy.context, _settings(outputs=("ao",), width=16, height=16, margin=1))
    alpha = image_pixels("Plane_ao")[..., 3]
    inside = np.zeros((16, 16), bool)
    inside[4:12, 4:12] = True
    ring = np.zeros((16, 16), bool)
    ring[3:13, 3:13] = True
    ring[[3, 3, 12, 12], [3, 12, 3, 12]] = False  # EXTEND grows into texels with an edge neighbour
    np.testing.assert_array_equal(alpha > 0, ring)  # the island plus a one-texel margin
    np.testing.assert_array_equal(alpha[inside], 1.0)
    assert np.all(image_pixels("Plane_ao")[~ring] == 0.0)
    assert np.all(image_pixels("Plane_ao")[ring, 0] == 1.0)  # nothing occludes a lone plane


@pytest.mark.parametrize("domain", ["POINT", "CORNER"])
def test_attributes_equal_the_core(blank, domain):
    ground, cube = box_on_ground()
    uniform_world(COLOUR)
    select_only(cube)
    report = engine.bake(bpy.context, _settings(target="ATTRIBUTE", attribute_domain=domain))
    names = {REGISTRY[o].attribute_name("sb_", g) for o in ALL for g in REGISTRY[o].groups()}
    assert {a.split(": ")[1] for a in report.attributes} == names
    reference = core_on_corners(cube, ALL, 48, np.array(COLOUR), domain)
    count = len(cube.data.vertices) if domain == "POINT" else len(cube.data.loops)
    ao = attribute_values(cube, "sb_ao")
    assert ao.shape == (count, 4) and cube.data.attributes["sb_ao"].domain == domain
    np.testing.assert_allclose(ao[:, :3], np.repeat(reference["ao"], 3, axis=1), atol=1e-6)
    np.testing.assert_array_equal(ao[:, 3], 1.0)
    np.testing.assert_allclose(attribute_values(cube, "sb_irradiance")[:, :3], reference["irradiance"], atol=1e-6)
    np.testing.assert_allclose(attribute_values(cube, "sb_bent_normal"), reference["bent_normal"], atol=1e-6)
    vector = reference["vector_irradiance"].reshape(count, 3, 3)
    for c, name in enumerate("rgb"):
        assert cube.data.attributes[f"sb_vector_irradiance_{name}"].data_type == "FLOAT_VECTOR"
        np.testing.assert_allclose(attribute_values(cube, f"sb_vector_irradiance_{name}"), vector[:, c], atol=1e-5)
    sh = reference["sh1"].reshape(count, 3, 4)
    for k, name in enumerate(("l00", "l1m1", "l10", "l11")):
        np.testing.assert_allclose(attribute_values(cube, f"sb_sh1_{name}"), sh[:, :, k], atol=1e-5)
    # The cube's bottom corners touch the ground: darker than its top ones.
    assert cube.data.color_attributes.active_color.name in ("sb_ao", "sb_irradiance")
    if domain == "POINT":
        z = np.array([v.co.z for v in cube.data.vertices])
        assert ao[z < 0, 0].max() < ao[z > 0, 0].min()


def test_object_space_bent_normals(blank):
    ground, cube = box_on_ground()
    cube.rotation_euler = (0.3, 0.5, 1.1)
    cube.scale = (1.0, 2.0, 0.5)
    select_only(cube)
    engine.bake(bpy.context, _settings(outputs=("bent_normal",), target="ATTRIBUTE", attribute_domain="CORNER"))
    world_space = attribute_values(cube, "sb_bent_normal").copy()
    engine.bake(bpy.context, _settings(outputs=("bent_normal",), target="ATTRIBUTE", attribute_domain="CORNER",
                                       bent_normal_space="OBJECT"))
    object_space = attribute_values(cube, "sb_bent_normal")
    # Back to world space as normals transform: the inverse transpose of the object matrix.
    linear = np.array(cube.matrix_world)[:3, :3]
    back = object_space @ np.linalg.inv(linear)
    back /= np.linalg.norm(back, axis=1, keepdims=True)
    np.testing.assert_allclose(back, world_space, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(object_space, axis=1), 1.0, atol=1e-5)


def test_exr_files_have_named_channels(blank, tmp_path):
    from addon import exr

    ground, cube = box_on_ground()
    uniform_world(COLOUR)
    select_only(ground)
    report = engine.bake(bpy.context, _settings(write_exr=True, exr_directory=str(tmp_path)))
    assert sorted(report.files) == sorted(str(tmp_path / f"Ground.{o}.exr") for o in ALL)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"Ground.{o}.exr" for o in ALL)  # no temporaries
    for output in ALL:
        pixels, names = exr.read_exr(tmp_path / f"Ground.{output}.exr")
        layout = REGISTRY[output]
        assert set(names) == set(layout.channels()) | {"A"}
        by_name = {name: pixels[..., i] for i, name in enumerate(names)}
        first = image_pixels(layout.image_name("Ground", layout.groups()[0]))
        np.testing.assert_array_equal(by_name["A"], first[..., 3])
        for group in layout.groups():
            image = image_pixels(layout.image_name("Ground", group))
            if output == "ao":
                np.testing.assert_allclose(by_name["Y"], image[..., 0], atol=1e-7)
            elif output in ("bent_normal", "irradiance"):
                for i, channel in enumerate(layout.channels()):
                    np.testing.assert_allclose(by_name[channel], image[..., i], atol=1e-7)
            elif output == "vector_irradiance":   # image per colour, channels <colour>.<axis>
                for i, axis in enumerate("XYZ"):
                    np.testing.assert_allclose(by_name[f"{group}.{axis}"], image[..., i], atol=1e-7)
            else:                                 # image per coefficient, channels <colour>.<coefficient>
                for i, colour in enumerate("RGB"):
                    np.testing.assert_allclose(by_name[f"{colour}.{group}"], image[..., i], atol=1e-7)


def _material_with_image(ob, image_name, fill):
    image = bpy.data.images.new(image_name, 16, 16, alpha=True, float_buffer=True)
    image.generated_color = fill
    material = bpy.data.materials.new(image_name + "_material")
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    node = material.node_tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    material.node_tree.nodes.active = node
    ob.data.materials.append(material)
    return image


def test_active_image_node_keeps_unbaked_texels(blank):
    ground, cube = box_on_ground()
    uv = ground.data.uv_layers.active.data
    co = np.empty(len(uv) * 2, np.float32)
    uv.foreach_get("uv", co)
    uv.foreach_set("uv", co * 0.5)  # the island covers [0, 0.5]^2
    ground.data.update()
    _material_with_image(ground, "GroundBake", (0.25, 0.5, 0.75, 1.0))
    before = image_pixels("GroundBake")
    select_only(ground)
    report = engine.bake(bpy.context, _settings(outputs=("ao",), image_source="ACTIVE_NODE", margin=0))
    assert report.images == ["GroundBake"]
    pixels = image_pixels("GroundBake")
    reference, samples = core_on_texels(ground, ("ao",), 48, None, 16, 16)
    mask = samples.mask
    assert 0 < mask.sum() < 16 * 16
    np.testing.assert_allclose(pixels[mask, 0], reference["ao"][mask, 0], atol=1e-6)
    np.testing.assert_array_equal(pixels[~mask], before[~mask])
    assert np.all(pixels[mask, 3] == 1.0)
    assert "Ground_ao" not in bpy.data.images


def test_occluders_from_the_depsgraph(blank):
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.ops.object.text_add(location=(3.0, 0.0, 0.0))
    bpy.context.active_object.data.extrude = 0.1
    bpy.ops.curve.primitive_bezier_circle_add(location=(6.0, 0.0, 0.0))
    bpy.context.active_object.data.bevel_depth = 0.1
    bpy.ops.mesh.primitive_cube_add(location=(9.0, 0.0, 0.0))
    bpy.context.active_object.name = "NoRender"
    bpy.context.active_object.hide_render = True
    bpy.ops.mesh.primitive_cube_add(location=(12.0, 0.0, 0.0))
    bpy.context.active_object.name = "NoShadow"
    bpy.context.active_object.visible_shadow = False
    disabled = bpy.data.collections.new("DisabledInRenders")
    disabled.hide_render = True
    bpy.context.scene.collection.children.link(disabled)
    bpy.ops.mesh.primitive_cube_add(location=(21.0, 0.0, 0.0))
    hidden = bpy.context.active_object
    hidden.name = "InDisabledCollection"
    bpy.context.scene.collection.objects.unlink(hidden)
    disabled.objects.link(hidden)
    # A collection instanced twice by empties.
    collection = bpy.data.collections.new("Props")
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1, location=(0.0, 0.0, 0.0))
    ico = bpy.context.active_object
    bpy.context.scene.collection.objects.unlink(ico)
    collection.objects.link(ico)
    for x in (15.0, 18.0):
        empty = bpy.data.objects.new(f"Instancer{x:.0f}", None)
        empty.instance_type = "COLLECTION"
        empty.instance_collection = collection
        empty.location = (x, 0.0, 0.0)
        bpy.context.scene.collection.objects.link(empty)
    occluders = collect_occluders(bpy.context.evaluated_depsgraph_get())
    counted = collect_occluders(bpy.context.evaluated_depsgraph_get(), arrays=False)
    assert occluders.triangle_total == counted.triangle_total == len(occluders.triangles)
    names = set(occluders.objects)
    assert {"Plane", "Text", "BézierCircle", "Instancer15", "Instancer18"} <= names
    assert not {"NoRender", "NoShadow", "InDisabledCollection"} & names
    assert any("NoRender (hidden from render)" == s for s in occluders.skipped)
    assert any("NoShadow (shadow visibility off)" == s for s in occluders.skipped)
    assert "InDisabledCollection (its collections are disabled in renders)" in occluders.skipped
    # Two instances of the icosphere, each placed where its instancer is.
    ico_triangles = len(ico.data.polygons)
    x = occluders.vertices[occluders.triangles].mean(axis=1)[:, 0]
    assert np.sum(np.abs(x - 15.0) < 1.5) == ico_triangles and np.sum(np.abs(x - 18.0) < 1.5) == ico_triangles
    assert occluders.instances == counted.instances


def test_geometry_nodes_instances_occlude(blank):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=9, y_subdivisions=9, size=4.0)
    ground = bpy.context.active_object
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.0, 0.0, 0.5))
    scatter = bpy.context.active_object
    group = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    group.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    group.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = group.nodes, group.links
    source, sink = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    points = nodes.new("GeometryNodeMeshToPoints")
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    sphere = nodes.new("GeometryNodeMeshIcoSphere")
    sphere.inputs["Radius"].default_value = 0.3
    links.new(source.outputs[0], points.inputs["Mesh"])
    links.new(points.outputs[0], instance.inputs["Points"])
    links.new(sphere.outputs["Mesh"], instance.inputs["Instance"])
    links.new(instance.outputs[0], sink.inputs[0])
    scatter.modifiers.new("Scatter", "NODES").node_group = group
    select_only(ground)
    engine.bake(bpy.context, _settings(outputs=("ao",), target="ATTRIBUTE", attribute_domain="CORNER"))
    with_instances = attribute_values(ground, "sb_ao")[:, 0].copy()
    occluders = collect_occluders(bpy.context.evaluated_depsgraph_get())
    assert occluders.instances == 1 + 4  # the ground and four spheres (the plane itself became points)
    scatter.visible_shadow = False
    engine.bake(bpy.context, _settings(outputs=("ao",), target="ATTRIBUTE", attribute_domain="CORNER"))
    np.testing.assert_array_equal(attribute_values(ground, "sb_ao")[:, 0], 1.0)
    assert with_instances.min() < 0.9


def test_cancel_leaves_nothing(blank, tmp_path):
    ground, cube = box_on_ground()
    uniform_world(COLOUR)
    select_only(ground, cube)
    images_before = set(bpy.data.images.keys())
    calls = []

    def progress(done, total):
        calls.append((done, total))
        return len(calls) < 2  # cancel after the first chunk

    for target in ("IMAGE", "ATTRIBUTE"):
        settings = _settings(target=target, width=64, height=64, write_exr=True, exr_directory=str(tmp_path))
        with pytest.raises(engine.Cancelled):
            engine.bake(bpy.context, settings, progress=progress)
        calls.clear()
    assert set(bpy.data.images.keys()) == images_before
    assert not any(name.startswith("sb_") for ob in (ground, cube) for name in ob.data.attributes.keys())
    assert list(tmp_path.iterdir()) == []


def test_failed_file_write_writes_nothing(blank, tmp_path):
    ground, cube = box_on_ground()
    select_only(ground)
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("a file where the EXR folder should be")
    with pytest.raises(engine.BakeError, match="nothing was written"):
        engine.bake(bpy.context, _settings(outputs=("ao",), write_exr=True, exr_directory=str(blocker)))
    assert "Ground_ao" not in bpy.data.images


def test_plan_computes_only_what_outputs_need(blank):
    ground, cube = box_on_ground()
    uniform_world(COLOUR)
    select_only(ground)
    ao_plan = engine.plan(bpy.context, _settings(outputs=("ao",)))
    assert ao_plan.world_kind == "NOT_NEEDED"
    assert any("no environment tables" in line for line in ao_plan.lines())
    plan = engine.plan(bpy.context, _settings(outputs=("irradiance",)))
    assert plan.world_kind == "UNIFORM" and not plan.problems
    assert plan.occluder_objects == 2 and plan.occluder_triangles == 2 + 12
    assert plan.targets[0].name == "Ground" and plan.targets[0].shade_points == 24 * 24  # UV area 1
    assert plan.seconds > 0 and "RMSE" in plan.error
    prepared = engine.prepare(bpy.context, _settings(outputs=("irradiance",)))
    assert prepared.plan.targets[0].exact and prepared.shade_points == 24 * 24
    np.testing.assert_allclose(prepared.environment, COLOUR, rtol=1e-7)
    # AO only: the core gets no environment at all, even under a textured world.
    assert engine.prepare(bpy.context, _settings(outputs=("ao",))).environment is None


def test_a_bake_times_its_own_points_before_it_integrates_them(blank):
    """Above ESTIMATE_MIN_POINTS the plan's expected time comes from timing a sample of the bake's
    own points (announced before the rest is integrated); below it stays the triangle-count one."""
    ground, _ = box_on_ground()
    select_only(ground)
    small = engine.prepare(bpy.context, _settings(outputs=("ao",)))
    assert small.shade_points <= engine.ESTIMATE_MIN_POINTS
    small.compute()
    assert small.plan.timed_seconds is None
    assert any(line.startswith("Expected:") and "from the triangle count" in line for line in small.plan.lines())
    big = engine.prepare(bpy.context, _settings(outputs=("ao",), width=96, height=96))
    assert big.shade_points > engine.ESTIMATE_MIN_POINTS
    announced = []
    results = big.compute(on_estimate=announced.append)
    assert announced == [big.plan.timed_seconds] and big.plan.timed_seconds > 0
    assert 0 < big.plan.timed_points < big.shade_points
    assert any(f"timed on {big.plan.timed_points:,} of them" in line for line in big.plan.lines())
    # Timing first changes nothing in the results: the streamed bake writes what one core call
    # over every point writes.
    streamed = big.write(results)
    pixels = np.array(bpy.data.images[streamed.images[0]].pixels)
    with engine.core.Scene(big.vertices, big.triangles) as scene:
        direct = scene.integrate(big.positions, big.normals, outputs=("ao",), resolution=48)
    big.write(direct)
    assert np.array_equal(np.array(bpy.data.images[streamed.images[0]].pixels), pixels)


def test_two_targets_in_one_bake(blank):
    ground, cube = box_on_ground()
    select_only(ground, cube)
    report = engine.bake(bpy.context, _settings(outputs=("ao",), target="ATTRIBUTE"))
    assert sorted(report.attributes) == ["Cube: sb_ao", "Ground: sb_ao"]
    for ob in (ground, cube):
        reference = core_on_corners(ob, ("ao",), 48, None, "POINT")
        np.testing.assert_allclose(attribute_values(ob, "sb_ao")[:, 0], reference["ao"][:, 0], atol=1e-6)


def test_scene_argument_supersampling_and_uv_map(blank):
    ground, cube = box_on_ground()
    second = ground.data.uv_layers.new(name="Second")
    co = np.empty(len(second.data) * 2, np.float32)
    second.data.foreach_get("uv", co)
    second.data.foreach_set("uv", co * 0.5)  # only the lower-left quarter of the image
    ground.data.uv_layers.active = ground.data.uv_layers["UVMap"]
    ground.data.update()
    select_only(ground)
    # A Scene instead of a Context, 2 x 2 samples per texel, a UV map that is not the active one.
    settings = _settings(outputs=("ao",), samples_per_axis=2, antialiasing="EVERY_TEXEL", uv_map="Second", margin=0,
                         width=16, height=16)
    report = engine.bake(bpy.context.scene, settings)
    assert report.shade_points == 4 * 8 * 8
    ground.data.uv_layers.active = second
    reference, samples = core_on_texels(ground, ("ao",), 48, None, 16, 16, samples_per_axis=2)
    assert samples.mask.sum() == 8 * 8
    np.testing.assert_allclose(image_pixels("Ground_ao")[..., 0], reference["ao"][..., 0], atol=1e-6)


def test_bake_a_scene_that_is_not_active(blank):
    box_on_ground()
    other = bpy.data.scenes.new("Other")
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.active_object
    bpy.context.scene.collection.objects.unlink(plane)
    other.collection.objects.link(plane)
    report = engine.bake(other, _settings(outputs=("ao",), target="ATTRIBUTE"), targets=[plane])
    assert report.plan.occluder_objects == 1  # the other scene's ground and cube are not in it
    np.testing.assert_array_equal(attribute_values(plane, "sb_ao")[:, 0], 1.0)


def test_rebake_reuses_images(blank, tmp_path):
    ground, _ = box_on_ground()
    select_only(ground)
    engine.bake(bpy.context, _settings(outputs=("ao",), width=8, height=8))
    first = bpy.data.images["Ground_ao"]
    engine.bake(bpy.context, _settings(outputs=("ao",), width=16, height=16))  # generated: resized
    assert list(bpy.data.images.keys()) == ["Ground_ao"] and tuple(first.size) == (16, 16)
    first.filepath_raw = str(tmp_path / "Ground_ao.exr")
    first.file_format = "OPEN_EXR"
    first.save()
    assert first.source == "FILE"
    report = engine.bake(bpy.context, _settings(outputs=("ao",), width=16, height=16))  # saved: rewritten
    assert report.images == ["Ground_ao"] and list(bpy.data.images.keys()) == ["Ground_ao"]
    assert first.is_dirty


def test_geometry_is_read_at_render_settings(blank):
    # Cycles bakes what it renders: a Subdivision modifier at its render levels, a modifier
    # disabled in the viewport but enabled for render.  The scene's settings come back unchanged.
    ground, cube = box_on_ground()
    subdivision = cube.modifiers.new("Subdivision", "SUBSURF")
    subdivision.levels, subdivision.render_levels = 0, 2
    solidify = ground.modifiers.new("Solidify", "SOLIDIFY")
    solidify.show_viewport = False
    select_only(cube)
    plan = engine.plan(bpy.context, _settings(outputs=("ao",), target="ATTRIBUTE"))
    # Subdivided twice: 6 x 4^2 quads = 192 triangles; the solidified ground: 2 x 2 + 4 x 2 = 12.
    assert plan.occluder_triangles == 2 * 6 * 16 + 12
    prepared = engine.prepare(bpy.context, _settings(outputs=("ao",)))
    assert len(prepared.triangles) == 2 * 6 * 16 + 12
    assert (subdivision.levels, subdivision.render_levels, solidify.show_viewport) == (0, 2, False)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    assert len(cube.evaluated_get(depsgraph).data.polygons) == 6  # the viewport is as it was
    # The attribute target keeps its topology at render settings, or the bake says why not.
    with pytest.raises(engine.BakeError, match="change the topology"):
        engine.prepare(bpy.context, _settings(outputs=("ao",), target="ATTRIBUTE"))


def test_the_ao_distance_is_the_worlds_unless_set_and_the_plan_says_which(blank):
    """By default AO stops at World > AO Distance, as Cycles' AO bake does: the plan states the
    distance and warns of nothing; a distance set for the bake (or unbounded) that differs from the
    world's where it matters gets a note; outputs without AO state no distance."""
    import math

    world = uniform_world()
    bpy.ops.mesh.primitive_plane_add(size=40)
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    world.light_settings.distance = 10.0
    plan = engine.plan(bpy.context, _settings(outputs=("ao",)), [cube])
    assert (plan.ao_distance, plan.warnings) == (10.0, [])
    assert "AO distance: 10 m (World > Ambient Occlusion > Distance, which Cycles' AO bake uses)" in plan.lines()
    plan = engine.plan(bpy.context, _settings(outputs=("ao",), ao_distance=math.inf), [cube])
    assert "AO distance: unbounded (set for this bake)" in plan.lines()
    assert any("world's AO distance (10 m)" in w and "unbounded" in w for w in plan.warnings)
    plan = engine.plan(bpy.context, _settings(outputs=("bent_normal",), ao_distance=2.5), [cube])
    assert plan.ao_distance == 2.5 and any("2.5 m" in w for w in plan.warnings)
    world.light_settings.distance = 1000.0   # both beyond every occluder: the same bake
    assert engine.plan(bpy.context, _settings(outputs=("ao",), ao_distance=math.inf), [cube]).warnings == []
    plan = engine.plan(bpy.context, _settings(outputs=("irradiance",)), [cube])
    assert not any(line.startswith("AO distance") for line in plan.lines())


def test_ao_within_the_worlds_distance_equals_the_core(blank):
    """A bake of AO, bent normal and irradiance with the world's AO distance shorter than the scene:
    AO and bent normal equal the core within that distance, irradiance the unbounded core."""
    ground, cube = box_on_ground()
    world = uniform_world(COLOUR)
    world.light_settings.distance = 0.3
    distance = world.light_settings.distance  # single precision, as Cycles reads it
    select_only(ground)
    outputs = ("ao", "bent_normal", "irradiance")
    report = engine.bake(bpy.context, _settings(outputs=outputs))
    assert report.plan.ao_distance == distance
    bounded, _ = core_on_texels(ground, ("ao", "bent_normal"), 48, np.array(COLOUR), 24, 24, margin=2,
                                  max_distance=distance)
    unbounded, _ = core_on_texels(ground, ("ao", "irradiance"), 48, np.array(COLOUR), 24, 24, margin=2)
    np.testing.assert_allclose(image_pixels("Ground_ao")[..., 0], bounded["ao"][..., 0], atol=1e-6)
    np.testing.assert_allclose(image_pixels("Ground_bent_normal")[..., :3], bounded["bent_normal"], atol=1e-6)
    np.testing.assert_allclose(image_pixels("Ground_irradiance")[..., :3], unbounded["irradiance"], atol=1e-6)
    assert np.all(bounded["ao"] >= unbounded["ao"] - 1e-12) and np.any(bounded["ao"] > unbounded["ao"] + 0.01)


def test_targets_whose_file_names_collide_are_refused(blank, tmp_path):
    """'A B' and 'A_B' sanitise to the same EXR name: the bake refuses before computing anything."""
    uniform_world()
    objects = []
    for name, x in (("A B", -2.0), ("A_B", 2.0)):
        bpy.ops.mesh.primitive_plane_add(location=(x, 0, 0))
        bpy.context.active_object.name = name
        objects.append(bpy.context.active_object)
    settings = BakeSettings(outputs=("ao",), resolution=8, width=8, height=8, write_exr=True,
                            exr_directory=str(tmp_path))
    with pytest.raises(engine.BakeError, match="would write the same files"):
        engine.bake(bpy.context, settings, objects)
    assert list(tmp_path.iterdir()) == []
