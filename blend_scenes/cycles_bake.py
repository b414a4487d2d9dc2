"""Cycles bakes as numpy arrays: the reference that every Silhouette Bake output is checked against.

    pixels, seconds = bake_cycles("blend_scenes/sphere_plane.blend", "Ground", "AO",
                                  size=128, samples=1024)

``bake_cycles`` sets up Cycles for a reference (CPU, adaptive sampling off, denoising off,
clamping off, a fixed seed, AO distance beyond the scene), bakes one object and returns the
linear float result plus the wall time of the bake operator alone. ``bake_image`` and
``bake_vertex_colors`` do the same on the file that is already open, so several bakes can share
one load; each leaves the file as it found it (image nodes, images and helper materials removed,
active colour attribute restored) apart from the render settings.

Bake types: "AO" is Cycles' AO bake; "DIFFUSE_DIRECT" is type DIFFUSE with
``pass_filter={'DIRECT'}`` and no COLOR, i.e. E/pi, the irradiance divided by pi;
"DIFFUSE_DIRECT_INDIRECT" adds INDIRECT to that filter: E/pi with the light that bounced off other
surfaces (up to the scene's ``cycles.diffuse_bounces``), the reference of bounced light; "GLOSSY_DIRECT"
is type GLOSSY with ``pass_filter={'DIRECT'}`` and no COLOR: the glossy BSDF's direct light with its
colour divided out, each point seen along its shading normal (see addon/glossy.py).

Conventions, verified with bpy 5.0.1 (Cycles on the CPU); ``tests/test_cycles_conventions.py``
re-checks each of them on tiny scenes:

- **Values are linear.** The image is a 32-bit float buffer marked Non-Color, so no view or
  colour transform touches it. A uniform world of colour (0.25, 0.5, 0.75) with no occluder gives
  exactly that colour in the DIFFUSE_DIRECT bake (to 3e-8); AO under open sky gives 1.0. Neither
  depends on the material: a Principled base colour of 0.2 still gives 1.0 (adding COLOR to the
  pass filter multiplies by the layered diffuse albedo, 0.1925 there).
- **Texel centres.** Pixel (i, j) (column i, row j, row 0 at the bottom, as ``Image.pixels``
  stores it) is centred at UV ((i + 0.5)/W, (j + 0.5)/H): a POSITION bake at 1 sample on a plane
  whose UVs span [0, 1]^2 lands within 0.002 texel of that point (Blender's rasteriser samples
  at (i + 0.501, j + 0.502), see addon/texels.py). With more than one sample, Cycles jitters
  each sample uniformly over a box of +-1/4 texel around that point (half the texel's width:
  bake.cc halves the UV differentials it passes on), mapped through the triangle: an emission
  step edge through a texel's centre bakes to 0.5 (0.504 at 256 spp), one 0.1 texel past it
  to 0.30 and one 0.3 texel past it to 0 (a whole-texel box would give 0.4 and 0.2). The box
  is clipped to the triangle that owns the texel's centre (a jitter that leaves it is drawn
  again, up to 10 times, then the centre is used), so a texel cut by a triangle edge averages
  only its owner's part (the plane's diagonal through that texel: 0.266 at 256 spp where a
  full-box mean is 0.5 and the owner's half gives 0.25).
  A reference texel is therefore a box-filtered mean, not a point sample at its centre; the two
  differ where the signal bends within a texel (contact shadows, creases, texels holding many
  small triangles).
- **Which texels are baked.** A texel is baked iff its centre lies inside a UV triangle. The
  others keep whatever the image held: this module pre-fills (0, 0, 0, 0) and bakes with
  ``use_clear=False``, so with ``margin=0`` the alpha channel is the coverage mask (Cycles writes
  alpha 1). Note: the operator otherwise inherits ``scene.render.bake.use_clear``, which defaults
  to True and clears to (0, 0, 0, 1), so alpha would be 1 everywhere.
- **Margin.** ``margin=m`` (type EXTEND) fills m rings of texels around each island with copies
  of the edge values, alpha 1 included, so margin texels are indistinguishable from baked ones.
  References are stored with margin 0.
- **Which normal AO uses.** AO = (1/pi) * integral over the *shading*-normal hemisphere of
  V_d(w) (n_s . w) dw, with cosine-weighted rays from the (interpolated or custom) shading normal
  n_s; rays that point below the geometric surface are traced like the others. Evidence: a quad
  with custom normals tilted 45 degrees bakes AO 1.0 alone and 0.857 ((1 + cos 45)/2 = 0.854)
  with a ground plane 0.1 below it; a wall on the side the normal leans to gives 0.152
  ((1 - sin 45)/2 = 0.146). On a smooth-shaded convex low-poly icosphere AO is exactly 1: such
  rays leave past the neighbouring faces.
- **Which normal DIFFUSE_DIRECT uses.** Also n_s for the cosine, but light from below the
  geometric surface is dropped: E/pi = (1/pi) * integral of L V max(n_s . w, 0) [n_g . w > 0] dw.
  The tilted quad alone bakes 0.8537 (= (1 + cos 45)/2) under a white world where AO gives 1.0,
  and the smooth icosphere bakes down to 0.906. So AO and white-world DIFFUSE_DIRECT agree on
  flat-shaded surfaces and differ where n_s leans away from n_g.
- **``world.light_settings.distance``** is the AO rays' maximum length in world units (a ray
  length, not a height or a falloff): hits farther away count as unoccluded. Under a 0.5 m
  square occluder 0.5 above, texels within 0.09 m of the point below its centre bake AO 1.0
  with distance 0.4, 0.776 with 0.6 (only the occluder's middle is within reach), 0.766 with
  1e4 (closed form 0.761 at the exact centre). DIFFUSE_DIRECT
  ignores it (0.766 in all three). The default of 10 cuts AO in larger scenes, so
  ``configure_cycles`` sets ``max(1000, 100 * scene diagonal)`` unless told otherwise.
- **Vertex colours.** ``target="VERTEX_COLORS"`` bakes into the mesh's active colour attribute.
  For a corner-domain attribute each face corner is sampled at its vertex, nudged into the face
  by about 4e-5 of the object's size; a point-domain attribute gets the plain mean of its
  vertex's corner values (per face corner, not per triangle): on a floating cube the point bake
  equals the mean of the corner bake to 4 decimals (0.3354 vs a triangle-weighted 0.3773).
- **Quirk: data passes are not normalised by the sample count.** A POSITION bake at 2 or 16
  samples returns the *sum* of the per-sample positions (16 x the position at 16 spp); AO,
  EMIT, NORMAL and DIFFUSE are averaged. Bake POSITION at 1 sample.
"""
from __future__ import annotations

