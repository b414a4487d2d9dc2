"""Blender data -> numpy: occluders from the evaluated depsgraph, target meshes as SurfaceMesh.

Everything is read with ``foreach_get``; the only Python loops are over objects and instances.

Occluders are what Cycles renders as surfaces: every instance in ``depsgraph.object_instances``
whose geometry is a mesh.  Curves with a bevel or extrusion, text, surfaces, metaballs and
geometry-nodes output all appear there as MESH instances (verified with bpy 5.0.1: a text object
is listed once as FONT, which carries no triangles, and once as the MESH it evaluates to), so
taking the MESH instances counts each surface once.  An instance is skipped when its object is
hidden from render (``hide_render``, or every collection that holds it is disabled in renders)
or casts no shadow (``visible_shadow`` off), or when the depsgraph says not to draw the object
itself (``show_self``, e.g. a particle emitter).  Objects hidden in the viewport (or in an
excluded collection) are not in the viewport depsgraph, so they do not occlude.

Cycles bakes what it renders: modifiers at their render settings.  :func:`render_evaluation`
switches the scene to those settings while the bake reads its geometry, then restores them.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import mesh_checks
from ..margins import UVTopology
from ..selected_to_active import CageMesh
from ..shade_points import SurfaceMesh, cycles_normal_domain, cycles_shading_normals
from ..tangent_space import TangentSpace

# Modifiers with separate viewport and render levels.  Cycles' bake uses the render ones
# (verified: with levels 0 and render levels 3 its NORMAL bake shows the subdivided surface).
_LEVEL_MODIFIERS = ("SUBSURF", "MULTIRES")
PREVIEW_TAG = "silhouette_bake_preview"  # what addon/blender/preview.py tags its stand-ins with


@contextlib.contextmanager
def render_evaluation(scene):
    """Evaluate as a render would, for the duration: modifiers enabled for render (and not only
    in the viewport), Subdivision/Multires at their render levels, curves and metaballs at
    their render resolution, Simplify at its render value.  Every change is undone on exit;
    yields whether anything had to change (then the depsgraph must be re-evaluated)."""
    changes = []

    def swap(owner, attribute, value):
        if getattr(owner, attribute) != value:
            changes.append((owner, attribute, getattr(owner, attribute)))
            setattr(owner, attribute, value)

    try:
        for ob in scene.objects:
            for modifier in ob.modifiers:
                swap(modifier, "show_viewport", modifier.show_render)
                if modifier.type in _LEVEL_MODIFIERS:
                    swap(modifier, "levels", modifier.render_levels)
            data = ob.data
            if ob.type in ("CURVE", "SURFACE", "FONT") and data is not None and data.render_resolution_u:
                swap(data, "resolution_u", data.render_resolution_u)
                if ob.type == "SURFACE" and data.render_resolution_v:
                    swap(data, "resolution_v", data.render_resolution_v)
            if ob.type == "META" and data is not None:
                swap(data, "resolution", data.render_resolution)
        render = scene.render
        if render.use_simplify:
            swap(render, "simplify_subdivision", render.simplify_subdivision_render)
        yield bool(changes)
    finally:
        for owner, attribute, value in reversed(changes):
            setattr(owner, attribute, value)


def _read(collection, name: str, count: int, dtype, width: int = 1) -> np.ndarray:
    out = np.empty(count * width, dtype)
    if count:
        collection.foreach_get(name, out)
    return out.reshape(-1, width) if width > 1 else out


def _attribute(mesh, name: str, domain: str, data_type: str):
    """``mesh``'s attribute ``name`` if it is stored on ``domain`` as ``data_type``, else None."""
    attribute = mesh.attributes.get(name)
    if attribute is None or attribute.domain != domain or attribute.data_type != data_type:
        return None
    return attribute


def vertex_positions(mesh) -> np.ndarray:
    """(N, 3) float32 object-space vertex positions.  Read from the ``position`` attribute (Blender
    4 and later) where it is one: a copy of its array, where ``Mesh.vertices`` reads them one by one
    (a sculpt's millions take a large share of its export); the same floats either way."""
    attribute = _attribute(mesh, "position", "POINT", "FLOAT_VECTOR")
    collection, name = (mesh.vertices, "co") if attribute is None else (attribute.data, "vector")
    return _read(collection, name, len(mesh.vertices), np.float32, 3)


