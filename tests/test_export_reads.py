"""The export's fast reads of a mesh (its attribute arrays: ``position``, ``.corner_vert``,
``sharp_face``, ``sharp_edge``) give exactly what Blender's per-element properties give
(``MeshVertex.co``, ``MeshLoop.vertex_index``, ``MeshLoopTriangle.vertices``,
``MeshPolygon.use_smooth``, ``MeshEdge.use_edge_sharp``), with the flags set, never set, and
stored on another domain than Blender's own."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import export  # noqa: E402
from tests.addon_support import blank  # noqa: E402

__all__ = ["blank"]


def _property(collection, name, dtype, width=1):
    out = np.empty(len(collection) * width, dtype)
    collection.foreach_get(name, out)
    return out.reshape(-1, width) if width > 1 else out


def _meshes():
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    cube = bpy.context.active_object.data          # flat: every face has sharp_face set
    bpy.ops.mesh.primitive_uv_sphere_add(segments=12, ring_count=6)
    bpy.ops.object.shade_smooth()
    smooth = bpy.context.active_object.data        # no sharp_face or sharp_edge attribute
    bpy.ops.mesh.primitive_monkey_add()
    mixed = bpy.context.active_object.data
    mixed.polygons.foreach_set("use_smooth", (np.arange(len(mixed.polygons)) % 3 == 0))
    mixed.edges.foreach_set("use_edge_sharp", (np.arange(len(mixed.edges)) % 5 == 0))
    mixed.vertices[7].co = (1e-30, -0.0, 3.5)
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)
    odd = bpy.context.active_object.data           # a "sharp_face" attribute on the vertices
    odd.attributes.new("sharp_face", "BOOLEAN", "POINT").data.foreach_set(
        "value", np.arange(len(odd.vertices)) % 2 == 0)
    return [cube, smooth, mixed, odd]


def test_attribute_reads_are_blenders_properties(blank):
    meshes = _meshes()
    assert "sharp_face" not in meshes[1].attributes and "sharp_edge" in meshes[2].attributes
    for mesh in meshes:
        mesh.calc_loop_triangles()
        positions = _property(mesh.vertices, "co", np.float32, 3)
        assert export.vertex_positions(mesh).tobytes() == positions.tobytes()
        corners = _property(mesh.loops, "vertex_index", np.int32)
        assert export.corner_vertices(mesh).tobytes() == corners.tobytes()
        loops = _property(mesh.loop_triangles, "loops", np.int32, 3)
        np.testing.assert_array_equal(corners[loops], _property(mesh.loop_triangles, "vertices", np.int32, 3))
        np.testing.assert_array_equal(export.flat_shaded_faces(mesh), ~_property(mesh.polygons, "use_smooth", bool))
        np.testing.assert_array_equal(export.sharp_edge_flags(mesh), _property(mesh.edges, "use_edge_sharp", bool))
    assert export.flat_shaded_faces(meshes[0]).all() and not export.flat_shaded_faces(meshes[1]).any()
    assert 0 < export.sharp_edge_flags(meshes[2]).sum() < len(meshes[2].edges)


def _triangulated(mesh, quad_method="BEAUTY"):
    import bmesh
    work = bmesh.new()
    work.from_mesh(mesh)
    bmesh.ops.triangulate(work, faces=work.faces[:], quad_method=quad_method, ngon_method="BEAUTY")
    out = bpy.data.meshes.new(f"{mesh.name}_triangulated")
    work.to_mesh(out)
    work.free()
    return out


def test_all_triangle_meshes_made_from_their_faces_are_blenders_loop_triangles(blank):
    """Where every face is a triangle the loop triangles' corners and faces are made from the face
    order (export.loop_triangle_corners), not read: they must be exactly Blender's."""
    meshes = _meshes()
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3)
    meshes.append(bpy.context.active_object.data)                    # triangles as made
    meshes += [_triangulated(m, method) for m, method in zip(meshes[:4], ("BEAUTY", "FIXED", "ALTERNATE", "FIXED"))]
    seen = set()
    for mesh in meshes:
        mesh.calc_loop_triangles()
        loops = _property(mesh.loop_triangles, "loops", np.int32, 3)
        faces = _property(mesh.loop_triangles, "polygon_index", np.int32)
        made_loops, made_faces = export.loop_triangle_corners(mesh)
        assert made_loops.tobytes() == loops.tobytes() and made_faces.tobytes() == faces.tobytes()
        vertices = export.mesh_triangles(mesh)[1]
        assert vertices.tobytes() == _property(mesh.loop_triangles, "vertices", np.int32, 3).tobytes()
        seen.add(export.only_triangles(mesh))
    assert seen == {True, False}


def test_a_source_surface_with_corners_at_its_vertices_shades_alike(blank):
    """``checked_surface_mesh(corners=False)``: a smooth mesh's surface keeps its normals per vertex,
    and every triangle corner's normal, the checks and the shade points are the per-corner surface's."""
    from addon.shade_points import ShadePointBuilder
    meshes = _meshes()
    rng = np.random.default_rng(7)
    per_vertex = 0
    for mesh in meshes:
        matrix = np.diag([1.5, -0.5, 2.0, 1.0])
        matrix[:3, 3] = (0.25, -3.0, 1.0)
        whole, whole_check = export.checked_surface_mesh(mesh, matrix, None, 0.1)
        lean, lean_check = export.checked_surface_mesh(mesh, matrix, None, 0.1, corners=False)
        if lean.triangle_loops is lean.triangle_vertices:
            per_vertex += 1
            assert len(lean.loop_normals) == len(mesh.vertices) < len(whole.loop_normals)
        np.testing.assert_array_equal(lean_check.usable, whole_check.usable)
        assert (lean.loop_normals[lean.triangle_loops].tobytes()
                == whole.loop_normals[whole.triangle_loops].tobytes())
        triangle = np.repeat(rng.integers(0, whole.triangle_count, 40), rng.integers(1, 6, 40))
        barycentric = rng.dirichlet((1.0, 1.0, 1.0), len(triangle))
        a = ShadePointBuilder(whole).points(triangle, barycentric, np.arange(len(triangle)))
        b = ShadePointBuilder(lean).points(triangle, barycentric, np.arange(len(triangle)))
        for field in ("position", "normal", "surface_position", "geometric_normal", "barycentric"):
            assert getattr(a, field).tobytes() == getattr(b, field).tobytes(), field
    assert per_vertex == 1   # the smooth sphere (POINT domain); the others shade per corner or face
