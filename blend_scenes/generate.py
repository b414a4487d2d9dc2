"""Generate the test and demo scenes from Blender primitives, deterministically.

    python -m blend_scenes.generate [--only NAME ...] [--out DIR] [--missing]
    blender -b --python blend_scenes/generate.py -- [--only NAME ...] [--out DIR]

From code: ``generate(names=None, out_dir=None) -> list[Path]`` writes ``<out_dir>/<name>.blend``
(default: this folder); ``ensure_scenes()`` writes only the ones that are missing.

Every scene is built from primitives, bmesh operations and the HDRIs that ship with Blender
(packed into the .blend, so the file does not depend on where Blender is installed). Random
placement uses ``random.Random`` with fixed seeds; nothing depends on time. Generation is
deterministic in the mesh data (see ``scene_checksums``), not in file bytes: two runs write
different bytes (the compressed file embeds run-specific data such as pointers).

Conventions shared by all scenes:
- every object meant to be baked ("target") has a UV map named "UVMap" with non-overlapping
  islands (``_unwrap``: angle-limited charts, deterministic packing, 1 % margin; planes keep the
  primitive's own unwrap, one island over the unit square);
  the scene's custom property ``sb_targets`` lists them;
- modifiers are applied (Suzanne's Subdivision Surface level 2 included), except the geometry
  nodes scatter in ``instanced_cluster``, which is the point of that scene;
- ``world.light_settings.distance`` is set to ``AO_DISTANCE``, far beyond every scene (the default
  of 10 m would cut AO rays short), except in ``local_ao``, which is about that distance and keeps
  Cycles' default;
- materials are Principled BSDFs; neither Cycles' AO bake nor its Diffuse-direct bake without the
  COLOR pass depends on them.

This file imports only ``bpy``, ``bmesh``, ``mathutils``, numpy (which ships with Blender) and the
standard library, and no other module of this package, so that a real Blender can run it as a
script.
"""
from __future__ import annotations

import argparse
import hashlib
import math
import random
import sys
from collections import deque
from pathlib import Path

import bpy  # isort: skip  (the pip bpy module provides bmesh and mathutils only after this)
import bmesh
import numpy as np
from mathutils import Matrix, Vector

HERE = Path(__file__).resolve().parent
AO_DISTANCE = 1000.0  # metres; every scene fits in a 30 m box
LOCAL_AO_DISTANCE = 10.0  # Cycles' default AO distance, kept by local_ao
UV_MARGIN = 0.01  # space around and between UV charts, as a fraction of UV space
UV_ANGLE_LIMIT = math.radians(45.0)  # faces of a chart stay within this of its seed face
SUN_HDRI = "sunset.exr"


# --------------------------------------------------------------------------- small helpers


def _reset() -> bpy.types.Scene:
    """An empty file with Cycles (CPU) as the render engine."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    return scene


def _ensure_nodes(idblock) -> None:
    # Blender 5.0 always uses nodes and deprecates the flag; 4.x needs it switched on.
    if bpy.app.version < (5, 0, 0) and not idblock.use_nodes:
        idblock.use_nodes = True


def _world_uniform(scene, color=(1.0, 1.0, 1.0), strength: float = 1.0) -> bpy.types.World:
    world = bpy.data.worlds.new("World")
    _ensure_nodes(world)
    nt = world.node_tree
    nt.nodes.clear()
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Color"].default_value = (*color, 1.0)
    bg.inputs["Strength"].default_value = strength
    out = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    world.color = color  # what the viewport shows without nodes
    world.light_settings.distance = AO_DISTANCE
    scene.world = world
    return world


def bundled_hdri(name: str) -> Path:
    """Path of an HDRI that ships with Blender (studiolights/world/<name>)."""
    path = Path(bpy.utils.system_resource("DATAFILES")) / "studiolights" / "world" / name
    if not path.is_file():
        raise FileNotFoundError(f"bundled HDRI not found: {path}")
    return path


def _world_hdri(scene, name: str, strength: float = 1.0) -> bpy.types.World:
    """World = Environment Texture (equirectangular, default orientation) with a packed HDRI."""
    world = bpy.data.worlds.new("World")
    _ensure_nodes(world)
    image = bpy.data.images.load(str(bundled_hdri(name)), check_existing=False)
    image.name = name
    image.pack()
    nt = world.node_tree
    nt.nodes.clear()
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    env.interpolation = "Linear"
    env.projection = "EQUIRECTANGULAR"
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = strength
    out = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    world.light_settings.distance = AO_DISTANCE
    scene.world = world
    return world


def _material(name: str, color) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    _ensure_nodes(mat)
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.6
    mat.diffuse_color = (*color, 1.0)
    return mat


def _assign(obj, mat) -> None:
    obj.data.materials.clear()
    obj.data.materials.append(mat)


def _active(obj) -> None:
    # Note: iterating view_layer.objects right after excluding a collection crashed bpy 5.0.1
    # (segfault in select_set, about one run in ten); the operator syncs the view layer first.
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def _from_bmesh(name: str, bm: bmesh.types.BMesh, collection=None) -> bpy.types.Object:
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(obj)
    return obj


def _add(op, name: str, **kwargs) -> bpy.types.Object:
    """Run a primitive operator and name the new object and its mesh."""
    op(**kwargs)
    obj = bpy.context.active_object
    obj.name = name
    obj.data.name = name
    return obj


def _apply_modifiers(obj) -> None:
    _active(obj)
    for mod in list(obj.modifiers):
        bpy.ops.object.modifier_apply(modifier=mod.name)


def _bake_transform(obj) -> None:
    """Apply location/rotation/scale to the mesh so object space = world space."""
    obj.data.transform(obj.matrix_basis)
    obj.matrix_basis = Matrix.Identity(4)


def _unwrap(obj, angle_limit: float = UV_ANGLE_LIMIT, margin: float = UV_MARGIN) -> None:
    """Unwrap into a UV layer "UVMap" (replacing any others), deterministically.

    Charts grow breadth-first from the largest unassigned face over edge neighbours whose
    normal is within angle_limit of the seed's, and are projected onto the seed's plane (so no
    triangle flips), turned to their principal axes, scaled by one common factor and packed on
    shelves with `margin` (a fraction of UV space) around and between them. A chart that still
    overlaps itself (a patch that curls around a hole can) is regrown with half the angle, until
    a 1024^2 rasterisation finds no texel covered twice.

    Note: this replaces Smart UV Project, whose packer in bpy 5.0.1 returns different UVs on
    every run for meshes with many congruent islands (a UV sphere, the CAD part), even on one
    CPU; Suzanne happened to be stable.
    """
    mesh = obj.data
    _canonical_order(mesh)  # chart seeds and ties follow face order
    n_poly = len(mesh.polygons)
    normals = _get(mesh.polygons, "normal", np.float64, 3)
    areas = _get(mesh.polygons, "area", np.float64)
    loop_start = _get(mesh.polygons, "loop_start", np.int64)
    loop_total = _get(mesh.polygons, "loop_total", np.int64)
    loop_vert = _get(mesh.loops, "vertex_index", np.int64)
    loop_edge = _get(mesh.loops, "edge_index", np.int64)
    co = _get(mesh.vertices, "co", np.float64, 3)
    mesh.calc_loop_triangles()
    tri_loops = _get(mesh.loop_triangles, "loops", np.int64, 3)
    tri_poly = _get(mesh.loop_triangles, "polygon_index", np.int64)

    faces_of_edge: dict[int, list[int]] = {}
    for e, f in zip(loop_edge.tolist(), np.repeat(np.arange(n_poly), loop_total).tolist()):
        faces_of_edge.setdefault(e, []).append(f)
    neighbours: list[list[int]] = [[] for _ in range(n_poly)]
    for faces in faces_of_edge.values():
        for f in faces:
            neighbours[f].extend(g for g in faces if g != f)

    area_rank = _tie_rank(areas)  # seeds by area, ties by face index

    def grow(faces: list[int], limit: float) -> list[tuple[np.ndarray, list[int]]]:
        allowed = np.zeros(n_poly, dtype=bool)
        allowed[faces] = True
        cos_limit = math.cos(limit)
        charts = []
        for seed in sorted(faces, key=lambda f: (-area_rank[f], f)):
            if not allowed[seed]:
                continue
            axis = normals[seed]
            members, queue = [seed], deque([seed])
            allowed[seed] = False
            while queue:
                for g in neighbours[queue.popleft()]:
                    if allowed[g] and normals[g] @ axis >= cos_limit:
                        allowed[g] = False
                        members.append(g)
                        queue.append(g)
            charts.append((axis, sorted(members)))
        return charts

    charts = [(c, angle_limit) for c in grow(list(range(n_poly)), angle_limit)]
    for _ in range(6):
        uv, chart_of = _project_and_pack([c for c, _ in charts], co, loop_vert, loop_start,
                                         loop_total, n_poly, margin)
        bad = _overlapping_charts(uv[tri_loops], chart_of[tri_poly])
        if not bad:
            break
        regrown = []
        for i, (chart, limit) in enumerate(charts):
            if i in bad:
                regrown += [(c, limit / 2) for c in grow(chart[1], limit / 2)]
            else:
                regrown.append((chart, limit))
        charts = regrown
    else:
        raise RuntimeError(f"{obj.name}: UV charts still overlap after regrowing them")

    while mesh.uv_layers:
        mesh.uv_layers.remove(mesh.uv_layers[0])
    mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", uv.astype(np.float32).ravel())


def _tie_rank(values: np.ndarray) -> np.ndarray:
    """Values relative to their maximum, to 6 digits, for sorting: sizes that are equal in exact
    arithmetic (a cube's faces) differ in their last bits from CPU to CPU and must tie."""
    return np.round(values / max(float(np.max(values, initial=0.0)), 1e-30), 6)


def _project_and_pack(charts, co, loop_vert, loop_start, loop_total, n_poly, margin):
    """Per-loop UVs of the charts, packed into the unit square; and each face's chart index."""
    uv = np.zeros((len(loop_vert), 2))
    chart_of = np.empty(n_poly, dtype=np.int64)
    boxes, loops_of_chart = [], []
    for index, (axis, members) in enumerate(charts):
        chart_of[members] = index
        helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
        u = np.cross(helper, axis)
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        loops = np.concatenate([np.arange(loop_start[f], loop_start[f] + loop_total[f])
                                for f in members])
        p = co[loop_vert[loops]]
        flat = np.stack([p @ u, p @ v], axis=1)
        flat -= flat.mean(axis=0)
        cxx, cyy = (flat[:, 0] ** 2).sum(), (flat[:, 1] ** 2).sum()
        cxy = (flat[:, 0] * flat[:, 1]).sum()
        # Principal axis -> u. For a square chart the axis is undefined and a rectangle's sits on
        # atan2's branch cut, so terms within rounding noise of zero are snapped to zero: the
        # rotation must not depend on the CPU's last bits.
        spread, diff = cxx + cyy, cxx - cyy
        if abs(cxy) <= 1e-7 * spread:
            cxy = 0.0
        if abs(diff) <= 1e-7 * spread:
            diff = 0.0
        t = 0.5 * math.atan2(2.0 * cxy, diff)
        rot = np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])
        flat = flat @ rot.T
        flat -= flat.min(axis=0)
        uv[loops] = flat
        boxes.append(flat.max(axis=0))
        loops_of_chart.append(loops)

    rank = _tie_rank(np.array(boxes))  # shelves by height then width, ties by chart index
    order = sorted(range(len(charts)), key=lambda c: (-rank[c][1], -rank[c][0], c))

    def shelves(scale):
        """Offsets of each chart at this scale, or None if they do not fit in the unit square."""
        x, y, shelf, offsets, limit = margin, margin, 0.0, {}, 1.0 - margin
        for c in order:
            w, h = boxes[c] * scale
            if x + w > limit:
                x, y, shelf = margin, y + shelf + margin, 0.0
            if x + w > limit or y + h > limit:
                return None
            offsets[c] = (x, y)
            x += w + margin
            shelf = max(shelf, h)
        return offsets

    lo, hi = 0.0, 1.0 / max(float(np.max(boxes)), 1e-12)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if shelves(mid) is not None else (lo, mid)
    offsets = shelves(lo)
    for c, loops in enumerate(loops_of_chart):
        uv[loops] = uv[loops] * lo + np.array(offsets[c])
    return uv, chart_of


