"""Tangent space (addon/tangent_space.py): bent normals as Blender's tangent-space normal maps,
vector irradiance and SH along the orthonormal tangent frame.

- The frame algebra on hand-made corners: a normal-map decoder (normalize(x T + y B + z N)) gets
  the object-space direction back from what to_tangent writes, singular frames give (0, 0, 1),
  and E(n) = n . v is the same in world and orthonormal tangent axes, mirrors included.
- The convention against Blender itself: Cycles' NORMAL bake of a bump-mapped material in object
  space, turned into tangent space by our code, equals Cycles' own tangent-space NORMAL bake.
- The engine: world-space bent normals (and vector irradiance and SH) of a bake, transformed with
  frames this test builds from ``Mesh.calc_tangents`` itself, equal the engine's tangent-space
  outputs, on an unevenly scaled, rotated object with smooth and flat faces, into images and
  into face-corner attributes; and the command line's flags.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from addon.tangent_space import TangentSpace


def _quad_space(tangents, signs, normals, smooth=True, matrix=None):
    """One quad (two loop triangles over loops 0-3) with the given per-corner data."""
    return TangentSpace(loop_tangents=tangents, loop_signs=signs, loop_normals=normals,
                        polygon_normals=[[0.0, 0.0, 1.0]], polygon_smooth=[smooth],
                        triangle_loops=[[0, 1, 2], [0, 2, 3]], triangle_polygons=[0, 0],
                        matrix_world=np.eye(4) if matrix is None else matrix)


def _random_space(rng, smooth=True, matrix=None):
    tangents = rng.normal(size=(4, 3)) * 0.3 + [1.0, 0.0, 0.0]
    normals = rng.normal(size=(4, 3)) * 0.3 + [0.0, 0.0, 1.0]
    return _quad_space(tangents, np.full(4, -1.0), normals, smooth, matrix)


def test_a_normal_map_decoder_gets_the_direction_back():
    rng = np.random.default_rng(1)
    matrix = np.eye(4)
    matrix[:3, :3] = np.array([[0.0, -2.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 3.0]])  # rotated, uneven scale
    space = _random_space(rng, matrix=matrix)
    triangle = rng.integers(0, 2, 200)
    barycentric = rng.dirichlet([1, 1, 1], 200)
    world = rng.normal(size=(200, 3))
    encoded = space.to_tangent(world, triangle, barycentric)
    np.testing.assert_allclose(np.linalg.norm(encoded, axis=1), 1.0)
    tangent, bitangent, normal = space.frames(triangle, barycentric)
    decoded = encoded[:, :1] * tangent + encoded[:, 1:2] * bitangent + encoded[:, 2:] * normal
    local = world @ matrix[:3, :3]  # what Blender compares against: M^T n
    np.testing.assert_allclose(decoded / np.linalg.norm(decoded, axis=1, keepdims=True),
                               local / np.linalg.norm(local, axis=1, keepdims=True), atol=1e-12)
    # The sign flips B: mirrored UVs.
    assert np.allclose(bitangent, -np.cross(normal, tangent))


def test_flat_faces_use_the_polygon_normal_and_a_plain_frame_is_the_identity():
    space = _quad_space(np.tile([1.0, 0.0, 0.0], (4, 1)), np.ones(4), np.tile([0.6, 0.0, 0.8], (4, 1)), smooth=False)
    world = np.array([[0.2, -0.3, 0.9]])
    np.testing.assert_allclose(space.to_tangent(world, [1], [[0.2, 0.3, 0.5]]), world / np.linalg.norm(world))


def test_a_singular_frame_gives_the_flat_normal():
    space = _quad_space(np.zeros((4, 3)), np.ones(4), np.tile([0.0, 0.0, 1.0], (4, 1)))
    np.testing.assert_array_equal(space.to_tangent([[1.0, 0.0, 0.0]], [0], [[0.3, 0.3, 0.4]]), [[0.0, 0.0, 1.0]])


@pytest.mark.parametrize("mirror", [False, True])
def test_irradiance_is_the_same_dot_product_in_orthonormal_tangent_axes(mirror):
    rng = np.random.default_rng(2)
    matrix = np.eye(4)
    matrix[:3, :3] = np.diag([1.5, -0.7 if mirror else 0.7, 2.0]) @ np.array(
        [[math.cos(0.4), -math.sin(0.4), 0], [math.sin(0.4), math.cos(0.4), 0], [0, 0, 1]])
    space = _random_space(rng, matrix=matrix)
    triangle = rng.integers(0, 2, 100)
    barycentric = rng.dirichlet([1, 1, 1], 100)
    frames = space.orthonormal_frames(triangle, barycentric)
    np.testing.assert_allclose(np.einsum("qij,qkj->qik", frames, frames), np.tile(np.eye(3), (100, 1, 1)), atol=1e-12)
    v_world = rng.normal(size=(100, 3, 3))             # three colours
    v_tangent = space.to_orthonormal(v_world, triangle, barycentric)
    n_tangent = rng.normal(size=(100, 3))
    n_world = np.einsum("qij,qi->qj", frames, n_tangent)  # R^T n_t
    np.testing.assert_allclose(np.einsum("qcj,qj->qc", v_tangent, n_tangent),
                               np.einsum("qcj,qj->qc", v_world, n_world), atol=1e-12)
    # N' is the surface normal in world space, B' on the side of the (mapped) bitangent.
    tangent, bitangent, normal = space.frames(triangle, barycentric)
    world_normal = normal @ np.linalg.inv(matrix[:3, :3])
    np.testing.assert_allclose(frames[:, 2], world_normal / np.linalg.norm(world_normal, axis=1, keepdims=True),
                               atol=1e-12)
    assert np.all(np.einsum("qj,qj->q", frames[:, 1], bitangent @ matrix[:3, :3].T) > 0)


# --------------------------------------------------------------------------- Blender

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from addon.texels import rasterize_uv  # noqa: E402
from blend_scenes import cycles_bake  # noqa: E402
from tests.addon_support import attribute_values, blank, image_pixels, uniform_world  # noqa: E402
from tests.test_shade_points import read_surface_mesh  # noqa: E402

__all__ = ["blank"]
SIZE = 32


def _blender_frames(ob, triangle, barycentric):
    """(Q, 3, 3) object-space columns T, B, N at the points, built here from Blender's own data
    (calc_tangents, corner normals, polygon normals), read loop by loop."""
    mesh = ob.data
    mesh.calc_tangents(uvmap=mesh.uv_layers.active.name)
    mesh.calc_loop_triangles()
    loops = np.array([t.loops[:] for t in mesh.loop_triangles])
    polys = np.array([t.polygon_index for t in mesh.loop_triangles])
    tangent = np.array([loop.tangent[:] for loop in mesh.loops])
    sign = np.array([loop.bitangent_sign for loop in mesh.loops])
    corner = np.array([n.vector[:] for n in mesh.corner_normals])
    face_normal = np.array([p.normal[:] for p in mesh.polygons])
    smooth = np.array([p.use_smooth for p in mesh.polygons])
    out = np.empty((len(triangle), 3, 3))
    for q, (t, b) in enumerate(zip(triangle, barycentric)):
        corners = loops[t]
        T = b @ tangent[corners]
        N = b @ corner[corners] if smooth[polys[t]] else face_normal[polys[t]]
        B = (-1.0 if b @ sign[corners] < 0 else 1.0) * np.cross(N, T)
        out[q] = np.stack([T, B, N], axis=1)
    return out


def _to_tangent(frames, matrix, world):
    local = world @ np.asarray(matrix)[:3, :3]
    solved = np.linalg.solve(frames, local[:, :, None])[:, :, 0]
    return solved / np.linalg.norm(solved, axis=1, keepdims=True)


def _orthonormal(frames, matrix):
    """World-space rows T', B', N' from object-space columns T, B, N (Gram-Schmidt)."""
    linear = np.asarray(matrix)[:3, :3]
    t = frames[:, :, 0] @ linear.T
    b = frames[:, :, 1] @ linear.T
    n = frames[:, :, 2] @ np.linalg.inv(linear)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t -= np.einsum("qj,qj->q", t, n)[:, None] * n
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b_new = np.cross(n, t)
    b_new *= np.sign(np.einsum("qj,qj->q", b_new, b))[:, None]
    return np.stack([t, b_new, n], axis=1)


