"""The defect corpus of tests/test_defect_corpus.py: small scenes built from Blender primitives, each
with one defect that studio meshes carry (issue 23), and what a bake of it must do.

Every scene has a white world, a ground plane and something over it, so that AO varies; the defect
sits in the occluder, in the target, or both.  ``DefectCase`` says which object is baked, into what,
and what the reference is:

- ``"cycles"``: Cycles bakes it; ours must match Cycles (AO within the usual tolerance over its
  noise) on every texel or corner both bake.  Texels Cycles bakes and ours leaves out are allowed
  only where ``left_out`` says (triangles the bake reports as unusable), and the plan must say so
  (``lines``).
- ``"enclosed"``: the closed form: a target inside a closed object sees nothing, AO = 0.
- ``"error"``: the bake cannot be made; one line that names the object and the defect (``lines``),
  from the CLI (exit 1 or 2) and from the Python API (``BakeError``).

Builders take the ``bpy`` module and build into the open (empty) file.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

GROUND_SIZE = 4.0


@dataclass(frozen=True)
class DefectCase:
    name: str
    build: Callable                   # (bpy) -> None
    target: str = "Ground"
    kind: str = "IMAGE"               # IMAGE or VERTEX
    reference: str = "cycles"         # cycles, enclosed or error
    lines: tuple[str, ...] = ()       # text the plan's lines (or the error) must contain
    #: (Cycles' POSITION bake (H, W, 4)) -> texels it bakes that ours may leave out (None: none)
    left_out: Callable | None = None
    #: texels ours may bake where Cycles' rays miss (selected to active): (H, W) bool, from the case
    extra: Callable | None = None
    #: "wound": leave the texels or vertices of smooth faces wound against their normals out of the
    #: comparison (the plan notes them; Cycles bakes them otherwise)
    skip: str | None = None
    selected_to_active: dict | None = None
    uv_map: str = "UVMap"
    #: the largest difference from Cycles allowed at any one texel or vertex (None: only the RMSE)
    worst: float | None = None


# --------------------------------------------------------------------------- building blocks

def white_world(bpy):
    world = bpy.data.worlds.new("World")
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    background.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    world.light_settings.distance = 1000.0
    bpy.context.scene.world = world


def add(bpy, operator, name, **kwargs):
    operator(**kwargs)
    obj = bpy.context.active_object
    obj.name = name
    obj.data.name = name
    return obj


def ground(bpy, name="Ground", subdivisions=0, size=GROUND_SIZE, location=(0.0, 0.0, 0.0)):
    if subdivisions:
        return add(bpy, bpy.ops.mesh.primitive_grid_add, name, x_subdivisions=subdivisions,
                   y_subdivisions=subdivisions, size=size, location=location)
    return add(bpy, bpy.ops.mesh.primitive_plane_add, name, size=size, location=location)


def cube(bpy, name="Cube", size=1.0, location=(0.2, -0.1, 0.9)):
    return add(bpy, bpy.ops.mesh.primitive_cube_add, name, size=size, location=location)


def mesh_object(bpy, name, vertices, faces, uvs=None, edges=()):
    """An object from raw vertices and faces (nothing merged or validated), with per-corner UVs."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in vertices], list(edges), [tuple(f) for f in faces])
    if uvs is not None:
        layer = mesh.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", np.asarray(uvs, np.float32).ravel())
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def set_vertex(obj, index, value):
    obj.data.vertices[index].co = (value, value, value)
    obj.data.update()


def colour_attribute(obj):
    obj.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    obj.data.color_attributes.active_color = obj.data.color_attributes["Col"]


def selected(bpy, active, *others):
    bpy.ops.object.select_all(action="DESELECT")
    for ob in (active, *others):
        ob.select_set(True)
    bpy.context.view_layer.objects.active = active


def unwrap(bpy, obj):
    selected(bpy, obj)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=0.02)
    bpy.ops.object.mode_set(mode="OBJECT")


def far(position: np.ndarray) -> np.ndarray:
    """Texels of a Cycles POSITION bake that lie on a triangle with a non-finite or far-flung corner."""
    xyz = position[..., :3]
    with np.errstate(invalid="ignore"):
        return (position[..., 3] > 0) & (~np.all(np.isfinite(xyz), axis=-1) | (np.abs(xyz).max(axis=-1) > 1e3))


