"""Cycles' shadow-terminator geometry offset on smooth low-poly meshes, reproduced in the shade points.

A smooth-shaded icosphere under a white world: Cycles lifts shadow rays of smooth triangles onto
the curved surface the normals describe (Object > Shading > Shadow Terminator > Geometry Offset,
0.1 by default), so its AO and Diffuse-direct bakes see no self-shadowing; with the offset at 0 the
flat facets shadow their own neighbourhood near the terminator. Our vertex bake must follow both.
"""
import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.shade_points import terminator_lift  # noqa: E402
from tests import addon_support as support  # noqa: E402
from tests.addon_support import blank  # noqa: E402,F401  (fixture)


def test_lift_is_zero_on_flat_and_follows_a_sphere():
    corners = np.array([[[1.0, 0, 0], [0, 1, 0], [0, 0, 1]]])
    flat_normals = np.tile(np.array([1.0, 1, 1]) / np.sqrt(3), (1, 3, 1))
    centre = np.array([[1 / 3, 1 / 3, 1 / 3]])
    bary = np.array([[1 / 3, 1 / 3, 1 / 3]])
    assert terminator_lift(corners, flat_normals, bary, centre)[0] == pytest.approx(0.0, abs=1e-15)
    # A small triangle of the unit sphere with the sphere's normals: at the centroid the lowest of
    # the corners' tangent planes stands 1 - centroid . corner above it, about twice the sagitta
    # 1 - |centroid|: the lift reaches above the sphere, not below it.
    angle = 0.2
    corners = np.array([[[np.sin(angle) * np.cos(a), np.sin(angle) * np.sin(a), np.cos(angle)]
                         for a in (0.0, 2.1, 4.2)]])
    centre = corners.mean(axis=1)
    lift = terminator_lift(corners, corners.copy(), bary, centre)[0]
    sagitta = 1.0 - np.linalg.norm(centre)
    assert lift == pytest.approx(1.0 - float(centre[0] @ corners[0, 0]), rel=1e-12)
    assert sagitta < lift < 2.2 * sagitta
    # At a corner the surface passes through the vertex: no lift.
    assert terminator_lift(corners, corners.copy(), np.array([[1.0, 0, 0]]), corners[:, 0])[0] == pytest.approx(0.0)


def icosphere(offset):
    support.uniform_world((1.0, 1.0, 1.0))
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=1, radius=1.0)
    ob = bpy.context.active_object
    bpy.ops.object.shade_smooth()
    ob.shadow_terminator_geometry_offset = offset
    ob.data.color_attributes.new("AO", "FLOAT_COLOR", "POINT")
    ob.data.color_attributes.active_color = ob.data.color_attributes["AO"]
    bpy.context.scene.world.light_settings.distance = 1000.0
    return ob


@pytest.mark.usefixtures("blank")
@pytest.mark.parametrize("offset", [0.1, 0.0])
def test_smooth_icosphere_matches_cycles(offset):
    from blend_scenes.cycles_bake import bake_vertex_colors

    ob = icosphere(offset)
    cycles, _, _, _ = bake_vertex_colors(ob.name, "AO", attribute="AO", samples=512)
    ours = support.core_on_corners(ob, ("ao",), 256, None, "POINT")["ao"]
    print(f"geometry offset {offset}: Cycles AO mean {cycles[:, 0].mean():.4f}, ours {ours.mean():.4f}, "
          f"max difference {np.abs(cycles[:, 0] - ours.ravel()).max():.4f}")
    np.testing.assert_allclose(ours.ravel(), cycles[:, 0], atol=0.02)