def corner_vertices(mesh) -> np.ndarray:
    """(L,) int32: each face corner's vertex (``MeshLoop.vertex_index``), from the ``.corner_vert``
    attribute that holds them in Blender 4 and later, as :func:`vertex_positions` does."""
    attribute = _attribute(mesh, ".corner_vert", "CORNER", "INT")
    collection, name = (mesh.loops, "vertex_index") if attribute is None else (attribute.data, "value")
    return _read(collection, name, len(mesh.loops), np.int32)


def _flag_attribute(mesh, name: str, domain: str, count: int) -> np.ndarray | None:
    """(count,) bool: the boolean attribute ``name`` of ``mesh``; all False where it is missing (no
    element has the flag: Blender 4 and later, which the add-on needs, reads the flags so); None
    where it is stored otherwise (Blender's own property then converts it)."""
    found = mesh.attributes.get(name)
    if found is None:
        return np.zeros(count, bool)
    attribute = _attribute(mesh, name, domain, "BOOLEAN")
    return None if attribute is None else _read(attribute.data, "value", count, bool)


def flat_shaded_faces(mesh) -> np.ndarray:
    """(F,) bool: ``not MeshPolygon.use_smooth`` of each face, from the ``sharp_face`` attribute."""
    flat = _flag_attribute(mesh, "sharp_face", "FACE", len(mesh.polygons))
    return ~_read(mesh.polygons, "use_smooth", len(mesh.polygons), bool) if flat is None else flat


def sharp_edge_flags(mesh) -> np.ndarray:
    """(E,) bool: ``MeshEdge.use_edge_sharp`` of each edge, from the ``sharp_edge`` attribute."""
    sharp = _flag_attribute(mesh, "sharp_edge", "EDGE", len(mesh.edges))
    return _read(mesh.edges, "use_edge_sharp", len(mesh.edges), bool) if sharp is None else sharp


def only_triangles(mesh) -> bool:
    """Whether every face of ``mesh`` is a triangle (a sculpt, a scan): as many loop triangles as
    faces (each face of n corners makes n - 2 of them), after ``calc_loop_triangles``."""
    return len(mesh.polygons) == len(mesh.loop_triangles)