# --------------------------------------------------------------------------- the cases

def _occluder_corner(value):
    def build(bpy):
        ground(bpy)
        set_vertex(cube(bpy), 4, value)
    return build


def _far_scene(offset, scale):
    def build(bpy):
        ground(bpy, size=GROUND_SIZE * scale, location=(offset, offset, offset))
        cube(bpy, size=scale, location=(offset + 0.2 * scale, offset - 0.1 * scale, offset + 0.9 * scale))
    return build


def _target_corner(value):
    def build(bpy):
        set_vertex(ground(bpy, subdivisions=4), 6, value)
        cube(bpy)
    return build


def _zero_area_faces(bpy):
    """The ground as two triangles and a third whose corners lie on one line (its UVs are not), and a
    cube with a collapsed face (two of its corners welded onto one spot)."""
    vertices = [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0), (0.5, 0.5, 0), (1.0, 1.0, 0), (1.5, 1.5, 0)]
    faces = [(0, 1, 2), (0, 2, 3), (4, 5, 6)]
    uvs = [(0, 0), (0.6, 0), (0.6, 0.6), (0, 0), (0.6, 0.6), (0, 0.6), (0.7, 0.7), (1, 0.7), (0.85, 1)]
    mesh_object(bpy, "Ground", vertices, faces, uvs)
    box = cube(bpy)
    box.data.vertices[1].co = box.data.vertices[0].co  # the face between them collapses to a triangle
    box.data.update()


def _slivers(bpy):
    """A ground fan of 64 needles (aspect ratio about 500) and a cube above it."""
    angles = np.linspace(0.0, 2 * math.pi, 65)[:-1]
    ring = np.stack([2 * np.cos(angles), 2 * np.sin(angles), np.zeros(64)], axis=1)
    vertices = np.vstack([[0, 0, 0], ring])
    faces = [(0, 1 + i, 1 + (i + 1) % 64) for i in range(64)]
    uvs = [(0.5 + 0.24 * v[0], 0.5 + 0.24 * v[1]) for f in faces for v in vertices[list(f)]]
    mesh_object(bpy, "Ground", vertices, faces, uvs)
    add(bpy, bpy.ops.mesh.primitive_cylinder_add, "Needle", vertices=6, radius=0.004, depth=1.6,
        location=(0.3, 0.2, 0.9), rotation=(0.0, 1.2, 0.4))
    cube(bpy, size=0.6, location=(-0.6, 0.3, 0.6))


def _duplicates(bpy):
    """A cube whose every face is there twice (coincident, one of each pair flipped), over a ground
    whose second triangle is there twice too (the same UVs: the later one wins, as in Cycles)."""
    ground_object = ground(bpy)
    vertices = [v.co[:] for v in ground_object.data.vertices]
    faces = [tuple(p.vertices) for p in ground_object.data.polygons]
    bpy.data.objects.remove(ground_object)
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    mesh_object(bpy, "Ground", vertices, faces + [faces[0]], uv + uv)
    box = cube(bpy)
    vertices = [v.co[:] for v in box.data.vertices]
    faces = [tuple(p.vertices) for p in box.data.polygons]
    location = box.location[:]
    bpy.data.objects.remove(box)
    doubled = mesh_object(bpy, "Cube", vertices, faces + [f[::-1] for f in faces])
    doubled.location = location


def _folded_flap(bpy):
    """Selected to active: a UV sphere (the source) over a ground, baked into an icosphere (the
    target) that carries a flap of two back-to-back triangles (what a decimation leaves in a fold):
    the flap's corners have zero smooth normals."""
    ground(bpy, location=(0, 0, -1.05))
    sphere = add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, "High", radius=1.0, segments=32, ring_count=16)
    sphere.data.shade_smooth()
    ico = add(bpy, bpy.ops.mesh.primitive_ico_sphere_add, "Ico", radius=0.95, subdivisions=2)
    vertices = [v.co[:] for v in ico.data.vertices]
    faces = [tuple(p.vertices) for p in ico.data.polygons]
    bpy.data.objects.remove(ico)
    n = len(vertices)
    vertices += [(0.3, 0.0, 0.92), (0.0, 0.3, 0.92), (-0.3, -0.1, 0.92)]
    low = mesh_object(bpy, "Low", vertices, faces + [(n, n + 1, n + 2), (n, n + 2, n + 1)])
    unwrap(bpy, low)
    low.data.shade_smooth()
    selected(bpy, low, sphere)