def _scene():
    """A torus (smooth, some faces flat) rotated and unevenly scaled, over a ground, white world."""
    uniform_world()
    bpy.ops.mesh.primitive_plane_add(size=6.0)
    bpy.ops.mesh.primitive_torus_add(major_segments=24, minor_segments=12, location=(0.0, 0.0, 0.5))
    torus = bpy.context.active_object
    torus.name = "Torus"
    torus.data.shade_smooth()
    for polygon in list(torus.data.polygons)[::5]:
        polygon.use_smooth = False
    torus.rotation_euler = (0.4, -0.2, 0.9)
    torus.scale = (1.3, 0.8, 1.1)
    bpy.context.view_layer.update()
    return torus


def _settings(**kwargs):
    base = dict(outputs=("bent_normal", "vector_irradiance", "sh1"), quality="CUSTOM", resolution=24,
                width=SIZE, height=SIZE, margin=0, samples_per_axis=1)  # one point per texel, as the references
    base.update(kwargs)
    return BakeSettings(**base)


def test_images_equal_world_outputs_turned_with_blenders_tangents(blank):
    torus = _scene()
    engine.bake(bpy.context.scene, _settings(), targets=["Torus"])
    world = {name: image_pixels(name).copy() for name in
             ["Torus_bent_normal", *(f"Torus_vector_irradiance_{c}" for c in "RGB"),
              *(f"Torus_sh1_{k}" for k in ("L00", "L1m1", "L10", "L11"))]}
    engine.bake(bpy.context.scene, _settings(bent_normal_space="TANGENT", irradiance_space="TANGENT"),
                targets=["Torus"])
    samples = rasterize_uv(read_surface_mesh(bpy, torus).triangle_uvs(), SIZE, SIZE)
    frames = _blender_frames(torus, samples.triangle, samples.barycentric)
    rows, cols = np.divmod(samples.pixel, SIZE)
    # Bent normals: Blender's normal-map convention.
    bent_world = world["Torus_bent_normal"][rows, cols, :3].astype(np.float64)
    expected = _to_tangent(frames, torus.matrix_world, bent_world)
    found = image_pixels("Torus_bent_normal")[rows, cols, :3]
    np.testing.assert_allclose(found, expected, atol=2e-5)
    assert np.mean(np.abs(expected - bent_world)) > 0.1  # the two spaces differ: the test can fail
    # Vector irradiance and SH band 1: along the orthonormal frame; L00 unchanged.
    rotation = _orthonormal(frames, torus.matrix_world)
    for c in "RGB":
        v = world[f"Torus_vector_irradiance_{c}"][rows, cols, :3].astype(np.float64)
        np.testing.assert_allclose(image_pixels(f"Torus_vector_irradiance_{c}")[rows, cols, :3],
                                   np.einsum("qij,qj->qi", rotation, v), atol=1e-5)
    sh = {k: world[f"Torus_sh1_{k}"][rows, cols, :3].astype(np.float64) for k in ("L00", "L1m1", "L10", "L11")}
    vector = np.stack([-sh["L11"], -sh["L1m1"], sh["L10"]], axis=2)          # (Q, colour, xyz)
    turned = np.einsum("qij,qcj->qci", rotation, vector)
    for k, value in (("L00", sh["L00"]), ("L1m1", -turned[..., 1]), ("L10", turned[..., 2]), ("L11", -turned[..., 0])):
        np.testing.assert_allclose(image_pixels(f"Torus_sh1_{k}")[rows, cols, :3], value, atol=1e-5, err_msg=k)