def loop_triangle_corners(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(T, 3) int32 corners (``MeshLoopTriangle.loops``) and (T,) int32 faces (``polygon_index``)
    of a mesh's loop triangles, after ``calc_loop_triangles``.  Where every face is a triangle,
    Blender's loop triangle i is face i with its corners in order (its tessellation keeps a
    triangle as it is, and faces' corners are consecutive from 0), so they are made here instead
    of read one by one (a sculpt's millions: about 0.3 s)."""
    n_t = len(mesh.loop_triangles)
    if only_triangles(mesh):
        return np.arange(3 * n_t, dtype=np.int32).reshape(-1, 3), np.arange(n_t, dtype=np.int32)
    return (_read(mesh.loop_triangles, "loops", n_t, np.int32, 3),
            _read(mesh.loop_triangles, "polygon_index", n_t, np.int32))


def mesh_triangles(mesh) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float32 object-space positions and (T, 3) int32 vertex indices of a mesh's loop
    triangles (computed here if the mesh has none yet)."""
    mesh.calc_loop_triangles()
    if only_triangles(mesh):   # the corners' vertices in order (loop_triangle_corners)
        tri = corner_vertices(mesh).reshape(-1, 3)
    else:
        tri = _read(mesh.loop_triangles, "vertices", len(mesh.loop_triangles), np.int32, 3)
    return vertex_positions(mesh), tri


def triangle_count(mesh) -> int:
    """Loop triangles of a mesh without computing them: sum of (corners - 2) over its faces."""
    totals = _read(mesh.polygons, "loop_total", len(mesh.polygons), np.int32)
    return int(np.maximum(totals - 2, 0).sum())


def _transform(co: np.ndarray, matrix) -> np.ndarray:
    m = np.asarray(matrix, dtype=np.float64)
    return co.astype(np.float64) @ m[:3, :3].T + m[:3, 3]


@dataclass
class Occluders:
    """The occluding geometry of a scene in world space (one triangle soup)."""

    vertices: np.ndarray | None          # (N, 3) float64, None when only counted
    triangles: np.ndarray | None         # (M, 3) int64
    objects: list[str] = field(default_factory=list)   # names of the objects that occlude
    instances: int = 0
    triangle_total: int = 0
    skipped: list[str] = field(default_factory=list)   # names of mesh objects left out, with why
    extent: float = 0.0                  # diagonal of the occluders' world bounds (from bound boxes)
    pieces: list = field(default_factory=list)         # OccluderPiece per instance, in soup order
    #: Triangles that cannot be used, left out (mesh_checks.GeometryDefect, one per object).
    defects: list = field(default_factory=list)
    #: Where the scene's precision ends (the occluders' vertices and those given as ``also``).
    precision: mesh_checks.PrecisionLimit = field(default_factory=mesh_checks.PrecisionLimit)
    #: {name: axes} of occluding objects scaled 0 on some axis (see :func:`flat_axes`).
    flattened: dict = field(default_factory=dict)


@dataclass
class OccluderPiece:
    """One instance in the occluder soup: whose mesh it is (the original object's name), its
    materials by slot, and its triangles ``[start, start + count)`` of the soup; ``kept`` the
    mesh's loop triangle of each of them where some were left out as unusable (None: all, in order)."""

    object_name: str
    matrix_world: np.ndarray
    start: int
    count: int
    materials: tuple = ()
    kept: np.ndarray | None = None

    def loop_triangles(self, rows: np.ndarray) -> np.ndarray:
        """The mesh's loop triangles of the soup's ``rows`` (within this piece)."""
        local = np.asarray(rows, np.int64) - self.start
        return local if self.kept is None else self.kept[local]


def flat_axes(matrix_world) -> str:
    """The axes ("X", "YZ", ...) an object's matrix scales to 0 ("" when it has an inverse)."""
    linear = np.asarray(matrix_world, dtype=np.float64)[:3, :3]
    if np.linalg.det(linear) != 0.0:
        return ""
    return "".join(axis for axis, column in zip("XYZ", linear.T) if not np.any(column)) or "some axis"


def render_visible_objects(view_layer) -> set[str]:
    """Names of the objects some render-enabled, not excluded collection path reaches."""
    names: set[str] = set()

    def visit(layer_collection) -> None:
        if layer_collection.exclude or layer_collection.collection.hide_render:
            return
        names.update(ob.name for ob in layer_collection.collection.objects)
        for child in layer_collection.children:
            visit(child)

    visit(view_layer.layer_collection)
    return names


def _instance_skip_reason(inst, renderable: set[str] | None, hidden=frozenset(), shown=frozenset()) -> str | None:
    ob = inst.object
    name = ob.original.name
    if name in hidden:
        return "hidden by the bake (selected to active)"
    if name in shown and not inst.is_instance:
        # A selected-to-active source renders for the bake even if hidden from render (as in Cycles).
        return None if ob.visible_shadow else "shadow visibility off"
    if ob.hide_render:
        return "hidden from render"
    if renderable is not None and not inst.is_instance and ob.original.name not in renderable:
        return "its collections are disabled in renders"
    if not ob.visible_shadow:
        return "shadow visibility off"
    if not inst.is_instance and not inst.show_self:
        return "not rendered itself (instancer)"
    return None


def collect_occluders(depsgraph, arrays: bool = True, hidden=frozenset(), shown=frozenset(), also=()) -> Occluders:
    """Occluders of the evaluated ``depsgraph``; with ``arrays=False`` only names and counts (for
    the plan: no vertex is read).  Objects named in ``hidden`` do not occlude (a selected-to-active
    bake's target and cage); those in ``shown`` occlude even when hidden from render (its sources).

    With arrays, triangles that cannot be used (``addon/mesh_checks.py``: non-finite corners, or
    corners beyond the precision of the scene made of the occluders and the vertex arrays in
    ``also``, e.g. the targets') are left out and listed in ``defects``."""
    result = Occluders(None, None)
    renderable = render_visible_objects(depsgraph.view_layer)
    pieces_v, pieces_t, labels = [], [], []
    cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    counts: dict[int, int] = {}
    offset = 0
    seen, skipped = set(), {}
    lo = hi = None
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type != "MESH" or PREVIEW_TAG in ob.original:  # a preview's stand-in is not part of the scene
            continue
        label = (inst.parent.name if inst.is_instance and inst.parent is not None else ob.name)
        reason = _instance_skip_reason(inst, renderable, hidden, shown)
        if reason is not None:
            skipped.setdefault(label, reason)
            continue
        mesh = ob.data
        key = mesh.as_pointer()
        if arrays:
            if key not in cache:
                cache[key] = mesh_triangles(mesh)
            co, tri = cache[key]
            if len(tri) == 0:
                continue
            pieces_v.append(_transform(co, inst.matrix_world))
            pieces_t.append(tri.astype(np.int64))
            labels.append(label)
            count = len(tri)
        else:
            if key not in counts:
                counts[key] = triangle_count(mesh)
            count = counts[key]
            if count == 0:
                continue
        materials = tuple(None if slot.material is None else slot.material.original for slot in ob.material_slots)
        result.pieces.append(OccluderPiece(ob.original.name, np.array(inst.matrix_world), result.triangle_total, count,
                                           materials))
        result.instances += 1
        result.triangle_total += count
        if flat_axes(inst.matrix_world):
            result.flattened.setdefault(label, flat_axes(inst.matrix_world))
        corners = _transform(np.array(ob.bound_box, np.float64), inst.matrix_world)
        lo = corners.min(axis=0) if lo is None else np.minimum(lo, corners.min(axis=0))
        hi = corners.max(axis=0) if hi is None else np.maximum(hi, corners.max(axis=0))
        if label not in seen:
            seen.add(label)
            result.objects.append(label)
    result.skipped = [f"{name} ({why})" for name, why in skipped.items() if name not in seen]
    if lo is not None:
        result.extent = float(np.linalg.norm(hi - lo))
    if arrays:
        result.precision = mesh_checks.precision_limit(pieces_v + list(also))
        defects: dict = {}
        for index, (vertices, triangles, label) in enumerate(zip(pieces_v, pieces_t, labels)):
            check = mesh_checks.check_triangles(vertices, triangles, result.precision)
            mesh_checks.merge_defect(defects, label, "occluder", check)
            if check.left_out:
                pieces_t[index] = triangles[check.usable]
                result.triangle_total -= check.left_out
                result.pieces[index].kept = np.flatnonzero(check.usable)
        result.defects = list(defects.values())
        if result.defects:  # the bounds of what is left (a stray vertex made the bound boxes huge)
            used = [v[np.unique(t)] for v, t in zip(pieces_v, pieces_t) if len(t)]
            if used:
                corners = np.concatenate(used)
                result.extent = float(np.linalg.norm(corners.max(axis=0) - corners.min(axis=0)))
        start = 0
        for index, triangles in enumerate(pieces_t):
            pieces_t[index] = triangles + offset
            offset += len(pieces_v[index])
            result.pieces[index].start, result.pieces[index].count = start, len(triangles)
            start += len(triangles)
        result.vertices = np.concatenate(pieces_v) if pieces_v else np.zeros((0, 3))
        result.triangles = np.concatenate(pieces_t) if pieces_t else np.zeros((0, 3), np.int64)
        # Vertices of left-out triangles may be NaN or infinite, which the core refuses even unused.
        result.vertices = mesh_checks.finite_positions(result.vertices, mesh_checks.finite_vertices(result.vertices))
    return result


def world_vertices(obj, depsgraph) -> np.ndarray:
    """(N, 3) float64 world positions of ``obj``'s evaluated mesh (for the scene's precision)."""
    mesh = obj.evaluated_get(depsgraph).data
    return _transform(_read(mesh.vertices, "co", len(mesh.vertices), np.float32, 3), obj.matrix_world)


@contextlib.contextmanager
def evaluated_mesh(obj, depsgraph):
    """A temporary copy of ``obj``'s evaluated mesh (modifiers applied), freed on exit."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        yield mesh
    finally:
        evaluated.to_mesh_clear()


def uv_layer_name(mesh, wanted: str = "") -> str | None:
    """The UV map to bake through: ``wanted`` if given, else the active one; None if missing."""
    if wanted:
        return wanted if wanted in mesh.uv_layers else None
    active = mesh.uv_layers.active
    return active.name if active is not None else None


def terminator_offset(obj) -> float:
    """Object > Shading > Shadow Terminator > Geometry Offset (Cycles applies it to smooth
    triangles): on the Object since Blender 5.0, in its Cycles settings before."""
    value = getattr(obj, "shadow_terminator_geometry_offset", None)
    if value is None:
        value = getattr(getattr(obj, "cycles", None), "shadow_terminator_geometry_offset", 0.0)
    return float(value)


def surface_mesh(mesh, matrix_world, uv_map: str | None = None, terminator_offset: float = 0.0,
                 limit: mesh_checks.PrecisionLimit | None = None) -> SurfaceMesh:
    """A :class:`SurfaceMesh` (world space) of a mesh, with the normals Cycles shades it with, the
    UV map ``uv_map`` (None: no UVs) and the object's shadow-terminator geometry offset; triangles
    it cannot bake are marked (:func:`checked_surface_mesh`)."""
    return checked_surface_mesh(mesh, matrix_world, uv_map, terminator_offset, limit)[0]


def checked_surface_mesh(mesh, matrix_world, uv_map: str | None = None, terminator_offset: float = 0.0,
                         limit: mesh_checks.PrecisionLimit | None = None, corners: bool = True):
    """(:class:`SurfaceMesh`, ``mesh_checks.TriangleCheck``): the surface of :func:`surface_mesh`,
    with the triangles that cannot hold shade points (non-finite corners, corners beyond the
    precision ``limit`` of the scene, no area in world space) marked unusable, their vertices
    moved onto a usable one and non-finite normals zeroed (so nothing downstream meets a NaN).
    ``corners`` False: nothing is written to the mesh's corners (a selected-to-active source), so
    where it shades with vertex normals and no UV map is read its corners are its vertices (see
    SurfaceMesh's ``loop_normals``): the same normals without an array per corner."""
    mesh.calc_loop_triangles()
    n_v, n_l = len(mesh.vertices), len(mesh.loops)
    co = vertex_positions(mesh)
    tri_l, tri_p = loop_triangle_corners(mesh)
    loop_v = corner_vertices(mesh)
    tri_v = loop_v[tri_l]   # what MeshLoopTriangle.vertices reads: its corners' vertices
    vertex_normals = _read(mesh.vertex_normals, "vector", n_v, np.float32, 3)
    sharp_faces, sharp_edges = flat_shaded_faces(mesh), sharp_edge_flags(mesh)
    custom = mesh.attributes.get("custom_normal")
    if custom is not None:
        domain = cycles_normal_domain(custom.domain, sharp_faces, sharp_edges)
    elif getattr(mesh, "has_custom_normals", False):
        domain = "CORNER"  # Blender before 5.0 keeps custom normals outside the attributes
    else:
        domain = cycles_normal_domain(None, sharp_faces, sharp_edges)
    # Smooth meshes (a sculpt) shade with vertex normals: Blender then need not compute corner normals.
    corner_normals = None if domain == "POINT" else _read(mesh.corner_normals, "vector", n_l, np.float32, 3)
    per_vertex = not corners and domain == "POINT" and uv_map is None
    if per_vertex:   # one int64 array for both, which SurfaceMesh keeps as one
        tri_v = tri_l = tri_v.astype(np.int64)
    loop_normals, flat = cycles_shading_normals(domain, None if per_vertex else loop_v, vertex_normals,
                                                corner_normals, tri_p, sharp_faces)
    uvs = None
    if uv_map is not None:
        uvs = _read(mesh.uv_layers[uv_map].data, "uv", n_l, np.float32, 2)
    limit = limit or mesh_checks.PrecisionLimit()
    world = _transform(co, matrix_world)
    check = mesh_checks.check_triangles(world, tri_v, limit, need_area=True)
    if uvs is not None:
        bad_uv = ~np.all(np.isfinite(uvs), axis=1)
        if bad_uv.any():
            check = mesh_checks.also_unusable(check, bad_uv[tri_l].any(axis=1), mesh_checks.NO_UV)
            uvs = np.where(bad_uv[:, None], np.float32(0.0), uvs)
    placeable = mesh_checks.finite_vertices(world) & ~limit.beyond(world)
    surface = SurfaceMesh.from_object_space(mesh_checks.finite_positions(co, placeable), tri_v, tri_l,
                                            mesh_checks.finite_normals(loop_normals), np.array(matrix_world),
                                            loop_uvs=uvs, triangle_polygons=tri_p, triangle_flat=flat,
                                            terminator_offset=terminator_offset, triangle_usable=check.usable)
    return surface, check


def cage_mesh(mesh, matrix_world) -> CageMesh:
    """What a selected-to-active bake's rays need of a target or cage mesh (object space; non-finite
    normals zeroed: the rays then fall back to the face's normal or miss, see selected_to_active).
    Smooth faces extrude along the normals of the mesh split at its sharp edges and flat faces, as
    Cycles' do: Blender's corner normals, unless custom normals replace them."""
    mesh.calc_loop_triangles()
    n_v, n_l, n_t, n_f = len(mesh.vertices), len(mesh.loops), len(mesh.loop_triangles), len(mesh.polygons)
    custom = mesh.attributes.get("custom_normal") is not None or getattr(mesh, "has_custom_normals", False)
    corner_normals = triangle_loops = None
    if not custom:
        corner_normals = mesh_checks.finite_normals(_read(mesh.corner_normals, "vector", n_l, np.float32, 3))
        triangle_loops = _read(mesh.loop_triangles, "loops", n_t, np.int32, 3)
    return CageMesh(positions=_read(mesh.vertices, "co", n_v, np.float32, 3),
                    vertex_normals=mesh_checks.finite_normals(_read(mesh.vertex_normals, "vector", n_v, np.float32, 3)),
                    triangle_vertices=_read(mesh.loop_triangles, "vertices", n_t, np.int32, 3),
                    triangle_polygons=_read(mesh.loop_triangles, "polygon_index", n_t, np.int32),
                    polygon_normals=mesh_checks.finite_normals(_read(mesh.polygon_normals, "vector", n_f, np.float32,
                                                                     3)),
                    polygon_smooth=_read(mesh.polygons, "use_smooth", n_f, bool),
                    matrix_world=np.array(matrix_world), corner_normals=corner_normals, triangle_loops=triangle_loops)


def tangent_space(mesh, matrix_world, uv_map: str) -> TangentSpace:
    """Blender's tangent space of a mesh for a UV map (``Mesh.calc_tangents``: MikkTSpace);
    ValueError where Blender cannot compute it (faces with more than four corners)."""
    try:
        mesh.calc_tangents(uvmap=uv_map)
    except RuntimeError as error:
        raise ValueError(f"Blender cannot compute its tangent space for UV map '{uv_map}': "
                         f"{str(error).replace('Error: ', '').strip()}; triangulate faces with more than four "
                         "corners (Triangulate modifier) or bake in world or object space") from None
    mesh.calc_loop_triangles()
    n_l, n_t, n_f = len(mesh.loops), len(mesh.loop_triangles), len(mesh.polygons)
    return TangentSpace(loop_tangents=_read(mesh.loops, "tangent", n_l, np.float32, 3),
                        loop_signs=_read(mesh.loops, "bitangent_sign", n_l, np.float32),
                        loop_normals=_read(mesh.corner_normals, "vector", n_l, np.float32, 3),
                        polygon_normals=_read(mesh.polygon_normals, "vector", n_f, np.float32, 3),
                        polygon_smooth=_read(mesh.polygons, "use_smooth", n_f, bool),
                        triangle_loops=_read(mesh.loop_triangles, "loops", n_t, np.int32, 3),
                        triangle_polygons=_read(mesh.loop_triangles, "polygon_index", n_t, np.int32),
                        matrix_world=np.array(matrix_world))


def triangle_materials(mesh) -> np.ndarray:
    """(T,) material slot index of each loop triangle."""
    mesh.calc_loop_triangles()
    tri_p = _read(mesh.loop_triangles, "polygon_index", len(mesh.loop_triangles), np.int32)
    material = _read(mesh.polygons, "material_index", len(mesh.polygons), np.int32)
    return material[tri_p] if len(material) else np.zeros(len(tri_p), np.int32)


def triangle_uvs(mesh, uv_map: str) -> np.ndarray:
    """(T, 3, 2) UVs of each loop triangle's corners."""
    mesh.calc_loop_triangles()
    uv = _read(mesh.uv_layers[uv_map].data, "uv", len(mesh.loops), np.float32, 2).astype(np.float64)
    return uv[_read(mesh.loop_triangles, "loops", len(mesh.loop_triangles), np.int32, 3)]


def uv_topology(mesh, uv_map: str) -> UVTopology:
    """What the adjacent-faces margin needs of a mesh (``addon/margins.py``): its polygons' corners,
    their UVs in ``uv_map`` and each corner's mesh edge."""
    n_f, n_l = len(mesh.polygons), len(mesh.loops)
    return UVTopology(polygon_start=_read(mesh.polygons, "loop_start", n_f, np.int32),
                      polygon_size=_read(mesh.polygons, "loop_total", n_f, np.int32),
                      loop_uvs=_read(mesh.uv_layers[uv_map].data, "uv", n_l, np.float32, 2),
                      loop_edges=_read(mesh.loops, "edge_index", n_l, np.int32))


def uv_areas(mesh, uv_map: str) -> np.ndarray:
    """(T,) UV area of each loop triangle: with the image size, an estimate of its texels."""
    mesh.calc_loop_triangles()
    uv = _read(mesh.uv_layers[uv_map].data, "uv", len(mesh.loops), np.float32, 2).astype(np.float64)
    tri_l = _read(mesh.loop_triangles, "loops", len(mesh.loop_triangles), np.int32, 3)
    t = uv[tri_l]
    a, b = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    with np.errstate(invalid="ignore", over="ignore"):
        area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    return np.where(np.isfinite(area), area, 0.0)  # NaN UVs cover nothing (mesh_checks.NO_UV)


def selected_mesh_objects(view_layer) -> list:
    """Selected mesh objects of a view layer, the active one first."""
    active = view_layer.objects.active
    chosen = [ob for ob in view_layer.objects if ob.type == "MESH" and ob.select_get(view_layer=view_layer)]
    chosen.sort(key=lambda ob: (ob != active, ob.name))
    return chosen


def resolve_targets(view_layer, targets=None) -> list:
    """Target objects: ``targets`` (objects or names) or the selected mesh objects.

    Raises ValueError naming what is wrong (nothing selected, an unknown name, not a mesh)."""
    if targets is None:
        chosen = selected_mesh_objects(view_layer)
        if not chosen:
            raise ValueError("no mesh selected: select the mesh objects to bake (or name them)")
        return chosen
    out = []
    for item in ([targets] if isinstance(targets, (str, bpy.types.Object)) else targets):
        ob = bpy.data.objects.get(item) if isinstance(item, str) else item
        if ob is None:
            raise ValueError(f"no object named {item!r}")
        if ob.type != "MESH":
            raise ValueError(f"{ob.name!r} is a {ob.type.lower()} object; only meshes can be baked into")
        if ob not in out:
            out.append(ob)
    if not out:
        raise ValueError("no mesh selected: the list of target objects is empty")
    return out