def flap_texels(bpy, size):
    """(size, size) bool: the texels of the folded flap's two triangles on the low poly's UV map."""
    from addon.texels import rasterize_uv

    mesh = bpy.data.objects["Low"].data
    mesh.calc_loop_triangles()
    uv = np.array([d.uv[:] for d in mesh.uv_layers.active.data])
    flap = [t for t in mesh.loop_triangles if t.polygon_index >= len(mesh.polygons) - 2]
    samples = rasterize_uv(np.array([[uv[loop] for loop in t.loops] for t in flap]), size, size)
    mask = np.zeros(size * size, bool)
    mask[samples.pixel] = True
    return mask.reshape(size, size)


def _zero_normal_vertices(bpy):
    """A vertex bake of a mesh whose flap (two back-to-back triangles) has zero vertex normals."""
    ground(bpy)
    ico = add(bpy, bpy.ops.mesh.primitive_ico_sphere_add, "Ico", radius=0.5, subdivisions=1, location=(0, 0, 0.5))
    vertices = [(np.array(v.co[:]) + (0, 0, 0.5)).tolist() for v in ico.data.vertices]
    faces = [tuple(p.vertices) for p in ico.data.polygons]
    bpy.data.objects.remove(ico)
    n = len(vertices)
    vertices += [(0.2, 0.0, 1.1), (0.0, 0.2, 1.1), (-0.2, -0.1, 1.1)]
    target = mesh_object(bpy, "Target", vertices, faces + [(n, n + 1, n + 2), (n, n + 2, n + 1)])
    target.data.shade_smooth()
    colour_attribute(target)


def _flipped(bpy):
    """The ground and the cube with every face's winding reversed (normals pointing inwards/down)."""
    flip_ground = ground(bpy)
    box = cube(bpy)
    for obj in (flip_ground, box):
        selected(bpy, obj)
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.mesh.flip_normals()
        bpy.ops.object.mode_set(mode="OBJECT")


def _sharp_low_poly(bpy):
    """Selected to active onto a low poly with sharp edges: a 16-sided cylinder (smooth sides, flat caps,
    sharp rims) turned a little inside a 64-sided one shaded alike (its ends stick out), over the
    ground."""
    ground(bpy)
    for name, sides, turn in (("Low", 16, 0.3), ("High", 64, 0.45)):
        log = add(bpy, bpy.ops.mesh.primitive_cylinder_add, name, vertices=sides, radius=0.5, depth=2.0,
                  location=(0.1, 0.2, 0.7), rotation=(math.pi / 2, 0.0, turn))
        log.data.shade_smooth()
    for log in bpy.data.objects["Low"], bpy.data.objects["High"]:
        for polygon in log.data.polygons:
            polygon.use_smooth = len(polygon.vertices) == 4
        caps = {key for polygon in log.data.polygons if len(polygon.vertices) > 4 for key in polygon.edge_keys}
        for edge in log.data.edges:
            edge.use_edge_sharp = tuple(sorted(edge.vertices)) in caps
    selected(bpy, bpy.data.objects["Low"], bpy.data.objects["High"])


def _wound_against_neighbours(bpy):
    """A vertex bake of a smooth UV sphere on the ground with two of its faces wound the other way
    (flipped against their neighbours, so their smooth normals point against their winding)."""
    import bmesh

    ground(bpy)
    ball = add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, "Ball", radius=0.5, location=(0.0, 0.0, 0.7), segments=16,
               ring_count=8)
    ball.data.shade_smooth()
    mesh = bmesh.new()
    mesh.from_mesh(ball.data)
    quads = [face for face in mesh.faces if len(face.verts) == 4]
    for face in quads[3], quads[40]:  # two quads: four triangles
        face.normal_flip()
    mesh.to_mesh(ball.data)
    mesh.free()
    colour_attribute(ball)


def _custom_normals(bpy):
    """A vertex bake of a low-poly icosphere on the ground whose custom split normals are the true
    sphere's normals, and one corner's custom normal set to zero (Blender then uses its own)."""
    ground(bpy)
    ico = add(bpy, bpy.ops.mesh.primitive_ico_sphere_add, "Target", radius=0.5, subdivisions=1, location=(0, 0, 0.5))
    mesh = ico.data
    normals = []
    for loop in mesh.loops:
        co = np.array(mesh.vertices[loop.vertex_index].co[:])
        normals.append(tuple(co / np.linalg.norm(co)))
    normals[0] = (0.0, 0.0, 0.0)
    mesh.normals_split_custom_set(normals)
    colour_attribute(ico)