import time
from pathlib import Path

import bpy
import numpy as np

BAKE_TYPES = ("AO", "DIFFUSE_DIRECT", "DIFFUSE_DIRECT_INDIRECT", "GLOSSY_DIRECT")
# Plain Cycles bake types, accepted too for checking the conventions above (see the quirk).
DIAGNOSTIC_TYPES = ("EMIT", "POSITION", "NORMAL", "DIFFUSE_COLOR")
TARGETS = ("IMAGE", "VERTEX_COLORS")
_IMAGE_NAME = "SB_CyclesBake"
_NODE_NAME = "SB_CyclesBakeTarget"
_MATERIAL_NAME = "SB_CyclesBakeMaterial"


def _ensure_nodes(idblock) -> None:
    # Blender 5.0 always uses nodes and deprecates the flag; 4.x needs it switched on.
    if bpy.app.version < (5, 0, 0) and not idblock.use_nodes:
        idblock.use_nodes = True


def scene_diagonal(scene=None) -> float:
    """Diagonal of the world-space bounds of every rendered mesh, instances included."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for inst in depsgraph.object_instances:
        if inst.object.type != "MESH":
            continue
        m = np.array(inst.matrix_world)
        box = np.c_[np.array(inst.object.bound_box), np.ones(8)] @ m.T
        lo = np.minimum(lo, box[:, :3].min(axis=0))
        hi = np.maximum(hi, box[:, :3].max(axis=0))
    return float(np.linalg.norm(hi - lo)) if np.all(np.isfinite(lo)) else 0.0


def configure_cycles(scene, samples: int, seed: int = 0, ao_distance: float | None = None) -> float:
    """Reference settings: CPU, fixed samples, no adaptive sampling, denoising or clamping.

    Returns the AO distance written to ``scene.world.light_settings.distance``; None means
    "unbounded", i.e. max(1000, 100 x the scene's diagonal).
    """
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = int(samples)
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = int(seed)
    c.use_animated_seed = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    scene.render.threads_mode = "AUTO"
    if ao_distance is None:
        ao_distance = max(1000.0, 100.0 * scene_diagonal(scene))
    if scene.world is None:
        raise ValueError("the scene has no world; Cycles would bake against black")
    scene.world.light_settings.distance = float(ao_distance)
    return float(ao_distance)


def _operator_type(bake_type: str) -> tuple[str, set]:
    if bake_type == "AO":
        return "AO", set()
    if bake_type == "DIFFUSE_DIRECT":
        return "DIFFUSE", {"DIRECT"}
    if bake_type == "DIFFUSE_DIRECT_INDIRECT":
        return "DIFFUSE", {"DIRECT", "INDIRECT"}
    if bake_type == "DIFFUSE_COLOR":
        return "DIFFUSE", {"COLOR"}
    if bake_type == "GLOSSY_DIRECT":
        return "GLOSSY", {"DIRECT"}
    if bake_type in DIAGNOSTIC_TYPES:
        return bake_type, set()
    raise ValueError(f"bake_type must be one of {BAKE_TYPES + DIAGNOSTIC_TYPES}, got {bake_type!r}")


def _select_only(obj) -> None:
    # select_all syncs the view layer; a plain loop over view_layer.objects can touch stale
    # bases (it crashed bpy 5.0.1 once in a while after a collection was excluded).
    if bpy.context.view_layer.objects.active is not None and bpy.context.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def _mesh_object(name: str):
    obj = bpy.data.objects.get(name)
    if obj is None:
        meshes = sorted(o.name for o in bpy.data.objects if o.type == "MESH")
        raise ValueError(f"object {name!r} not found; mesh objects: {meshes}")
    if obj.type != "MESH":
        raise ValueError(f"object {name!r} is a {obj.type}, not a mesh")
    return obj


def _run_bake(obj, bake_type: str, selected_to_active: dict | None = None, **kwargs) -> float:
    op_type, pass_filter = _operator_type(bake_type)
    _select_only(obj)
    kwargs["use_selected_to_active"] = False
    if selected_to_active is not None:
        # Cycles bakes the other selected objects into the active one.
        for name in selected_to_active["sources"]:
            _mesh_object(name).select_set(True)
        bpy.context.view_layer.objects.active = obj
        cage = selected_to_active.get("cage") or ""
        kwargs.update(use_selected_to_active=True, cage_extrusion=float(selected_to_active.get("extrusion", 0.0)),
                      max_ray_distance=float(selected_to_active.get("max_ray_distance", 0.0)),
                      use_cage=bool(cage or selected_to_active.get("use_cage", False)), cage_object=cage)
    if pass_filter:
        kwargs["pass_filter"] = pass_filter
    if op_type == "NORMAL":
        kwargs["normal_space"] = "OBJECT"  # written as n * 0.5 + 0.5
    started = time.perf_counter()
    result = bpy.ops.object.bake(type=op_type, **kwargs)
    seconds = time.perf_counter() - started
    if result != {"FINISHED"}:
        raise RuntimeError(f"Cycles bake of {obj.name!r} returned {result}")
    return seconds


def bake_image(obj_name: str, bake_type: str, size=128, samples: int = 256, uv_map: str = "UVMap",
               margin: int = 0, seed: int = 0, ao_distance: float | None = None,
               selected_to_active: dict | None = None, margin_type: str = "EXTEND"):
    """Bake one object of the open file into a float image; returns (pixels, seconds, distance).

    pixels: float32 (H, W, 4), row 0 at the bottom (Blender's order), RGB linear, alpha 1 on
    baked texels and 0 elsewhere (when margin is 0).  ``selected_to_active``: {"sources": [names],
    "extrusion", "max_ray_distance", "cage" (a name), "use_cage"} bakes those sources into the
    object with Cycles' Selected to Active (a texel whose ray finds no source keeps alpha 0).
    ``margin_type``: Blender's EXTEND or ADJACENT_FACES.
    """
    width, height = (size, size) if np.isscalar(size) else (int(size[0]), int(size[1]))
    obj = _mesh_object(obj_name)
    mesh = obj.data
    if uv_map not in mesh.uv_layers:
        raise ValueError(f"{obj_name!r} has no UV map {uv_map!r}; it has {[u.name for u in mesh.uv_layers]}")
    scene = bpy.context.scene
    distance = configure_cycles(scene, samples, seed, ao_distance)

    image = bpy.data.images.new(_IMAGE_NAME, width, height, alpha=True, float_buffer=True, is_data=True)
    image.colorspace_settings.name = "Non-Color"
    image.generated_color = (0.0, 0.0, 0.0, 0.0)
    added_slot = False
    if not mesh.materials:
        mesh.materials.append(None)
        added_slot = True
    created, nodes = [], []
    try:
        for i, mat in enumerate(mesh.materials):
            if mat is None:
                mat = bpy.data.materials.new(_MATERIAL_NAME)
                _ensure_nodes(mat)
                mesh.materials[i] = mat
                created.append((i, mat))
            _ensure_nodes(mat)
            node = mat.node_tree.nodes.new("ShaderNodeTexImage")
            node.name = _NODE_NAME
            node.image = image
            mat.node_tree.nodes.active = node
            nodes.append((mat, node))
        seconds = _run_bake(obj, bake_type, selected_to_active, width=width, height=height, margin=margin,
                            margin_type=margin_type, use_clear=False, target="IMAGE_TEXTURES",
                            save_mode="INTERNAL", uv_layer=uv_map)
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        for mat, node in nodes:
            mat.node_tree.nodes.remove(node)
        for i, mat in created:
            mesh.materials[i] = None
            bpy.data.materials.remove(mat)
        if added_slot:
            mesh.materials.pop()
        bpy.data.images.remove(image)
    return pixels.reshape(height, width, 4), seconds, distance


def read_tiles(image) -> dict:
    """{tile number: float32 (H, W, 4) pixels, row 0 at the bottom} of a tiled image: its tiles
    saved as OpenEXR files into a temporary folder (``Image.pixels`` reaches only the first)."""
    import shutil
    import tempfile

    import OpenImageIO as oiio

    folder = tempfile.mkdtemp(prefix="sb-tiles-")
    file_format = image.file_format
    try:
        image.file_format = "OPEN_EXR"
        image.save(filepath=str(Path(folder) / "tile.<UDIM>.exr"))
        out = {}
        for tile in image.tiles:
            reader = oiio.ImageInput.open(str(Path(folder) / f"tile.{tile.number}.exr"))
            out[tile.number] = np.ascontiguousarray(reader.read_image("float")[::-1], dtype=np.float32)
            reader.close()
        return out
    finally:
        image.file_format = file_format
        shutil.rmtree(folder, ignore_errors=True)


def bake_tiled_image(obj_name: str, bake_type: str, samples: int = 256, margin: int = 0, seed: int = 0,
                     ao_distance: float | None = None, uv_map: str = "UVMap"):
    """Bake one object of the open file into the UDIM tile set of its material's active Image
    Texture node (as the file has it, cleared to 0 there); returns ({tile: pixels}, seconds,
    distance) with pixels float32 (H, W, 4), row 0 at the bottom, alpha 1 on baked (and margin)
    texels.  The tiles keep the bake: reopen the file before the next one."""
    obj = _mesh_object(obj_name)
    material = obj.data.materials[0]
    image = material.node_tree.nodes.active.image
    if image is None or image.source != "TILED":
        raise ValueError(f"{obj_name!r}: the active Image Texture node has no tiled image")
    distance = configure_cycles(bpy.context.scene, samples, seed, ao_distance)
    seconds = _run_bake(obj, bake_type, None, margin=margin, margin_type="EXTEND", use_clear=False,
                        target="IMAGE_TEXTURES", save_mode="INTERNAL", uv_layer=uv_map)
    return read_tiles(image), seconds, distance


def bake_vertex_colors(obj_name: str, bake_type: str, attribute: str | None = None,
                       samples: int = 256, seed: int = 0, ao_distance: float | None = None):
    """Bake into a colour attribute of the open file; returns (values, seconds, distance, domain).

    values: float32 (N, 4), one row per vertex (domain POINT) or per face corner (CORNER), in the
    attribute's order. attribute=None uses the active colour attribute.
    """
    obj = _mesh_object(obj_name)
    colors = obj.data.color_attributes
    name = attribute or (colors.active_color.name if colors.active_color else None)
    if name is None or name not in colors:
        raise ValueError(f"{obj_name!r} has no colour attribute {name!r}; it has {[a.name for a in colors]}")
    scene = bpy.context.scene
    distance = configure_cycles(scene, samples, seed, ao_distance)
    previous = colors.active_color
    colors.active_color = colors[name]
    try:
        seconds = _run_bake(obj, bake_type, target="VERTEX_COLORS")
        attr = colors[name]  # look it up again: the bake may have reallocated the layer
        values = np.empty(len(attr.data) * 4, dtype=np.float32)
        attr.data.foreach_get("color", values)
        domain = attr.domain
    finally:
        if previous is not None and previous.name in colors:
            colors.active_color = colors[previous.name]
    return values.reshape(-1, 4), seconds, distance, domain


def open_blend(blend_path) -> None:
    path = Path(blend_path)
    if not path.is_file():
        raise FileNotFoundError(f"no such .blend: {path}")
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)


def bake_cycles(blend_path, object_name: str, bake_type: str = "AO", size=128, samples: int = 256,
                uv_map: str = "UVMap", margin: int = 0, target: str = "IMAGE",
                attribute: str | None = None, seed: int = 0, ao_distance: float | None = None):
    """Open blend_path (None: use the open file), bake object_name with Cycles, return (array, seconds).

    target "IMAGE": array is float32 (H, W, 4), row 0 at the bottom, alpha = coverage when
    margin is 0. target "VERTEX_COLORS": float32 (N, 4) per vertex or per corner, following the
    domain of ``attribute`` (default: the active colour attribute). seconds is the wall time of
    the bake operator alone (not the file load).
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    if blend_path is not None:
        open_blend(blend_path)
    if target == "IMAGE":
        pixels, seconds, _ = bake_image(object_name, bake_type, size, samples, uv_map, margin,
                                        seed, ao_distance)
        return pixels, seconds
    values, seconds, _, _ = bake_vertex_colors(object_name, bake_type, attribute, samples, seed,
                                               ao_distance)
    return values, seconds