def _overlapping_charts(tri_uv: np.ndarray, tri_chart: np.ndarray, res: int = 1024) -> set[int]:
    """Charts with a sample point (off-centre, so never on a shared edge) in two triangles."""
    lo = np.clip(np.floor(tri_uv.min(axis=1) * res).astype(np.int64), 0, res - 1)
    hi = np.clip(np.ceil(tri_uv.max(axis=1) * res).astype(np.int64), 0, res - 1)
    extent = (hi - lo).max(axis=1) + 1
    stencil = 2 ** np.ceil(np.log2(extent)).astype(np.int64)  # batch triangles by bbox size
    cells, owners = [], []
    for size in np.unique(stencil):
        idx = np.nonzero(stencil == size)[0]
        for batch in np.array_split(idx, max(1, len(idx) * size * size // 2_000_000)):
            g = np.arange(size)
            xs = lo[batch, 0, None, None] + g[None, None, :]
            ys = lo[batch, 1, None, None] + g[None, :, None]
            px, py = (xs + 0.6234567) / res, (ys + 0.2654322) / res
            (ax, ay), (bx, by), (cx, cy) = (
                (tri_uv[batch, k, 0, None, None], tri_uv[batch, k, 1, None, None]) for k in range(3))
            d1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
            d2 = (cx - bx) * (py - by) - (cy - by) * (px - bx)
            d3 = (ax - cx) * (py - cy) - (ay - cy) * (px - cx)
            inside = ((d1 > 0) & (d2 > 0) & (d3 > 0)) | ((d1 < 0) & (d2 < 0) & (d3 < 0))
            inside &= (xs < res) & (ys < res)
            cells.append((ys * res + xs)[inside])
            owners.append(np.broadcast_to(batch[:, None, None], inside.shape)[inside])
    cells, owners = np.concatenate(cells), np.concatenate(owners)
    twice = np.bincount(cells, minlength=res * res)[cells] > 1
    return {int(c) for c in np.unique(tri_chart[owners[twice]])}


def _canonical_order(mesh) -> None:
    """Sort faces and edges by their vertex indices, keeping all their data.

    Note: bpy 5.0.1's UV sphere primitive (and the bmesh operations behind the CAD part) emit
    the same faces in a different order on every run; vertex order is stable.
    """
    bm = bmesh.new()
    bm.from_mesh(mesh)

    def face_key(f):
        idx = [v.index for v in f.verts]
        k = idx.index(min(idx))
        return idx[k:] + idx[:k]  # rotated to start at the smallest index, winding kept

    for seq, key in ((bm.faces, face_key), (bm.edges, lambda e: sorted(v.index for v in e.verts))):
        seq.index_update()
        # BMElemSeq.sort wants a number per element: sort the tuples here and pass ranks.
        elems = list(seq)
        rank = [0] * len(elems)
        for r, i in enumerate(sorted(range(len(elems)), key=lambda i: key(elems[i]))):
            rank[i] = r
        seq.sort(key=lambda e: rank[e.index])
    bm.to_mesh(mesh)
    bm.free()
    mesh.update()


def _get(seq, attr: str, dtype, width: int = 1) -> np.ndarray:
    out = np.empty(len(seq) * width, dtype=dtype)
    seq.foreach_get(attr, out)
    return out.reshape(-1, width) if width > 1 else out


def _plane(name: str, size: float, location=(0.0, 0.0, 0.0)) -> bpy.types.Object:
    """A square ground plane; its primitive UVs cover the unit square (one island)."""
    obj = _add(bpy.ops.mesh.primitive_plane_add, name, size=size, location=location)
    obj.data.uv_layers[0].name = "UVMap"
    return obj


def _suzanne_over_ground():
    """A 6 m grey ground plane and Suzanne (turned, resting 5 cm above it, unwrapped)."""
    ground = _plane("Ground", 6.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    suzanne = _suzanne("Suzanne")
    suzanne.rotation_euler = (math.radians(-20.0), 0.0, math.radians(15.0))
    _bake_transform(suzanne)
    _rest_on(suzanne, 0.0, gap=0.05)
    _bake_transform(suzanne)
    _unwrap(suzanne)
    return suzanne


def _suzanne(name: str, levels: int = 2) -> bpy.types.Object:
    """Suzanne with a Subdivision Surface modifier applied (level 2: 15,744 triangles)."""
    obj = _add(bpy.ops.mesh.primitive_monkey_add, name, size=2.0)
    mod = obj.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = levels
    mod.render_levels = levels
    mod.quality = 3
    _apply_modifiers(obj)
    obj.data.shade_smooth()
    return obj


def _rest_on(obj, z: float = 0.0, gap: float = 0.0) -> None:
    """Move obj (with its transform applied) so that its lowest vertex is at z + gap."""
    zmin = min((obj.matrix_world @ v.co).z for v in obj.data.vertices)
    obj.location.z += z + gap - zmin


def _set_targets(scene, names: list[str]) -> None:
    scene["sb_targets"] = names


def _camera(scene, location, look_at, lens: float = 50.0) -> bpy.types.Object:
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = lens
    scene.collection.objects.link(cam)
    cam.location = location
    direction = Vector(look_at) - Vector(location)
    cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    return cam


# --------------------------------------------------------------------------- the scenes


def build_sphere_plane(scene) -> None:
    """A UV sphere (radius R, centre at height d) over a 16 m plane, uniform white world.

    Closed forms (white world, unbounded AO, d >= R): on the plane at distance D from the
    sphere's centre, AO = 1 - (R/D)^2 * (d/D); on the sphere with unit normal n,
    AO = (1 + n_z) / 2 for an infinite plane (the 16 m plane misses directions below the horizon
    steeper than atan(d/8), about 0.5 % at the equator).
    """
    radius, height, ground_size = 1.0, 1.5, 16.0
    scene["sphere_radius"] = radius
    scene["sphere_centre_height"] = height
    scene["ground_size"] = ground_size
    _world_uniform(scene, (1.0, 1.0, 1.0))
    ground = _plane("Ground", ground_size)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    sphere = _add(
        bpy.ops.mesh.primitive_uv_sphere_add,
        "Sphere",
        segments=128,
        ring_count=64,
        radius=radius,
        location=(0.0, 0.0, height),
    )
    _bake_transform(sphere)
    sphere.data.shade_smooth()
    _unwrap(sphere)
    _assign(sphere, _material("SphereMaterial", (0.8, 0.8, 0.8)))
    _set_targets(scene, ["Ground", "Sphere"])
    _active(ground)


def build_suzanne_sunset(scene) -> None:
    """Suzanne (Subdivision level 2 applied, 15,744 triangles, smooth) 5 cm above a 6 m plane,
    lit by the bundled sunset.exr (packed) as an Environment Texture."""
    _world_hdri(scene, SUN_HDRI)
    suzanne = _suzanne_over_ground()
    _assign(suzanne, _material("SuzanneMaterial", (0.8, 0.8, 0.8)))
    _set_targets(scene, ["Suzanne", "Ground"])
    _active(suzanne)


def _room_shell(name: str, size=(6.0, 5.0, 2.8), thickness: float = 0.2,
                window=(-1.0, 1.0, 0.9, 2.1), floor: bool = True, materials=None) -> bpy.types.Object:
    """A closed room: six walls of the given thickness, one window hole in the -Y wall.

    ``window=None``: no window; ``floor=False``: no floor (a separate floor object closes the
    room); ``materials``: {side: material}, sides "floor", "ceiling", "-x", "+x", "-y", "+y",
    given to the faces of that side (their outer and rim faces too), in that order of slots.

    The inner surface is a box gridded at the window's x and z lines on every face (so the mesh
    is conforming, without T-junctions), minus the window cell, with normals facing into the
    room. Solidify (applied) then grows the walls outwards and closes the window reveal with rim
    faces: the result is one closed manifold whose normals face into the room on the inside and
    away from it on the outside.
    """
    sx, sy, sz = size[0] / 2.0, size[1] / 2.0, size[2]
    if window is None:
        xs, ys, zs = (-sx, sx), (-sy, sy), (0.0, sz)
    else:
        wx0, wx1, wz0, wz1 = window
        xs, ys, zs = (-sx, wx0, wx1, sx), (-sy, sy), (0.0, wz0, wz1, sz)
    sides = list(materials or {})
    centre = Vector((0.0, 0.0, sz / 2.0))
    bm = bmesh.new()
    verts: dict[tuple, bmesh.types.BMVert] = {}

    def vert(p):
        key = tuple(round(c, 6) for c in p)
        if key not in verts:
            verts[key] = bm.verts.new(key)
        return verts[key]

    def cells(axis_u, us, axis_v, vs, axis_w, w):
        """Quads of the plane coordinate[axis_w] = w over the grid us x vs."""
        for i in range(len(us) - 1):
            for k in range(len(vs) - 1):
                quad = []
                for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = [0.0, 0.0, 0.0]
                    p[axis_u], p[axis_v], p[axis_w] = us[i + du], vs[k + dv], w
                    quad.append(p)
                yield (i, k), quad

    def face(quad, side):
        f = bm.faces.new([vert(p) for p in quad])
        if side in sides:
            f.material_index = sides.index(side)

    for z, side in ((0.0, "floor"), (sz, "ceiling")):
        if side == "floor" and not floor:
            continue
        for _, quad in cells(0, xs, 1, ys, 2, z):
            face(quad, side)
    for x, side in ((-sx, "-x"), (sx, "+x")):  # side walls
        for _, quad in cells(1, ys, 2, zs, 0, x):
            face(quad, side)
    for y, side in ((-sy, "-y"), (sy, "+y")):  # front wall with the window, back wall
        for (i, k), quad in cells(0, xs, 2, zs, 1, y):
            if window is not None and y == -sy and (i, k) == (1, 1):
                continue
            face(quad, side)
    bm.normal_update()
    for f in bm.faces:
        if f.normal.dot(centre - f.calc_center_median()) < 0.0:
            f.normal_flip()
    obj = _from_bmesh(name, bm)
    for side in sides:
        obj.data.materials.append(materials[side])
    mod = obj.modifiers.new("Solidify", "SOLIDIFY")
    mod.thickness = thickness
    mod.offset = -1.0  # the shell grows behind the inward normals, i.e. outwards
    mod.use_even_offset = True
    mod.use_rim = True
    _apply_modifiers(obj)
    return obj


def _box(bm, centre, size, yaw: float = 0.0) -> None:
    """Add an axis-aligned (then yawed) box to a bmesh."""
    m = Matrix.Translation(centre) @ Matrix.Rotation(yaw, 4, "Z") @ Matrix.Diagonal((*size, 1.0))
    bmesh.ops.create_cube(bm, size=1.0, matrix=m)


def build_room_window(scene) -> None:
    """A closed 6 x 5 x 2.8 m room with 20 cm walls, one 2 x 1.2 m window in the -Y wall, a table,
    a box and a shelf; uniform pale-blue world (0.8, 0.9, 1.0), no ground outside."""
    _world_uniform(scene, (0.8, 0.9, 1.0))
    room = _room_shell("Room")
    room.data.shade_flat()
    _unwrap(room)
    _assign(room, _material("WallMaterial", (0.85, 0.85, 0.8)))

    bm = bmesh.new()  # table: top 1.4 x 0.8 x 0.05 at 0.75 m, legs standing on the floor
    _box(bm, (0.3, 0.4, 0.75), (1.4, 0.8, 0.05))
    for lx in (-0.62, 0.62):
        for ly in (-0.32, 0.32):
            _box(bm, (0.3 + lx, 0.4 + ly, 0.3625), (0.06, 0.06, 0.725))
    table = _from_bmesh("Table", bm)
    bm = bmesh.new()
    _box(bm, (2.0, 1.4, 0.25), (0.5, 0.5, 0.5), yaw=math.radians(20.0))
    box = _from_bmesh("Box", bm)
    bm = bmesh.new()  # shelf: two sides, a back and four boards, 2 cm off the +Y wall
    x0, x1, depth, height, t = -2.6, -1.0, 0.35, 2.0, 0.03
    yb = 2.5 - 0.02
    _box(bm, (x0 + t / 2, yb - depth / 2, height / 2), (t, depth, height))
    _box(bm, (x1 - t / 2, yb - depth / 2, height / 2), (t, depth, height))
    _box(bm, ((x0 + x1) / 2, yb - t / 2, height / 2), (x1 - x0 - 2 * t, t, height))
    for k in range(4):
        z = 0.1 + k * 0.6
        _box(bm, ((x0 + x1) / 2, yb - depth / 2 - t / 2, z), (x1 - x0 - 2 * t, depth - t, t))
    shelf = _from_bmesh("Shelf", bm)
    wood = _material("WoodMaterial", (0.55, 0.4, 0.25))
    for obj in (table, box, shelf):
        obj.data.shade_flat()
        _unwrap(obj)
        _assign(obj, wood)
    _set_targets(scene, ["Room", "Table", "Box", "Shelf"])
    _active(room)


def _rock_mesh(name: str, seed: int) -> bpy.types.Mesh:
    """An icosphere (bmesh subdivisions=4: 1,280 triangles) with deterministic radial noise."""
    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=4, radius=0.4)
    rng = random.Random(seed)
    for v in bm.verts:  # verts come in a fixed order, so the noise is reproducible
        v.co *= 1.0 + 0.12 * (rng.random() - 0.5)
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    mesh.shade_smooth()
    return mesh


def _scatter_node_group(instance_object) -> bpy.types.NodeTree:
    """Geometry nodes: instance `instance_object` on the points of the modified mesh, with the
    point attributes "rot" (Euler, radians) and "scale" (uniform). Instances stay instances."""
    ng = bpy.data.node_groups.new("ScatterRings", "GeometryNodeTree")
    ng.interface.new_socket(name="Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket(name="Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    nodes, links = ng.nodes, ng.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    info = nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = instance_object
    info.inputs["As Instance"].default_value = True
    rot = nodes.new("GeometryNodeInputNamedAttribute")
    rot.data_type = "FLOAT_VECTOR"
    rot.inputs["Name"].default_value = "rot"
    scale = nodes.new("GeometryNodeInputNamedAttribute")
    scale.data_type = "FLOAT"
    scale.inputs["Name"].default_value = "scale"
    to_points = nodes.new("GeometryNodeMeshToPoints")
    iop = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(gin.outputs[0], to_points.inputs["Mesh"])
    links.new(to_points.outputs["Points"], iop.inputs["Points"])
    links.new(info.outputs["Geometry"], iop.inputs["Instance"])
    links.new(rot.outputs["Attribute"], iop.inputs["Rotation"])
    links.new(scale.outputs["Attribute"], iop.inputs["Scale"])
    links.new(iop.outputs["Instances"], gout.inputs[0])
    return ng


def build_instanced_cluster(scene) -> None:
    """About 100k triangles of instances on a 12 m ground plane, uniform white world:
    40 collection instances of a 1,280-triangle rock and 32 geometry-nodes instances of a
    1,536-triangle torus. The source objects live in an excluded collection."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    ground = _plane("Ground", 12.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))

    sources = bpy.data.collections.new("ClusterSources")
    scene.collection.children.link(sources)
    stone = _material("StoneMaterial", (0.5, 0.48, 0.45))
    rock = bpy.data.objects.new("Rock", _rock_mesh("Rock", seed=11))
    rock.data.materials.append(stone)
    rock_collection = bpy.data.collections.new("RockCollection")
    sources.children.link(rock_collection)
    rock_collection.objects.link(rock)
    bpy.ops.mesh.primitive_torus_add(major_segments=48, minor_segments=16, major_radius=0.35,
                                     minor_radius=0.1)
    ring = bpy.context.active_object
    ring.name = ring.data.name = "Ring"
    ring.data.shade_smooth()
    ring.data.materials.append(_material("RingMaterial", (0.7, 0.55, 0.3)))
    for c in list(ring.users_collection):
        c.objects.unlink(ring)
    sources.objects.link(ring)
    bpy.context.view_layer.layer_collection.children["ClusterSources"].exclude = True

    rng = random.Random(2014)

    def spot(radius: float) -> tuple[float, float]:
        r = radius * math.sqrt(rng.random())
        a = 2.0 * math.pi * rng.random()
        return r * math.cos(a), r * math.sin(a)

    rock_verts = [v.co.copy() for v in rock.data.vertices]
    for i in range(40):
        x, y = spot(4.0)
        s = 0.6 + 0.8 * rng.random()
        rotation = (rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi),
                    rng.uniform(0, 2 * math.pi))
        empty = bpy.data.objects.new(f"RockInstance.{i:03d}", None)
        empty.instance_type = "COLLECTION"
        empty.instance_collection = rock_collection
        empty.rotation_euler = rotation
        empty.scale = (s, s, s)
        rot = empty.rotation_euler.to_matrix()
        zmin = min((rot @ co).z for co in rock_verts) * s
        empty.location = (x, y, 0.005 - zmin)  # resting 5 mm above the ground
        empty.empty_display_size = 0.4
        scene.collection.objects.link(empty)

    coords, rots, scales = [], [], []
    for _ in range(32):
        x, y = spot(4.5)
        s = 0.7 + 0.6 * rng.random()
        coords.append((x, y, 0.1 * s + 0.005))  # lying flat, 5 mm above the ground
        rots.append((0.0, 0.0, rng.uniform(0, 2 * math.pi)))
        scales.append(s)
    points = bpy.data.meshes.new("ScatterPoints")
    points.from_pydata(coords, [], [])
    points.attributes.new("rot", "FLOAT_VECTOR", "POINT")
    points.attributes.new("scale", "FLOAT", "POINT")
    # Note: adding an attribute invalidates Python references to the others; look them up anew.
    points.attributes["rot"].data.foreach_set("vector", [c for r in rots for c in r])
    points.attributes["scale"].data.foreach_set("value", scales)
    scatter = bpy.data.objects.new("RingScatter", points)
    scene.collection.objects.link(scatter)
    mod = scatter.modifiers.new("ScatterRings", "NODES")
    mod.node_group = _scatter_node_group(ring)
    _set_targets(scene, ["Ground"])
    _active(ground)


def _circle(bm, centre, radius: float, segments: int, phase: float = 0.0):
    cx, cy = centre
    verts = [bm.verts.new((cx + radius * math.cos(phase + 2 * math.pi * i / segments),
                           cy + radius * math.sin(phase + 2 * math.pi * i / segments), 0.0))
             for i in range(segments)]
    edges = [bm.edges.new((verts[i], verts[(i + 1) % segments])) for i in range(segments)]
    return verts, edges


def _rounded_rectangle(bm, half_w: float, half_d: float, corner: float, arc_segments: int):
    verts = []
    corners = ((half_w - corner, half_d - corner, 0.0), (-half_w + corner, half_d - corner, 0.5),
               (-half_w + corner, -half_d + corner, 1.0), (half_w - corner, -half_d + corner, 1.5))
    for cx, cy, quarter in corners:
        for i in range(arc_segments + 1):
            a = math.pi * (quarter + 0.5 * i / arc_segments)
            verts.append(bm.verts.new((cx + corner * math.cos(a), cy + corner * math.sin(a), 0.0)))
    edges = [bm.edges.new((verts[i], verts[(i + 1) % len(verts)])) for i in range(len(verts))]
    return verts, edges


def build_cad_part(scene) -> None:
    """A flanged tube: a 2 x 1.2 x 0.08 m rounded plate with four bolt holes and a through bore,
    carrying a 3 cm-walled tube (0.6 m tall) with bevelled lips. Built by filling and extruding
    profiles (no booleans); smooth shading with edges sharper than 30 degrees marked sharp.
    Floats alone in a uniform white world."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    plate_t, tube_h, r_in, r_out, segs = 0.08, 0.6, 0.30, 0.33, 64
    bm = bmesh.new()
    _, outer_edges = _rounded_rectangle(bm, 1.0, 0.6, 0.15, 8)
    hole_edges = []
    for hx in (-0.8, 0.8):
        for hy in (-0.42, 0.42):
            hole_edges += _circle(bm, (hx, hy), 0.07, 24)[1]
    tube_outer_verts, tube_outer_edges = _circle(bm, (0.0, 0.0), r_out, segs)
    fill = bmesh.ops.triangle_fill(bm, use_beauty=True, use_dissolve=False,
                                   edges=outer_edges + hole_edges + tube_outer_edges,
                                   normal=Vector((0.0, 0.0, 1.0)))
    plate_faces = [g for g in fill["geom"] if isinstance(g, bmesh.types.BMFace)]
    tube_inner_verts, _ = _circle(bm, (0.0, 0.0), r_in, segs)
    annulus = []
    for i in range(segs):
        j = (i + 1) % segs
        annulus.append(bm.faces.new((tube_inner_verts[i], tube_inner_verts[j],
                                     tube_outer_verts[j], tube_outer_verts[i])))
    bm.normal_update()
    for f in plate_faces + annulus:
        if f.normal.z < 0.0:
            f.normal_flip()
    # The profile becomes the underside; its extruded copy the top of the plate.
    ext = bmesh.ops.extrude_face_region(bm, geom=plate_faces + annulus, use_keep_orig=True)
    top_verts = [g for g in ext["geom"] if isinstance(g, bmesh.types.BMVert)]
    bmesh.ops.translate(bm, vec=(0.0, 0.0, plate_t), verts=top_verts)
    top_faces = [g for g in ext["geom"] if isinstance(g, bmesh.types.BMFace)]
    ring_top = [f for f in top_faces
                if r_in - 1e-6 < f.calc_center_median().to_2d().length < r_out + 1e-6
                and abs(f.calc_center_median().z - plate_t) < 1e-6]
    ext = bmesh.ops.extrude_face_region(bm, geom=ring_top)
    lip_verts = [g for g in ext["geom"] if isinstance(g, bmesh.types.BMVert)]
    bmesh.ops.translate(bm, vec=(0.0, 0.0, tube_h), verts=lip_verts)
    bmesh.ops.delete(bm, geom=ring_top, context="FACES")
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces[:])
    lip_z = plate_t + tube_h
    lip_edges = [e for e in bm.edges
                 if all(abs(v.co.z - lip_z) < 1e-6 for v in e.verts)
                 and abs(e.verts[0].co.to_2d().length - e.verts[1].co.to_2d().length) < 1e-6]
    bmesh.ops.bevel(bm, geom=lip_edges, offset=0.008, offset_type="OFFSET",
                    profile_type="SUPERELLIPSE", segments=2, profile=0.5, affect="EDGES",
                    clamp_overlap=True)
    bmesh.ops.triangulate(bm, faces=[f for f in bm.faces if len(f.verts) > 4])
    part = _from_bmesh("Part", bm)
    part.data.shade_smooth()
    part.data.set_sharp_from_angle(angle=math.radians(30.0))
    _unwrap(part)
    _assign(part, _material("MetalMaterial", (0.7, 0.7, 0.72)))
    _set_targets(scene, ["Part"])
    _active(part)


def build_vertex_scene(scene) -> None:
    """Suzanne (Subdivision level 2 applied, 7,958 vertices) above a 6 m plane, uniform white
    world, with colour attributes for vertex baking: "AO" (point domain, FLOAT_COLOR, active)
    and "AO_corner" (corner domain, FLOAT_COLOR)."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    ground = _plane("Ground", 6.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    target = _suzanne("Target")
    target.rotation_euler = (math.radians(-35.0), 0.0, math.radians(-30.0))
    _bake_transform(target)
    _rest_on(target, 0.0, gap=0.02)
    _bake_transform(target)
    _unwrap(target)
    _assign(target, _material("TargetMaterial", (0.8, 0.8, 0.8)))
    mesh = target.data
    point = mesh.color_attributes.new("AO", "FLOAT_COLOR", "POINT")
    mesh.color_attributes.new("AO_corner", "FLOAT_COLOR", "CORNER")
    mesh.color_attributes.active_color = point
    mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index
    _set_targets(scene, ["Target"])
    _active(target)


def build_demo(scene) -> None:
    """The README's demo: Suzanne (target, selected and active) with a sphere, a cube, a torus
    and a cylinder on an 8 m ground plane, uniform light-grey world (0.8), a camera."""
    _world_uniform(scene, (0.8, 0.8, 0.8))
    ground = _plane("Ground", 8.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    suzanne = _suzanne("Suzanne")
    suzanne.rotation_euler = (math.radians(-20.0), 0.0, math.radians(-20.0))
    _bake_transform(suzanne)
    _rest_on(suzanne, 0.0, gap=0.02)
    _bake_transform(suzanne)
    _unwrap(suzanne)
    _assign(suzanne, _material("SuzanneMaterial", (0.8, 0.45, 0.2)))
    props = [
        _add(bpy.ops.mesh.primitive_uv_sphere_add, "Sphere", segments=48, ring_count=24,
             radius=0.5, location=(1.8, 0.7, 0.5)),
        _add(bpy.ops.mesh.primitive_cube_add, "Cube", size=0.8, location=(-1.9, 0.1, 0.4),
             rotation=(0.0, 0.0, math.radians(30.0))),
        _add(bpy.ops.mesh.primitive_torus_add, "Torus", major_radius=0.45, minor_radius=0.15,
             major_segments=48, minor_segments=16, location=(1.3, -1.5, 0.15)),
        _add(bpy.ops.mesh.primitive_cylinder_add, "Cylinder", vertices=32, radius=0.3, depth=1.4,
             location=(-0.5, -1.8, 0.7)),
    ]
    colours = [(0.2, 0.4, 0.8), (0.3, 0.7, 0.35), (0.85, 0.75, 0.2), (0.75, 0.2, 0.25)]
    for obj, colour in zip(props, colours):
        _bake_transform(obj)
        if obj.name in {"Sphere", "Torus"}:
            obj.data.shade_smooth()
        elif obj.name == "Cylinder":
            obj.data.shade_smooth()
            obj.data.set_sharp_from_angle(angle=math.radians(30.0))
        _unwrap(obj)
        _assign(obj, _material(obj.name + "Material", colour))
    _camera(scene, (5.5, -6.5, 4.0), (0.0, 0.0, 0.7))
    scene.render.resolution_x, scene.render.resolution_y = 960, 720
    _set_targets(scene, ["Suzanne", "Ground", "Sphere", "Cube", "Torus", "Cylinder"])
    _active(suzanne)


def _box_between(bm, lo, hi, yaw: float = 0.0) -> None:
    """Add a box with corners lo and hi (exact coordinates) to a bmesh, outward faces; `yaw`
    turns it about the vertical through its centre (heights stay exact)."""
    cx, cy = (lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0
    c, s = math.cos(yaw), math.sin(yaw)
    verts = []
    for z in (lo[2], hi[2]):
        for x, y in ((lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])):
            if yaw:
                x, y = cx + c * (x - cx) - s * (y - cy), cy + s * (x - cx) + c * (y - cy)
            verts.append(bm.verts.new((x, y, z)))
    b, t = verts[:4], verts[4:]
    bm.faces.new((b[0], b[3], b[2], b[1]))
    bm.faces.new((t[0], t[1], t[2], t[3]))
    for k in range(4):
        bm.faces.new((b[k], b[(k + 1) % 4], t[(k + 1) % 4], t[k]))


def build_contact(scene) -> None:
    """Objects resting on a floor and against a wall, every contact exact in float32, uniform
    white world (issue 15's leaks: Cycles bakes every face that rests on another surface black).

    An 8 m single-sided Floor (z = 0); a single-sided Wall at x = -3 (3 m high, facing +x); Crate,
    a 1 m cube yawed 25 degrees, resting on the floor; Top, a 0.5 m cube yawed 45 degrees resting
    on the Crate (a closed surface); Block, 1 x 0.8 x 0.6 m, resting on the floor and flush against
    the wall; Ball, a smooth UV sphere (R = 0.6) standing on its pole; Post, a cylinder sunk 2 cm
    into the floor (slightly interpenetrating).
    """
    _world_uniform(scene, (1.0, 1.0, 1.0))
    floor = _plane("Floor", 8.0)
    bm = bmesh.new()
    corners = [(-3.0, -4.0, 0.0), (-3.0, 4.0, 0.0), (-3.0, 4.0, 3.0), (-3.0, -4.0, 3.0)]
    bm.faces.new([bm.verts.new(c) for c in corners])  # winding: normal +x
    wall = _from_bmesh("Wall", bm)
    bm = bmesh.new()
    _box_between(bm, (0.0, -0.5, 0.0), (1.0, 0.5, 1.0), yaw=math.radians(25.0))
    crate = _from_bmesh("Crate", bm)
    bm = bmesh.new()
    _box_between(bm, (0.25, -0.25, 1.0), (0.75, 0.25, 1.5), yaw=math.radians(45.0))
    top = _from_bmesh("Top", bm)
    bm = bmesh.new()
    _box_between(bm, (-3.0, 0.75, 0.0), (-2.0, 1.55, 0.6))
    block = _from_bmesh("Block", bm)
    ball = _add(bpy.ops.mesh.primitive_uv_sphere_add, "Ball", segments=48, ring_count=24, radius=0.6,
                location=(1.6, -1.6, 0.6))
    _bake_transform(ball)
    ball.data.shade_smooth()
    post = _add(bpy.ops.mesh.primitive_cylinder_add, "Post", vertices=24, radius=0.2, depth=1.2,
                location=(-1.2, -1.5, 0.58))
    _bake_transform(post)
    grey, wood = _material("GreyMaterial", (0.8, 0.8, 0.8)), _material("WoodMaterial", (0.55, 0.4, 0.25))
    _assign(floor, grey)
    for obj in (wall, crate, top, block, post):
        obj.data.shade_flat()
    for obj in (wall, crate, top, block, ball, post):
        _unwrap(obj)
        _assign(obj, grey if obj in (wall, ball) else wood)
    _set_targets(scene, ["Floor", "Wall", "Crate", "Top", "Block", "Ball", "Post"])
    _active(floor)
# --------------------------------------------------------------------------- lamp scenes
#
# One scene per kind of lamp, each with a shadowed target (Ground, under a floating occluder, with
# soft shadows) and an unshadowed one (Card, a tilted 0.8 m plane away from the occluder). Worlds
# are black (lamps only) except lamp_sun's dim 0.02 grey (the world and the lamps together).


def _lamp(name: str, kind: str, location, look_at=None, rotation=None, scale=(1.0, 1.0, 1.0),
          **settings) -> bpy.types.Object:
    """A lamp object pointing its -Z at `look_at` (or with an explicit XYZ rotation)."""
    data = bpy.data.lights.new(name, kind)
    for key, value in settings.items():
        setattr(data, key, value)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    if look_at is not None:
        obj.rotation_euler = (Vector(look_at) - Vector(location)).to_track_quat("-Z", "Y").to_euler()
    elif rotation is not None:
        obj.rotation_euler = rotation
    obj.scale = scale
    return obj


_CARD_TILT = (math.radians(35.0), 0.0, math.radians(-30.0))


def _card(name: str = "Card", location=(-1.3, -1.2, 0.5), tilt=_CARD_TILT,
          size: float = 0.8) -> bpy.types.Object:
    """A tilted square target (its primitive UVs, one island) facing the lamps."""
    obj = _plane(name, size, location)
    obj.rotation_euler = tilt
    _bake_transform(obj)
    _assign(obj, _material(name + "Material", (0.8, 0.8, 0.8)))
    return obj


def _lamp_stage(scene, world: float = 0.0) -> None:
    """A black (or dim grey) world, a 4 m ground and a card, the targets."""
    _world_uniform(scene, (world, world, world))
    ground = _plane("Ground", 4.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    _card()
    _set_targets(scene, ["Ground", "Card"])
    _active(ground)


def _floating_cube(name: str, size: float, location, yaw: float = 0.3) -> bpy.types.Object:
    obj = _add(bpy.ops.mesh.primitive_cube_add, name, size=size, location=location, rotation=(0.0, 0.0, yaw))
    _bake_transform(obj)
    _assign(obj, _material(name + "Material", (0.6, 0.6, 0.6)))
    return obj


def _shader_material(name: str, node_type: str, inputs: dict, output: str) -> bpy.types.Material:
    """A material of one shader node (``node_type`` with ``inputs`` set) into the Material Output."""
    mat = bpy.data.materials.new(name)
    _ensure_nodes(mat)
    tree = mat.node_tree
    tree.nodes.clear()
    shader = tree.nodes.new(node_type)
    for key, value in inputs.items():
        shader.inputs[key].default_value = value
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(shader.outputs[output], out.inputs["Surface"])
    return mat


def _emissive_material(name: str, colour, strength: float) -> bpy.types.Material:
    return _shader_material(name, "ShaderNodeEmission", {"Color": (*colour, 1.0), "Strength": strength}, "Emission")


def build_lamp_sun(scene) -> None:
    """A sun of 3 W/m^2 with an 8 degree disk, 25 degrees off the zenith, over a dim world (0.02):
    the floating cube's shadow has a penumbra of about 0.1 m."""
    _lamp_stage(scene, world=0.02)
    _floating_cube("Block", 0.6, (0.1, 0.1, 0.9))
    _lamp("Sun", "SUN", (0.0, 0.0, 5.0), rotation=(math.radians(25.0), math.radians(5.0), math.radians(30.0)),
          energy=3.0, angle=math.radians(8.0), color=(1.0, 0.95, 0.85))


def build_lamp_point(scene) -> None:
    """Two point lamps over a floating sphere: 150 W of radius 0.25 with Soft Falloff (Cycles' disk
    facing the point) and 80 W of radius 0.15 without (a sphere lamp)."""
    _lamp_stage(scene)
    ball = _add(bpy.ops.mesh.primitive_uv_sphere_add, "Ball", segments=32, ring_count=16, radius=0.35,
                location=(0.1, 0.0, 0.8))
    _bake_transform(ball)
    ball.data.shade_smooth()
    _assign(ball, _material("BallMaterial", (0.6, 0.6, 0.6)))
    _lamp("Warm", "POINT", (-0.6, 0.3, 1.8), energy=150.0, shadow_soft_size=0.25, use_soft_falloff=True,
          color=(1.0, 0.8, 0.6))
    _lamp("Cool", "POINT", (0.8, -0.4, 1.5), energy=80.0, shadow_soft_size=0.15, use_soft_falloff=False,
          color=(0.6, 0.8, 1.0))


def build_lamp_spot(scene) -> None:
    """A 500 W spot (60 degrees, blend 0.3, radius 0.12, stretched 1.3x along its x) over a floating
    cube, and a hard 200 W spot with no radius (40 degrees, no blend) whose edge crosses the card."""
    _lamp_stage(scene)
    _floating_cube("Block", 0.5, (0.0, -0.1, 0.8), yaw=0.5)
    _lamp("Soft", "SPOT", (0.5, -0.8, 2.2), look_at=(-0.2, 0.0, 0.0), scale=(1.3, 1.0, 1.0), energy=500.0,
          spot_size=math.radians(60.0), spot_blend=0.3, shadow_soft_size=0.12)
    # Aimed beside the card, so its sharp edge crosses it.
    _lamp("Hard", "SPOT", (-1.0, -2.6, 1.8), look_at=(-1.6, -1.0, 0.3), energy=200.0,
          spot_size=math.radians(40.0), spot_blend=0.0, shadow_soft_size=0.0, color=(1.0, 0.7, 0.5))


def build_lamp_area(scene) -> None:
    """Three area lamps over a floating cube, under a ceiling just above the first (it must not
    shadow it): a 1.2 x 0.6 rectangle of 200 W, a 0.8 m disk of 150 W with a 90 degree spread, a
    0.8 x 0.4 ellipse of 120 W with a 120 degree spread."""
    _lamp_stage(scene)
    _floating_cube("Block", 0.5, (0.1, 0.0, 1.0), yaw=0.4)
    ceiling = _plane("Ceiling", 2.0, (0.0, 0.0, 2.03))
    ceiling.rotation_euler = (math.pi, 0.0, 0.0)  # facing down
    _bake_transform(ceiling)
    _lamp("Panel", "AREA", (0.0, 0.0, 2.0), rotation=(0.0, 0.0, math.radians(20.0)), energy=200.0,
          shape="RECTANGLE", size=1.2, size_y=0.6)
    _lamp("Disk", "AREA", (1.2, 0.8, 1.6), look_at=(0.2, 0.0, 0.0), energy=150.0, shape="DISK", size=0.8,
          spread=math.radians(90.0), color=(0.7, 0.85, 1.0))
    _lamp("Oval", "AREA", (-1.0, 0.8, 1.4), look_at=(-0.3, -0.5, 0.0), energy=120.0, shape="ELLIPSE", size=0.8,
          size_y=0.4, spread=math.radians(120.0), color=(1.0, 0.8, 0.6))


def build_lamp_emission(scene) -> None:
    """Emissive meshes as lamps: a 0.8 m ceiling panel of radiance 8 (1, 0.9, 0.7) and a 0.3 m
    light box (every face emissive, radiance 3) over a floating cube."""
    _lamp_stage(scene)
    _floating_cube("Block", 0.4, (0.0, 0.0, 0.9))
    panel = _plane("Panel", 0.8, (0.0, 0.1, 1.8))
    panel.rotation_euler = (math.pi, 0.0, 0.0)
    _bake_transform(panel)
    _assign(panel, _emissive_material("PanelGlow", (1.0, 0.9, 0.7), 8.0))
    box = _add(bpy.ops.mesh.primitive_cube_add, "LightBox", size=0.3, location=(1.0, -0.6, 0.6))
    _bake_transform(box)
    _assign(box, _emissive_material("BoxGlow", (0.8, 0.9, 1.0), 3.0))


# --------------------------------------------------------------------------- bounced light
#
# Scenes for indirect diffuse light (issue 26): pure Diffuse BSDF materials (so the albedo is the
# colour, with no specular layer to bounce light the add-on does not model), few triangles, and
# Cycles' own diffuse bounce limit (4, its default), which a bake with bounces=None follows.

BOUNCE_ALBEDO = 0.8       # walls and ceilings
BOUNCE_GROUND = 0.5       # floors and grounds
BOUNCE_SKY = (0.35, 0.55, 1.0)


def _diffuse_material(name: str, colour) -> bpy.types.Material:
    """A Diffuse BSDF of `colour` (roughness 0: Lambertian) into the Material Output."""
    mat = _shader_material(name, "ShaderNodeBsdfDiffuse", {"Color": (*colour, 1.0), "Roughness": 0.0}, "BSDF")
    mat.diffuse_color = (*colour, 1.0)
    return mat


def _grey(name: str, albedo: float) -> bpy.types.Material:
    return _diffuse_material(name, (albedo, albedo, albedo))


def _sun(elevation: float, azimuth: float, strength: float, angle: float = 2.0) -> bpy.types.Object:
    """A sun `elevation` degrees above the horizon, shining towards azimuth `azimuth` (degrees from
    +Y towards +X), with a disk of `angle` degrees."""
    return _lamp("Sun", "SUN", (0.0, 0.0, 6.0),
                 rotation=(math.radians(90.0 - elevation), 0.0, math.radians(-azimuth)),
                 energy=strength, angle=math.radians(angle))


def _walled_floor(scene, size, window, materials, floor_albedo: float = BOUNCE_GROUND):
    """A Floor plane (the target, its primitive UVs) closing a room shell without a floor."""
    floor = _plane("Floor", size[0])
    if size[0] != size[1]:
        raise ValueError("square rooms only: the floor is a square plane")
    _assign(floor, _grey("FloorMaterial", floor_albedo))
    room = _room_shell("Room", size=size, window=window, floor=False, materials=materials)
    room.data.shade_flat()
    _unwrap(room)
    return floor, room


def build_bounce_room(scene) -> None:
    """Issue 26's room: closed, 4 x 4 x 3 m inside, 20 cm walls, floor, walls and ceiling of albedo
    0.8, one 1.6 x 1.2 m window in the -Y wall (sill at 0.9 m); outside, a uniform blue sky (0.35,
    0.55, 1.0) x 0.28 and a sun of 1.1 W/m^2 low in the sky (17 degrees), shining in through the
    window onto the back of the floor and the +Y wall. Levels and elevation chosen so the floor's
    figures come near the issue's (direct 0.0149, direct + indirect 0.0441, 66 % indirect)."""
    _world_uniform(scene, BOUNCE_SKY, strength=0.28)
    wall = _grey("WallMaterial", BOUNCE_ALBEDO)
    _walled_floor(scene, (4.0, 4.0, 3.0), (-0.8, 0.8, 0.9, 2.1), {"ceiling": wall, "-x": wall, "+x": wall,
                                                                   "-y": wall, "+y": wall},
                  floor_albedo=BOUNCE_ALBEDO)
    _sun(17.0, 10.0, 1.1)
    _set_targets(scene, ["Floor"])
    _active(bpy.data.objects["Floor"])


def build_bounce_colour(scene) -> None:
    """Colour bleeding: a closed 4 x 4 x 3 m room without windows, its -X wall red (0.8, 0.1, 0.1),
    its +X wall green (0.1, 0.8, 0.1), the others and the ceiling 0.8, the floor 0.5, lit by a
    1 m square area lamp of 60 W facing down 5 cm below the ceiling; black world."""
    _world_uniform(scene, (0.0, 0.0, 0.0))
    white = _grey("WallMaterial", BOUNCE_ALBEDO)
    red = _diffuse_material("RedMaterial", (0.8, 0.1, 0.1))
    green = _diffuse_material("GreenMaterial", (0.1, 0.8, 0.1))
    _walled_floor(scene, (4.0, 4.0, 3.0), None, {"ceiling": white, "-x": red, "+x": green, "-y": white,
                                                 "+y": white})
    _lamp("Panel", "AREA", (0.0, 0.0, 2.95), rotation=(0.0, 0.0, 0.0), energy=60.0, shape="SQUARE", size=1.0)
    _set_targets(scene, ["Floor"])
    _active(bpy.data.objects["Floor"])


def build_bounce_courtyard(scene) -> None:
    """An exterior open to the sky: a 5 x 5 m Ground (albedo 0.5) walled in by four 3 m walls, 30 cm
    thick, of albedo 0.8, the -Y one with a 1.2 m gate; uniform blue sky (0.35, 0.55, 1.0) and a sun
    of 3 W/m^2 at 45 degrees elevation casting the -Y wall's shadow into the yard."""
    _world_uniform(scene, BOUNCE_SKY)
    ground = _plane("Ground", 5.0)
    _assign(ground, _grey("GroundMaterial", BOUNCE_GROUND))
    bm = bmesh.new()
    h, t, s = 3.0, 0.3, 2.5
    _box_between(bm, (-s - t, s, 0.0), (s + t, s + t, h))        # +Y
    _box_between(bm, (-s - t, -s, 0.0), (-s, s, h))              # -X
    _box_between(bm, (s, -s, 0.0), (s + t, s, h))                # +X
    _box_between(bm, (-s - t, -s - t, 0.0), (-0.6, -s, h))       # -Y, left of the gate
    _box_between(bm, (0.6, -s - t, 0.0), (s + t, -s, h))         # -Y, right of the gate
    walls = _from_bmesh("Walls", bm)
    walls.data.shade_flat()
    _unwrap(walls)
    _assign(walls, _grey("WallMaterial", BOUNCE_ALBEDO))
    _sun(45.0, 20.0, 3.0)
    _set_targets(scene, ["Ground"])
    _active(ground)


def build_bounce_overhang(scene) -> None:
    """A model under an overhang: a 6 m Ground (albedo 0.5); just beyond its +Y edge a wall (4 x 0.2
    x 2.6 m) and a roof slab (4 x 2.6 x 0.15 m at 2.45 m) reaching 2.4 m out over the ground, albedo
    0.8; under the roof a flat-shaded icosphere (R = 0.5, 80 triangles, albedo 0.8) sunk to its
    equator in the ground (meant 1 cm above it, but ``_rest_on`` read ``matrix_world`` before it was
    updated; the Cycles references were baked from this geometry, so it stays: a surface running into a
    solid is a case of its own for the bounce cache). Uniform blue sky (0.35, 0.55, 1.0) and a sun
    of 3 W/m^2 at 55 degrees elevation from
    behind the wall: the wall and the roof shade the ground under the roof and the model, which are
    lit by the sky and by what the sunny ground in front bounces."""
    _world_uniform(scene, BOUNCE_SKY)
    ground = _plane("Ground", 6.0)
    _assign(ground, _grey("GroundMaterial", BOUNCE_GROUND))
    bm = bmesh.new()
    _box_between(bm, (-2.0, 3.0, 0.0), (2.0, 3.2, 2.45))
    _box_between(bm, (-2.0, 0.6, 2.45), (2.0, 3.2, 2.6))
    shelter = _from_bmesh("Shelter", bm)
    shelter.data.shade_flat()
    _unwrap(shelter)
    _assign(shelter, _grey("WallMaterial", BOUNCE_ALBEDO))
    model = _add(bpy.ops.mesh.primitive_ico_sphere_add, "Model", subdivisions=2, radius=0.5,
                 location=(0.2, 1.9, 0.5))
    _bake_transform(model)
    _rest_on(model, 0.0, gap=0.01)
    _bake_transform(model)
    model.data.shade_flat()
    _unwrap(model)
    _assign(model, _grey("ModelMaterial", BOUNCE_ALBEDO))
    _sun(55.0, 200.0, 3.0)
    _set_targets(scene, ["Ground", "Model"])
    _active(ground)


def build_local_ao(scene) -> None:
    """AO within a distance: Suzanne (Subdivision level 2 applied, 15,744 triangles, smooth) 2 cm
    above a 6 m ground plane, a 0.3 x 0.3 x 1.6 m pillar beside her (also 2 cm up: a face lying on
    the ground is black under it in Cycles at any distance, while a point there sees up through
    the pillar within a distance shorter than it) and a 16 x 1 x 4 m backdrop whose front face is
    11.5 m away (beyond 10 m from Suzanne, within it from the far side of the ground); uniform
    white world whose AO distance stays at Cycles' default, 10 m. The stored references bake AO at
    0.25, 1 and 10 m (see references.DISTANCE_SPECS)."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    scene.world.light_settings.distance = LOCAL_AO_DISTANCE
    ground = _plane("Ground", 6.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    suzanne = _suzanne("Suzanne")
    suzanne.rotation_euler = (math.radians(-25.0), 0.0, math.radians(25.0))
    _bake_transform(suzanne)
    _rest_on(suzanne, 0.0, gap=0.02)
    _bake_transform(suzanne)
    _unwrap(suzanne)
    _assign(suzanne, _material("SuzanneMaterial", (0.8, 0.8, 0.8)))
    bm = bmesh.new()
    _box(bm, (1.25, 0.35, 0.82), (0.3, 0.3, 1.6), yaw=math.radians(10.0))
    pillar = _from_bmesh("Pillar", bm)
    bm = bmesh.new()
    _box(bm, (0.0, 12.0, 2.0), (16.0, 1.0, 4.0))
    backdrop = _from_bmesh("Backdrop", bm)
    grey = _material("PropMaterial", (0.6, 0.6, 0.6))
    for obj in (pillar, backdrop):
        obj.data.shade_flat()
        _assign(obj, grey)
    _set_targets(scene, ["Suzanne", "Ground"])
    _active(suzanne)


# Selected to active: the settings the scene stores in Cycles' bake panel (and the references use).
S2A_EXTRUSION = 0.08
S2A_MAX_RAY_DISTANCE = 0.3
S2A_CAGE_OFFSET = 0.06


def build_selected_to_active(scene) -> None:
    """A low/high-poly pair for selected-to-active bakes, under the bundled sunset HDRI.

    High: Suzanne with Subdivision level 2 applied (smooth), its ears cut off (faces with
    |x| > 1.05 deleted: detail the low poly has and the high poly lacks, where rays miss).  Low
    (the target, active): the same Suzanne without subdivision (500 triangles, smooth), unwrapped;
    the subdivided surface lies up to a few centimetres inside it.  Cage: the low poly moved out by
    S2A_CAGE_OFFSET along its vertex normals (same faces), hidden from render so that it occludes
    nothing in other bakes.  Both rest 5 cm above a 6 m ground plane, which occludes.  Cycles' bake
    settings are stored: Selected to Active, Extrusion S2A_EXTRUSION, Max Ray Distance
    S2A_MAX_RAY_DISTANCE; High selected, Low active."""
    _world_hdri(scene, SUN_HDRI)
    ground = _plane("Ground", 6.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    turn = (math.radians(-20.0), 0.0, math.radians(15.0))
    low = _add(bpy.ops.mesh.primitive_monkey_add, "Low", size=2.0)
    high = _suzanne("High")
    bm = bmesh.new()
    bm.from_mesh(high.data)
    bmesh.ops.delete(bm, geom=[f for f in bm.faces if abs(f.calc_center_median().x) > 1.05], context="FACES")
    bm.to_mesh(high.data)
    bm.free()
    for obj in (low, high):
        obj.rotation_euler = turn
        _bake_transform(obj)
    # The same lift for both, so that the pair stays together: the low poly 5 cm above the ground.
    lift = 0.05 - min(v.co.z for v in low.data.vertices)
    for obj in (low, high):
        obj.location.z += lift
        _bake_transform(obj)
        obj.data.shade_smooth()
    _unwrap(low)
    _assign(low, _material("LowMaterial", (0.8, 0.8, 0.8)))
    _assign(high, _material("HighMaterial", (0.8, 0.8, 0.8)))

    cage_mesh = low.data.copy()
    cage_mesh.name = "Cage"
    normals = _get(cage_mesh.vertex_normals, "vector", np.float32, 3)
    co = _get(cage_mesh.vertices, "co", np.float32, 3) + S2A_CAGE_OFFSET * normals
    cage_mesh.vertices.foreach_set("co", co.ravel())
    cage_mesh.update()
    cage = bpy.data.objects.new("Cage", cage_mesh)
    scene.collection.objects.link(cage)
    cage.hide_render = True
    cage.display_type = "WIRE"

    bake = scene.render.bake
    bake.use_selected_to_active = True
    bake.cage_extrusion = S2A_EXTRUSION
    bake.max_ray_distance = S2A_MAX_RAY_DISTANCE
    bake.use_cage = False
    bake.cage_object = cage
    scene["sb_sources"] = ["High"]
    _set_targets(scene, ["Low"])
    _active(low)
    high.select_set(True)
    bpy.context.view_layer.objects.active = low


#: UDIM tiles of udim_strip's image: {tile: size}; cell k of the strip is unwrapped into tile k.
UDIM_TILES = {1001: 64, 1002: 64, 1011: 32}


def build_udim_strip(scene) -> None:
    """A UDIM target: a 3 m x 1 m strip of three cells, cell k unwrapped into the k-th tile of
    UDIM_TILES (1001, 1002, 1011: across and above), with a cube standing on the middle cell, a
    sphere over the first and a torus lying on the last, uniform white world.  The strip's
    material has an active Image Texture node with a 32-bit float tiled image "StripTiles"
    (tiles of UDIM_TILES' sizes, Non-Color, cleared to 0), what Cycles' UDIM bake writes into."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    bm = bmesh.new()
    uv_layer = bm.loops.layers.uv.new("UVMap")
    tiles = list(UDIM_TILES)
    for k, tile in enumerate(tiles):
        u0, v0 = (tile - 1001) % 10, (tile - 1001) // 10
        n = 4
        grid = {}
        for i in range(n + 1):
            for j in range(n + 1):
                x = -1.5 + k + i / n
                grid[i, j] = bm.verts.new((x, -0.5 + j / n, 0.0))
        for i in range(n):
            for j in range(n):
                face = bm.faces.new([grid[i, j], grid[i + 1, j], grid[i + 1, j + 1], grid[i, j + 1]])
                for loop in face.loops:
                    x, y = loop.vert.co.x + 1.5 - k, loop.vert.co.y + 0.5
                    loop[uv_layer].uv = (u0 + 0.05 + 0.9 * x, v0 + 0.05 + 0.9 * y)
    bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-6)
    strip = _from_bmesh("Strip", bm)
    material = _material("StripMaterial", (0.8, 0.8, 0.8))
    _assign(strip, material)
    image = bpy.data.images.new("StripTiles", UDIM_TILES[tiles[0]], UDIM_TILES[tiles[0]], alpha=True,
                                float_buffer=True, is_data=True, tiled=True)
    image.generated_color = (0.0, 0.0, 0.0, 0.0)
    image.tiles[0].number = tiles[0]
    with bpy.context.temp_override(edit_image=image):
        for tile in tiles[1:]:
            size = UDIM_TILES[tile]
            bpy.ops.image.tile_add(number=tile, count=1, color=(0.0, 0.0, 0.0, 0.0), width=size, height=size,
                                   float=True, alpha=True)
    image.colorspace_settings.name = "Non-Color"
    image.use_fake_user = True
    node = material.node_tree.nodes.new("ShaderNodeTexImage")
    node.name = "UDIM"
    node.image = image
    material.node_tree.nodes.active = node
    cube = _add(bpy.ops.mesh.primitive_cube_add, "Cube", size=0.5, location=(0.1, 0.05, 0.25),
                rotation=(0.0, 0.0, math.radians(20.0)))
    sphere = _add(bpy.ops.mesh.primitive_uv_sphere_add, "Sphere", segments=32, ring_count=16, radius=0.25,
                  location=(-1.0, 0.1, 0.45))
    torus = _add(bpy.ops.mesh.primitive_torus_add, "Torus", major_radius=0.3, minor_radius=0.08,
                 major_segments=32, minor_segments=12, location=(1.0, -0.05, 0.08))
    for obj in (cube, sphere, torus):
        _bake_transform(obj)
    sphere.data.shade_smooth()
    torus.data.shade_smooth()
    _set_targets(scene, ["Strip"])
    scene["sb_udim_tiles"] = tiles  # its UVs lie in these tiles, not in [0, 1]
    _active(strip)


# --------------------------------------------------------------------------- materials (issue 25)

def _packed_image(name: str, rgba: np.ndarray, data: bool) -> bpy.types.Image:
    """A float image from (H, W, 4) pixels (row 0 at the bottom), packed into the file."""
    height, width = rgba.shape[:2]
    image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True, is_data=data)
    image.colorspace_settings.name = "Non-Color" if data else "Linear Rec.709"
    image.pixels.foreach_set(np.ascontiguousarray(rgba, np.float32).ravel())
    image.pack()
    return image


def _bump_material(name: str, scale: float, strength: float, distance: float) -> bpy.types.Material:
    """Principled BSDF whose Normal is Noise Texture -> Bump (on the default Generated coordinates)."""
    mat = _material(name, (0.8, 0.8, 0.8))
    tree = mat.node_tree
    bsdf = next(n for n in tree.nodes if n.type == "BSDF_PRINCIPLED")
    noise = tree.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = scale
    bump = tree.nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = strength
    bump.inputs["Distance"].default_value = distance
    tree.links.new(noise.outputs["Fac"], bump.inputs["Height"])
    tree.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return mat


def build_bump_suzanne(scene) -> None:
    """A bump-mapped model: Suzanne (Subdivision level 2 applied, smooth) 5 cm above a 6 m plane,
    her material's Normal from Noise Texture (scale 6) -> Bump (strength 1, distance 0.1); uniform
    white world.  Cycles' AO and Diffuse bakes shade around the bumped normal."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    suzanne = _suzanne_over_ground()
    _assign(suzanne, _bump_material("BumpyMaterial", 6.0, 1.0, 0.1))
    _set_targets(scene, ["Suzanne"])
    _active(suzanne)


def normal_map_pixels(size: int = 256, cells: int = 8, slope: float = 0.8) -> np.ndarray:
    """(size, size, 4) tangent-space normal map of cells x cells smooth bumps (n * 0.5 + 0.5,
    alpha 1): the height in each cell is (1 + cos(pi r / 0.4)) / 2 within 0.4 of its centre (in
    cell units), scaled so that the steepest slope is ``slope`` (0.8: normals up to 39 degrees)."""
    y, x = (np.mgrid[0:size, 0:size] + 0.5) / size * cells
    fx, fy = x - np.floor(x) - 0.5, y - np.floor(y) - 0.5
    r = np.hypot(fx, fy)
    radius = 0.4
    # dh/dr of h = a (1 + cos(pi r / R)) / 2 is -a pi / (2 R) sin(pi r / R); its largest is `slope`.
    dh = np.where(r < radius, -slope * np.sin(np.pi * r / radius), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        gx, gy = np.where(r > 0, dh * fx / r, 0.0), np.where(r > 0, dh * fy / r, 0.0)
    n = np.stack([-gx, -gy, np.ones_like(fx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    rgba = np.ones((size, size, 4))
    rgba[..., :3] = n * 0.5 + 0.5
    return rgba


def build_normal_map(scene) -> None:
    """An image normal map in tangent space: a smooth UV sphere (radius 0.8, 2 cm above a 6 m
    plane, a 0.6 m box beside it) whose material's Normal is Image Texture (8 x 8 smooth bumps,
    256 x 256, Non-Color) -> Normal Map (tangent space, UVMap); uniform white world."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    ground = _plane("Ground", 6.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    sphere = _add(bpy.ops.mesh.primitive_uv_sphere_add, "Sphere", segments=64, ring_count=32, radius=0.8,
                  location=(0.0, 0.0, 0.82))
    _bake_transform(sphere)
    sphere.data.shade_smooth()
    _unwrap(sphere)
    mat = _material("NormalMapMaterial", (0.8, 0.8, 0.8))
    tree = mat.node_tree
    bsdf = next(n for n in tree.nodes if n.type == "BSDF_PRINCIPLED")
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = _packed_image("Domes", normal_map_pixels(), data=True)
    normal_map = tree.nodes.new("ShaderNodeNormalMap")
    normal_map.space = "TANGENT"
    normal_map.uv_map = "UVMap"
    tree.links.new(texture.outputs["Color"], normal_map.inputs["Color"])
    tree.links.new(normal_map.outputs["Normal"], bsdf.inputs["Normal"])
    _assign(sphere, mat)
    bm = bmesh.new()
    _box(bm, (1.05, 0.2, 0.3), (0.6, 0.6, 0.6), yaw=math.radians(20.0))
    box = _from_bmesh("Box", bm)
    box.data.shade_flat()
    _assign(box, _material("BoxMaterial", (0.6, 0.6, 0.6)))
    _set_targets(scene, ["Sphere"])
    _active(sphere)