def test_attributes_equal_world_outputs_turned_with_blenders_tangents(blank):
    torus = _scene()
    settings = _settings(outputs=("bent_normal",), target="ATTRIBUTE", attribute_domain="CORNER")
    engine.bake(bpy.context.scene, settings, targets=["Torus"])
    world = attribute_values(torus, "sb_bent_normal").astype(np.float64)
    engine.bake(bpy.context.scene, settings.replace(bent_normal_space="TANGENT"), targets=["Torus"])
    found = attribute_values(torus, "sb_bent_normal")
    from addon.vertex_samples import corner_shade_points

    points = corner_shade_points(read_surface_mesh(bpy, torus))
    frames = _blender_frames(torus, points.triangle, points.barycentric)
    np.testing.assert_allclose(found[points.target], _to_tangent(frames, torus.matrix_world, world[points.target]),
                               atol=2e-5)


def test_our_convention_is_cycles_own_tangent_space_normal_bake(blank):
    """Cycles' object-space NORMAL bake of a bump-mapped torus, turned by our code, against
    Cycles' tangent-space NORMAL bake of the same: the frame, its sign and normals are Blender's."""
    torus = _scene()
    torus.scale = (0.9, 0.9, 0.9)   # Cycles' object-space bake uses M^-1 n: the same as M^T n only without shear
    bpy.context.view_layer.update()
    material = bpy.data.materials.new("Bumpy")
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    tree = material.node_tree
    bsdf = next(n for n in tree.nodes if n.type == "BSDF_PRINCIPLED")
    noise, bump = tree.nodes.new("ShaderNodeTexNoise"), tree.nodes.new("ShaderNodeBump")
    amplify = tree.nodes.new("ShaderNodeMath")
    amplify.operation, amplify.inputs[1].default_value = "MULTIPLY", 20.0
    noise.inputs["Scale"].default_value = 6.0
    bump.inputs["Strength"].default_value = 1.0
    tree.links.new(noise.outputs["Fac"], amplify.inputs[0])
    tree.links.new(amplify.outputs["Value"], bump.inputs["Height"])
    tree.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    torus.data.materials.append(material)

    def normal_bake(space):
        image = bpy.data.images.new(f"N_{space}", SIZE, SIZE, alpha=True, float_buffer=True, is_data=True)
        image.generated_color = (0, 0, 0, 0)
        node = tree.nodes.new("ShaderNodeTexImage")
        node.image = image
        tree.nodes.active = node
        cycles_bake.configure_cycles(bpy.context.scene, 1, 0, 1000.0)
        bpy.ops.object.select_all(action="DESELECT")
        torus.select_set(True)
        bpy.context.view_layer.objects.active = torus
        assert bpy.ops.object.bake(type="NORMAL", normal_space=space, width=SIZE, height=SIZE, margin=0,
                                   use_clear=False, target="IMAGE_TEXTURES") == {"FINISHED"}
        pixels = np.empty(SIZE * SIZE * 4, np.float32)
        image.pixels.foreach_get(pixels)
        tree.nodes.remove(node)
        # Blender writes n / 2 + 0.5 + 1e-5 (normal_compress).
        return 2.0 * (pixels.reshape(SIZE, SIZE, 4)[..., :3].astype(np.float64) - 0.5 - 1e-5)

    object_space, tangent_space = normal_bake("OBJECT"), normal_bake("TANGENT")
    samples = rasterize_uv(read_surface_mesh(bpy, torus).triangle_uvs(), SIZE, SIZE)
    rows, cols = np.divmod(samples.pixel, SIZE)
    from addon.blender.export import tangent_space as read_tangent_space

    space = read_tangent_space(torus.data, torus.matrix_world, torus.data.uv_layers.active.name)
    # Back to world space (uniform scale and rotation: M n), then through our conversion.
    linear = np.array(torus.matrix_world)[:3, :3]
    world = object_space[rows, cols] @ linear.T
    ours = space.to_tangent(world, samples.triangle, samples.barycentric)
    theirs = tangent_space[rows, cols]
    assert np.mean(np.linalg.norm(theirs[:, :2], axis=1)) > 0.05  # the bump tilts the normals
    np.testing.assert_allclose(ours, theirs, atol=2e-3)


def test_tangent_space_needs_a_uv_map_and_quads(blank):
    uniform_world()
    bpy.ops.mesh.primitive_circle_add(vertices=7, fill_type="NGON")
    disc = bpy.context.active_object
    with pytest.raises(engine.BakeError, match="triangulate faces with more than four corners"):
        engine.bake(bpy.context.scene, _settings(outputs=("bent_normal",), bent_normal_space="TANGENT"),
                    targets=[disc.name])
    while disc.data.uv_layers:
        disc.data.uv_layers.remove(disc.data.uv_layers[0])
    disc.data.update()
    with pytest.raises(engine.BakeError, match="tangent space is built from"):
        engine.bake(bpy.context.scene, _settings(outputs=("bent_normal",), bent_normal_space="TANGENT",
                                                 target="ATTRIBUTE"), targets=[disc.name])