def _folded_and_self_intersecting(bpy):
    """Folded and self-intersecting faces: the ground is a quad folded along its diagonal (one corner
    lifted through the plane of the others, so its two triangles cross over), with a bow-tie quad
    (a self-intersecting polygon) and two interpenetrating boxes over it."""
    vertices = [(-2, -2, 0), (2, -2, 0), (2, 2, 0.6), (-2, 2, 0)]
    mesh_object(bpy, "Ground", vertices, [(0, 1, 2, 3)], [(0, 0), (1, 0), (1, 1), (0, 1)])
    mesh_object(bpy, "Bowtie", [(-1, -1, 1.2), (1, 1, 1.2), (1, -1, 1.0), (-1, 1, 1.0)], [(0, 1, 2, 3)])
    cube(bpy, size=0.8, location=(0.6, 0.6, 0.7))
    cube(bpy, "Cube.001", size=0.8, location=(0.9, 0.4, 0.9))


def _non_manifold(bpy):
    """A cube with a fin along one of its edges (three faces on that edge) and loose vertices and
    edges, baked per vertex (the loose vertices have no corner: Cycles and ours leave them 0)."""
    ground(bpy)
    vertices = [(x, y, z) for z in (0.3, 1.3) for y in (-0.5, 0.5) for x in (-0.5, 0.5)]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (1, 3, 7, 5), (3, 2, 6, 7), (2, 0, 4, 6)]
    vertices += [(1.2, -0.5, 1.9), (1.2, 0.5, 1.9), (1.5, 0.0, 0.2), (1.6, 0.1, 0.3), (-1.2, 0, 0.5)]
    faces += [(5, 7, 9, 8)]  # the fin on the edge 5-7
    target = mesh_object(bpy, "Target", vertices, faces, edges=[(10, 11)])
    colour_attribute(target)


def _scaled(scale, target_scale=(1.0, 1.0, 1.0)):
    def build(bpy):
        target = ground(bpy, subdivisions=3)
        target.scale = target_scale
        cube(bpy).scale = scale
    return build


def _pressed_box(bpy):
    """A cube pressed flat (scale 0 on Z) on the ground: its top and bottom lie on one another."""
    ground(bpy)
    box = cube(bpy, "Box", location=(0.2, -0.1, 0.5))
    box.scale = (1.0, 1.0, 0.0)


def _empty_occluder(bpy):
    """An empty mesh object and one whose modifier (Mask, empty group) leaves no faces, beside the
    ground and the cube: they occlude nothing."""
    ground(bpy)
    cube(bpy)
    mesh_object(bpy, "Empty", [], [])
    masked = cube(bpy, "Masked", location=(-1.0, 1.0, 0.6))
    masked.vertex_groups.new(name="None")
    masked.modifiers.new("Mask", "MASK").vertex_group = "None"


def _empty_target(bpy):
    ground(bpy)
    mesh_object(bpy, "Empty", [], [], uvs=[])
    selected(bpy, bpy.data.objects["Empty"])


def _masked_target(bpy):
    ground(bpy)
    masked = cube(bpy, "Masked")
    masked.vertex_groups.new(name="None")
    masked.modifiers.new("Mask", "MASK").vertex_group = "None"