def leaf_pixels(size: int = 256) -> np.ndarray:
    """(size, size, 4) a leaf: green, alpha 1 inside its outline (a pointed ellipse with a notch
    and a stem), 0 outside, over a one-texel ramp."""
    y, x = (np.mgrid[0:size, 0:size] + 0.5) / size
    u, v = x - 0.5, y - 0.55
    width = 0.3 * np.clip(1.0 - ((v / 0.42) ** 2), 0.0, 1.0) ** 0.7
    blade = width - np.abs(u)                         # > 0 inside the blade (in UV units)
    notch = np.hypot(u - 0.12, v - 0.05) - 0.06       # a round bite out of one side
    stem = 0.012 - np.abs(u)
    stem = np.where((v < -0.35) & (v > -0.52), stem, -1.0)
    inside = np.maximum(np.minimum(blade, notch), stem)
    alpha = np.clip(0.5 + inside * size, 0.0, 1.0)    # a ramp one texel wide
    rgba = np.zeros((size, size, 4))
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = 0.1, 0.45, 0.08
    rgba[..., 3] = alpha
    return rgba


#: Cycles lets a shadow ray through this many transparent surfaces (default 8) and blocks it beyond:
#: the foliage scene raises it so that the overlapping cards never reach it.
FOLIAGE_TRANSPARENT_BOUNCES = 64


