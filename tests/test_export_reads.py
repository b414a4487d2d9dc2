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