def _uvs(kind):
    def build(bpy):
        target = ground(bpy, subdivisions=2)
        cube(bpy)
        uv = target.data.uv_layers.active.data
        values = np.array([d.uv[:] for d in uv])
        if kind == "outside":
            values = values * 1.6 - 0.3          # islands reach beyond [0, 1] on every side
        elif kind == "overlapping":
            values[:, 0] = np.where(values[:, 0] > 0.5, 1.0 - values[:, 0], values[:, 0])  # mirrored halves
        elif kind == "collapsed":
            values[:] = 0.37                     # every corner on one point: nothing to bake into
        elif kind == "zero area":
            values[: len(values) // 3] = 0.37    # a third of the corners on one point: triangles without UV area
        uv.foreach_set("uv", values.astype(np.float32).ravel())
    return build


def _missing_uvs(bpy):
    target = ground(bpy)
    target.data.uv_layers.remove(target.data.uv_layers[0])
    cube(bpy)


def _ngons(bpy):
    """The ground as one concave n-gon (a star of 16 corners) and a concave L-shaped slab over it."""
    angles = np.linspace(0.0, 2 * math.pi, 17)[:-1]
    radius = np.where(np.arange(16) % 2 == 0, 2.0, 0.8)
    star = np.stack([radius * np.cos(angles), radius * np.sin(angles), np.zeros(16)], axis=1)
    mesh_object(bpy, "Ground", star, [tuple(range(16))], [(0.5 + 0.24 * x, 0.5 + 0.24 * y) for x, y, _ in star])
    outline = [(0, 0), (1.4, 0), (1.4, 0.4), (0.4, 0.4), (0.4, 1.2), (0, 1.2)]
    bottom = [(x - 0.5, y - 0.5, 0.6) for x, y in outline]
    top = [(x - 0.5, y - 0.5, 0.9) for x, y in outline]
    sides = [(i, (i + 1) % 6, 6 + (i + 1) % 6, 6 + i) for i in range(6)]
    mesh_object(bpy, "Slab", bottom + top, [tuple(range(5, -1, -1)), tuple(range(6, 12))] + sides)


def _enclosed(bpy):
    """A target sphere inside a closed box (which the ground carries)."""
    ground(bpy)
    add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, "Target", radius=0.3, location=(0, 0, 0.6), segments=16,
        ring_count=8)
    box = cube(bpy, "Box", size=1.2, location=(0, 0, 0.6))
    box.data.update()


def _standing_ball(kind):
    """A smooth UV sphere standing on its pole on the ground: the pole vertex lies exactly in the
    ground's plane (a model's lowest foot vertex).  ``kind``: "vertex" or "texel" bakes the sphere;
    "selected to active" bakes a finer sphere standing there into it."""
    def build(bpy):
        ground(bpy)
        ball = add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, "Ball", radius=0.5, location=(0.3, 0.2, 0.5),
                   segments=16, ring_count=8)
        ball.data.shade_smooth()
        if kind == "vertex":
            colour_attribute(ball)
        if kind == "selected to active":
            high = add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, "High", radius=0.5, location=(0.3, 0.2, 0.5),
                       segments=48, ring_count=24)
            high.data.shade_smooth()
            selected(bpy, ball, high)
    return build


def _snap_to_ground(bpy, obj):
    """Transforms applied, and the vertices within 1e-6 of the ground's plane moved exactly into it."""
    selected(bpy, obj)
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    co = np.array([v.co[:] for v in obj.data.vertices])
    co[np.abs(co[:, 2]) < 1e-6, 2] = 0.0
    obj.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    obj.data.update()
    obj.data.shade_smooth()


def _lying_tori(kind):
    """A smooth torus (24 x 12 segments) lying on the ground, its lowest ring of vertices exactly in
    the ground's plane; ``kind`` "selected to active" bakes a finer one (48 x 24) lying in the same
    place into it."""
    def build(bpy):
        ground(bpy)
        rings = (("Ring", 24, 12), ("High", 48, 24)) if kind == "selected to active" else (("Ring", 24, 12),)
        for name, major, minor in rings:
            torus = add(bpy, bpy.ops.mesh.primitive_torus_add, name, major_segments=major, minor_segments=minor,
                        major_radius=0.8, minor_radius=0.25, location=(0.1, 0.2, 0.25))
            _snap_to_ground(bpy, torus)
        if kind == "selected to active":
            selected(bpy, bpy.data.objects["Ring"], bpy.data.objects["High"])
    return build