def build_foliage(scene) -> None:
    """Alpha-cutout cards over a ground: 16 quads (0.8 m) with a leaf-shaped alpha texture (256 x
    256, Principled BSDF Alpha from the image's alpha), scattered 0.25-1.4 m above a 4 m plane at
    random tilts (seeded); uniform white world.  The ground is the target: AO under the leaves."""
    _world_uniform(scene, (1.0, 1.0, 1.0))
    scene.cycles.transparent_max_bounces = FOLIAGE_TRANSPARENT_BOUNCES
    ground = _plane("Ground", 4.0)
    _assign(ground, _material("GroundMaterial", (0.8, 0.8, 0.8)))
    mat = _material("LeafMaterial", (0.1, 0.45, 0.08))
    tree = mat.node_tree
    bsdf = next(n for n in tree.nodes if n.type == "BSDF_PRINCIPLED")
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = _packed_image("Leaf", leaf_pixels(), data=False)
    texture.image.alpha_mode = "STRAIGHT"
    tree.links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
    tree.links.new(texture.outputs["Alpha"], bsdf.inputs["Alpha"])
    rng = random.Random(25)
    for i in range(16):
        card = _plane(f"Card.{i:02d}", 0.8)
        card.location = (rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(0.25, 1.4))
        card.rotation_euler = (math.radians(rng.uniform(-60, 60)), math.radians(rng.uniform(-30, 30)),
                               math.radians(rng.uniform(0, 360)))
        _bake_transform(card)
        _assign(card, mat)
    _set_targets(scene, ["Ground"])
    _active(ground)


SCENES = {
    "sphere_plane": build_sphere_plane,
    "suzanne_sunset": build_suzanne_sunset,
    "room_window": build_room_window,
    "instanced_cluster": build_instanced_cluster,
    "cad_part": build_cad_part,
    "vertex_scene": build_vertex_scene,
    "demo": build_demo,
    "contact": build_contact,
    "local_ao": build_local_ao,


    "selected_to_active": build_selected_to_active,
    "udim_strip": build_udim_strip,
    "lamp_sun": build_lamp_sun,
    "lamp_point": build_lamp_point,
    "lamp_spot": build_lamp_spot,
    "lamp_area": build_lamp_area,
    "lamp_emission": build_lamp_emission,
    "bump_suzanne": build_bump_suzanne,
    "normal_map": build_normal_map,
    "foliage": build_foliage,
    "bounce_room": build_bounce_room,
    "bounce_courtyard": build_bounce_courtyard,
    "bounce_overhang": build_bounce_overhang,
    "bounce_colour": build_bounce_colour,
}


# --------------------------------------------------------------------------- entry points


def scene_path(name: str, out_dir: str | Path | None = None) -> Path:
    return Path(out_dir or HERE) / f"{name}.blend"


def generate(names=None, out_dir=None) -> list[Path]:
    """Build the named scenes (default: all) and save them as <out_dir>/<name>.blend."""
    names = list(SCENES) if names is None else list(names)
    unknown = [n for n in names if n not in SCENES]
    if unknown:
        raise ValueError(f"unknown scene(s) {unknown}; known: {sorted(SCENES)}")
    out = Path(out_dir or HERE)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names:
        scene = _reset()
        scene.name = name
        SCENES[name](scene)
        for mesh in bpy.data.meshes:
            _canonical_order(mesh)
        scene["sb_generator"] = "blend_scenes/generate.py"
        path = scene_path(name, out)
        bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False, compress=True)
        written.append(path)
    bpy.ops.wm.read_factory_settings(use_empty=True)  # leave no scene open on our files
    return written