CASES = [
    DefectCase("an occluder corner at NaN", _occluder_corner(math.nan), lines=("'Cube'", "NaN coordinates")),
    DefectCase("an occluder corner at inf", _occluder_corner(math.inf), lines=("'Cube'", "infinite coordinates")),
    DefectCase("an occluder corner at 1e30", _occluder_corner(1e30), lines=("'Cube'", "beyond float precision")),
    DefectCase("an occluder corner at 1e10", _occluder_corner(1e10), lines=("'Cube'", "beyond float precision")),
    DefectCase("the scene 1e4 from the origin", _far_scene(1e4, 1.0)),
    DefectCase("the scene 1e4 times larger", _far_scene(0.0, 1e4)),
    DefectCase("a target corner at NaN", _target_corner(math.nan), lines=("'Ground'", "NaN coordinates"), left_out=far),
    DefectCase("a target corner at 1e30", _target_corner(1e30), lines=("'Ground'", "beyond float precision"),
               left_out=far),
    DefectCase("zero-area faces", _zero_area_faces, lines=("'Ground'", "1 of 3 triangles", "no area"),
               left_out=lambda position: (position[..., 3] > 0) & (position[..., 0] + position[..., 1] > 0.7)
               & (np.abs(position[..., 0] - position[..., 1]) < 0.01)),
    DefectCase("sliver faces", _slivers),
    DefectCase("duplicate faces", _duplicates),
    DefectCase("zero smooth normals, selected to active", _folded_flap, target="Low",
               selected_to_active={"sources": ["High"], "extrusion": 0.1}, extra="flap"),
    DefectCase("selected to active onto a low poly with sharp edges", _sharp_low_poly, target="Low",
               selected_to_active={"sources": ["High"], "extrusion": 0.05}),
    DefectCase("zero smooth normals, vertex bake", _zero_normal_vertices, target="Target", kind="VERTEX"),
    DefectCase("flipped normals", _flipped),
    DefectCase("smooth faces flipped against their neighbours", _wound_against_neighbours, target="Ball",
               kind="VERTEX", lines=("'Ball': 4 of 224 smooth triangles are wound against their normals",),
               skip="wound"),
    DefectCase("custom split normals, one zero", _custom_normals, target="Target", kind="VERTEX"),
    DefectCase("folded and self-intersecting faces", _folded_and_self_intersecting),
    DefectCase("non-manifold edges and loose vertices", _non_manifold, target="Target", kind="VERTEX"),
    DefectCase("an occluder with zero scale on one axis", _scaled((1.0, 1.0, 0.0))),
    DefectCase("negative scale on one axis", _scaled((-1.0, 1.0, 1.0), (1.0, -1.0, 1.0))),
    DefectCase("a target with zero scale on one axis", _scaled((1.0, 1.0, 1.0), (0.0, 1.0, 1.0)), reference="error",
               lines=("'Ground'", "no faces that can be baked", "scale is 0", "no area")),
    DefectCase("a closed target with zero scale on one axis", _pressed_box, target="Box",
               lines=("'Box' is scaled 0 on Z", "'Box': 8 of 12 triangles left out of the target", "no area"),
               left_out=lambda position: (position[..., 3] > 0) & ((np.abs(position[..., 0] - 0.2) > 0.499)
                                                                  | (np.abs(position[..., 1] + 0.1) > 0.499))),
    DefectCase("empty meshes and meshes whose modifiers leave no faces", _empty_occluder),
    DefectCase("an empty target mesh", _empty_target, target="Empty", reference="error",
               lines=("'Empty'", "no faces", "empty")),
    DefectCase("a target whose modifiers leave no faces", _masked_target, target="Masked", kind="VERTEX",
               reference="error", lines=("'Masked'", "no faces", "modifiers (Mask) leave none")),
    DefectCase("a target whose UVs cover no texel", _uvs("collapsed"), lines=("'Ground'", "covers no texel")),
    DefectCase("UVs outside [0, 1]", _uvs("outside"), lines=("'Ground'", "UDIM tiles")),
    DefectCase("overlapping UVs", _uvs("overlapping")),
    DefectCase("zero-area UV triangles", _uvs("zero area")),
    DefectCase("a missing UV map", _missing_uvs, reference="error", lines=("'Ground'", "no UV map")),
    DefectCase("n-gons and concave faces", _ngons),
    DefectCase("a target inside another object", _enclosed, target="Target", reference="enclosed"),
    DefectCase("a vertex in the ground's plane, vertex bake", _standing_ball("vertex"), target="Ball", kind="VERTEX",
               worst=0.05),
    DefectCase("vertices in the ground's plane, texel bake", _lying_tori("texel"), target="Ring", worst=0.1),
    DefectCase("vertices in the ground's plane, selected to active", _lying_tori("selected to active"), target="Ring",
               selected_to_active={"sources": ["High"], "extrusion": 0.05}, worst=0.1),
]