def ensure_scenes(names=None, out_dir=None) -> list[Path]:
    """Generate only the scenes whose .blend is missing; returns the paths of all of them."""
    names = list(SCENES) if names is None else list(names)
    missing = [n for n in names if not scene_path(n, out_dir).is_file()]
    if missing:
        generate(missing, out_dir)
    return [scene_path(n, out_dir) for n in names]


def mesh_checksum(mesh) -> str:
    """SHA-256 of a mesh's geometry, UVs and attributes (values, not pointers)."""
    h = hashlib.sha256()

    def add(seq, attr, dtype, width):
        a = np.empty(len(seq) * width, dtype=dtype)
        seq.foreach_get(attr, a)
        if a.dtype.kind == "f":  # to 1e-6, so last-bit differences between CPUs do not count
            a = np.round(a.astype(np.float64), 6) + 0.0  # + 0.0 turns -0.0 into 0.0
        h.update(a.tobytes())

    add(mesh.vertices, "co", np.float32, 3)
    add(mesh.loops, "vertex_index", np.int32, 1)
    add(mesh.polygons, "loop_start", np.int32, 1)
    for uv in sorted(mesh.uv_layers, key=lambda u: u.name):
        h.update(uv.name.encode())
        add(uv.data, "uv", np.float32, 2)
    for attr in sorted(mesh.attributes, key=lambda a: a.name):
        h.update(f"{attr.name}:{attr.domain}:{attr.data_type}".encode())
    return h.hexdigest()


def scene_checksums() -> dict[str, str]:
    """Checksums of the open file: every evaluated mesh instance (name, transform, geometry)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    out: dict[str, str] = {}
    per_mesh: dict[str, str] = {}
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type != "MESH":
            continue
        mesh = ob.data
        key = mesh.name
        if key not in per_mesh:
            per_mesh[key] = mesh_checksum(mesh)
        m = [round(x, 5) for row in inst.matrix_world for x in row]
        name = ob.name if not inst.is_instance else f"{inst.parent.name}/{ob.name}#{len(out)}"
        out[name] = hashlib.sha256(f"{per_mesh[key]}{m}".encode()).hexdigest()
    for ob in bpy.context.scene.objects:
        if ob.type == "MESH" and ob.name not in out:
            out[ob.name] = mesh_checksum(ob.data)
    for ob in bpy.context.scene.objects:
        if ob.type == "LIGHT":
            out[ob.name] = light_checksum(ob)
    return out


def light_checksum(ob) -> str:
    """SHA-256 of a lamp's transform and the settings Cycles reads (to 1e-6)."""
    data = ob.data
    names = ("type", "energy", "color", "exposure", "use_temperature", "temperature", "normalize", "use_shadow",
             "shadow_soft_size", "use_soft_falloff", "angle", "spot_size", "spot_blend", "shape", "size", "size_y",
             "spread")
    values = []
    for name in names:
        value = getattr(data, name, None)
        if value is None:
            continue
        if hasattr(value, "__len__") and not isinstance(value, str):
            value = [round(float(x), 6) + 0.0 for x in value]
        elif isinstance(value, float):
            value = round(value, 6) + 0.0
        values.append((name, value))
    matrix = [round(x, 5) + 0.0 for row in ob.matrix_world for x in row]
    return hashlib.sha256(f"{values}{matrix}".encode()).hexdigest()


def _script_argv(argv: list[str]) -> list[str]:
    # Under `blender -b --python generate.py -- ...` our arguments follow the "--"; everything
    # before it is Blender's. The pip module has no binary, and its argv is all ours.
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return [] if bpy.app.binary_path else argv


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=sorted(SCENES),
                        help="generate only these scenes")
    parser.add_argument("--out", type=Path, default=None, help=f"output folder (default {HERE})")
    parser.add_argument("--missing", action="store_true", help="only scenes whose .blend is missing")
    args = parser.parse_args(_script_argv(sys.argv[1:] if argv is None else argv))
    if args.missing:
        paths = ensure_scenes(args.only, args.out)
    else:
        paths = generate(args.only, args.out)
    for p in paths:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
