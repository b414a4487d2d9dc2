"""Seeded fuzzing at the add-on boundary (issue 23): random defects injected into real meshes
(``../shared/models``) and into the demo scene, each defective scene baked by the add-on and by
Cycles, and the invariants of the defect corpus checked.

    python3 build.py fuzz [--seeds N] [--first S]     many seeds (the nightly run)
    tests/test_defect_fuzz.py                          a few seeds on every test run (CI)

A seed picks a scene (teapot, spot or beast on a ground plane with a box beside it, or the demo),
a target (the model or the ground), a target kind (texels, or now and then vertex colours), and one
to three defects from ``DEFECTS``, each injected into a random object: NaN, infinite or far-flung
vertices, faces collapsed to no area, duplicated, flipped or folded faces, fins (non-manifold
edges), loose vertices and edges, a zero or negative scale on one axis, NaN, stretched or collapsed
UVs, a missing UV map, modifiers that leave no faces or decimate to folds, the model's lowest
vertices moved exactly into the ground's plane, the whole scene moved far from the origin.

The invariants, for every seed:

1. The bake ends in success, or in one line (``BakeError`` through the API; exit 1 or 2 and one
   ``error:`` line through the CLI) that names an object of the scene; never "unexpected".
2. On success every value written is finite and in [0, 1] (AO).
3. Every object whose evaluated triangles reach a non-finite or far-flung vertex (an independent
   scan of the evaluated meshes here, ``scan_meshes``) is named in a "Left out:" line of the plan.
4. Unless the plan notes that the target is scaled 0 on an axis (a closed mesh pressed flat: faces
   turned edge-on that Cycles bakes as unoccluded) or the scan finds triangles through a finite or
   infinite far-flung corner (which the plan lists as left out: Cycles hits such a sheet or not by
   rounding, ``Scan.beyond_precision``), against Cycles (two halves of 128 spp, 32 x 32
   texels or every vertex): AO RMSE within ``EXCESS_BOUND`` over Cycles' own noise on what both
   bake, but for the texels or vertices of faces that the plan notes are wound against their
   normals or lie exactly on one another (Cycles bakes those otherwise, or by rounding) and the
   vertices of triangles the scan finds unusable (their corners there have no value); texels
   Cycles bakes and ours leaves out only where the plan says target triangles were left out; no
   texel that only ours bakes.  Ours takes 8 x 8 points in Cycles' texel footprint (``FOOTPRINT``):
   on these meshes without a defect 4 x 4 leaves at most 0.009 over Cycles' noise, and 2 x 2 0.03
   on the teapot, but a defect that folds a surface through a texel's footprint (a decimated
   Suzanne, seed 1090) puts an edge of full occlusion inside it, whose share of the footprint 4 x 4
   points resolve to about a quarter: 0.0233 there, 0.0140 with 8 x 8 (ours agrees with rays cast
   from its own points: 0.343 against 0.346 on one such texel).

Every seed is deterministic (its own ``numpy`` generator; the teapot is unwrapped with the scene
generator's deterministic unwrap).
"""
from __future__ import annotations

import argparse
import io
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT.parent / "shared" / "models"
DEMO = ROOT / "blend_scenes" / "demo.blend"
SCENES = ("teapot", "spot", "beast", "demo")
SIZE = 32
RESOLUTION = 32
HALF_SAMPLES = 128
EXCESS_BOUND = 0.02
FOOTPRINT = 8       # points per axis in Cycles' footprint of a texel (docstring, invariant 4)
FAR = 1e9           # a vertex this far from the scene's centre is far-flung (the injected ones are >= 1e10)


@dataclass
class Outcome:
    """What one seed did, and which invariants it broke (``problems``)."""

    seed: int
    scene: str
    target: str
    kind: str
    defects: list[str] = field(default_factory=list)
    status: str = ""                 # baked, or error: <the line>
    left_out: list[str] = field(default_factory=list)
    texels: int = 0
    missing: int = 0
    rmse: float = float("nan")
    noise: float = float("nan")
    excess: float = float("nan")
    seconds: float = 0.0
    problems: list[str] = field(default_factory=list)

    def line(self) -> str:
        figures = (f"{self.texels} {'texels' if self.kind == 'IMAGE' else 'vertices'}, excess {self.excess:.4f}"
                   + (f" ({self.status[len('baked, '):]})" if self.status != "baked" else "")
                   if self.status.startswith("baked") else self.status)
        return (f"seed {self.seed:4d} {self.scene:6s} {self.kind:6s} {self.target:8s} [{'; '.join(self.defects)}]: "
                f"{figures}" + (f"; {len(self.left_out)} left-out lines" if self.left_out else "")
                + "".join(f"\n    PROBLEM: {p}" for p in self.problems))


# --------------------------------------------------------------------------- base scenes

def _bpy():
    import bpy

    return bpy


def build_base(name: str, path: Path) -> None:
    """A base scene saved to ``path``: a real mesh 1.2 m across standing 1 cm above a 4 m ground (a grid
    of 8 x 8 quads), with a 0.5 m box beside it, under a white world; or the demo scene as generated."""
    bpy = _bpy()
    from blend_scenes import generate
    from tests import defect_scenes as ds

    if name == "demo":
        bpy.ops.wm.open_mainfile(filepath=str(DEMO), load_ui=False)
        bpy.ops.wm.save_as_mainfile(filepath=str(path))
        return
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    ds.white_world(bpy)
    bpy.ops.wm.obj_import(filepath=str(MODELS / f"{name}.obj"))
    model = bpy.context.selected_objects[0]
    model.name = "Model"
    co = np.array([v.co[:] for v in model.data.vertices])
    co = (co - (co.max(axis=0) + co.min(axis=0)) / 2) * (1.2 / np.ptp(co, axis=0).max())
    co[:, 2] += 0.01 - co[:, 2].min()
    model.data.vertices.foreach_set("co", co.astype(np.float32).ravel())
    model.data.update()
    model.data.shade_smooth()
    if not model.data.uv_layers:
        generate._unwrap(model)
    layer = model.data.uv_layers[0]
    layer.name = "UVMap"
    uv = np.array([d.uv[:] for d in layer.data])
    if uv.min() < 0.0 or uv.max() > 1.0:  # the beast's UVs span tiles: the same layout, squeezed into [0, 1]
        uv = (uv - uv.min(axis=0)) / np.ptp(uv, axis=0).max()
        layer.data.foreach_set("uv", uv.astype(np.float32).ravel())
    ds.ground(bpy, subdivisions=8)
    ds.cube(bpy, "Box", size=0.5, location=(1.1, -0.6, 0.25))
    bpy.ops.wm.save_as_mainfile(filepath=str(path))


def available_scenes() -> list[str]:
    have = [name for name in SCENES[:-1] if (MODELS / f"{name}.obj").is_file()]
    return have + (["demo"] if DEMO.is_file() else [])


# --------------------------------------------------------------------------- defects

def _mesh_data(obj):
    mesh = obj.data
    vertices = np.array([v.co[:] for v in mesh.vertices], float).reshape(-1, 3)
    faces = [list(p.vertices) for p in mesh.polygons]
    uvs = None
    if mesh.uv_layers:
        uvs = np.array([d.uv[:] for d in mesh.uv_layers[0].data], float).reshape(-1, 2)
    smooth = [p.use_smooth for p in mesh.polygons]
    return vertices, faces, uvs, smooth


def _rebuild(obj, vertices, faces, uvs, smooth, edges=()):
    """Replace the object's mesh by raw vertices and faces (nothing merged or validated)."""
    bpy = _bpy()
    materials = list(obj.data.materials)
    mesh = bpy.data.meshes.new(obj.data.name)
    mesh.from_pydata([tuple(map(float, v)) for v in vertices], list(edges), [tuple(f) for f in faces])
    if uvs is not None:
        layer = mesh.uv_layers.new(name="UVMap")
        layer.data.foreach_set("uv", np.asarray(uvs, np.float32).ravel())
    mesh.polygons.foreach_set("use_smooth", np.asarray(smooth, bool))
    for material in materials:
        mesh.materials.append(material)
    obj.data = mesh


def _corner_uvs(faces, uvs):
    """Per-face lists of the corner UV rows (faces are in the mesh's corner order)."""
    out, start = [], 0
    for face in faces:
        out.append(list(range(start, start + len(face))))
        start += len(face)
    return out


def _vertex_value(rng, kind):
    if kind == "NaN":
        return math.nan
    if kind == "inf":
        return math.inf if rng.random() < 0.5 else -math.inf
    return float(rng.choice([-1, 1]) * 10.0 ** rng.uniform(10, 30))


def _bad_vertices(kind):
    def inject(rng, obj):
        count = int(rng.integers(1, 4))
        for index in rng.choice(len(obj.data.vertices), size=min(count, len(obj.data.vertices)), replace=False):
            co = list(obj.data.vertices[int(index)].co)
            for axis in range(3) if rng.random() < 0.5 else [int(rng.integers(3))]:
                co[axis] = _vertex_value(rng, kind)
            obj.data.vertices[int(index)].co = co
        obj.data.update()
        return f"{count} {kind} vertices in {obj.name}"
    return inject


def _collapse_faces(rng, obj):
    count = int(rng.integers(1, 6))
    for index in rng.choice(len(obj.data.polygons), size=min(count, len(obj.data.polygons)), replace=False):
        polygon = obj.data.polygons[int(index)]
        first = obj.data.vertices[polygon.vertices[0]].co.copy()
        second = obj.data.vertices[polygon.vertices[1]].co.copy()
        for k, v in enumerate(polygon.vertices[2:]):  # onto the line of its first edge: no area
            obj.data.vertices[v].co = first.lerp(second, 0.3 + 0.2 * k)
    obj.data.update()
    return f"{count} faces of {obj.name} collapsed to no area"


def _duplicate_or_flip(mode):
    def inject(rng, obj):
        vertices, faces, uvs, smooth = _mesh_data(obj)
        corners = _corner_uvs(faces, uvs)
        chosen = rng.choice(len(faces), size=min(len(faces), int(rng.integers(1, 40))), replace=False)
        new_faces, new_corners, new_smooth = list(faces), list(corners), list(smooth)
        for index in chosen:
            if mode == "flip":
                new_faces[index] = faces[index][::-1]
                new_corners[index] = corners[index][::-1]
            else:
                new_faces.append(faces[index][::-1] if rng.random() < 0.5 else faces[index])
                new_corners.append(corners[index])
                new_smooth.append(smooth[index])
        order = [c for face in new_corners for c in face]
        _rebuild(obj, vertices, new_faces, None if uvs is None else uvs[order], new_smooth)
        return f"{len(chosen)} faces of {obj.name} {'flipped' if mode == 'flip' else 'duplicated'}"
    return inject


def _fins_and_loose(rng, obj):
    vertices, faces, uvs, smooth = _mesh_data(obj)
    corners = _corner_uvs(faces, uvs)
    extra_v, extra_f, extra_c = [], [], []
    for index in rng.choice(len(faces), size=min(len(faces), 3), replace=False):
        a, b = faces[index][0], faces[index][1]
        tip = (vertices[a] + vertices[b]) / 2 + rng.normal(0, 0.1, 3)
        extra_v.append(tip)
        extra_f.append([a, b, len(vertices) + len(extra_v) - 1])
        extra_c.append(corners[index][:2] + corners[index][:1])
    loose = [np.asarray(vertices).mean(axis=0) + rng.normal(0, 0.3, 3) for _ in range(3)]
    first_loose = len(vertices) + len(extra_v)
    all_v = np.vstack([vertices] + ([np.array(extra_v)] if extra_v else []) + [np.array(loose)])
    order = [c for face in corners + extra_c for c in face]
    _rebuild(obj, all_v, faces + extra_f, None if uvs is None else uvs[order], smooth + [True] * len(extra_f),
             edges=[(first_loose, first_loose + 1)])
    return f"3 fins (non-manifold edges) and 3 loose vertices in {obj.name}"


def _folded_vertex(rng, obj):
    mesh = obj.data
    index = int(rng.integers(len(mesh.vertices)))
    vertex = mesh.vertices[index]
    vertex.co = vertex.co - vertex.normal * float(rng.uniform(0.05, 0.3))  # pushed through its neighbours
    mesh.update()
    return f"a vertex of {obj.name} folded through its neighbours"


def _flap(rng, obj):
    vertices, faces, uvs, smooth = _mesh_data(obj)
    corners = _corner_uvs(faces, uvs)
    centre = vertices.mean(axis=0) + rng.normal(0, 0.2, 3)
    flap = centre + rng.normal(0, 0.1, (3, 3))
    n = len(vertices)
    extra_c = [corners[0][:3], corners[0][:3][::-1]] if corners and len(corners[0]) >= 3 else []
    order = [c for face in corners + extra_c for c in face]
    _rebuild(obj, np.vstack([vertices, flap]), faces + [[n, n + 1, n + 2], [n, n + 2, n + 1]],
             None if uvs is None else uvs[order], smooth + [True, True])
    return f"a back-to-back flap (zero vertex normals) in {obj.name}"


def _scale(kind):
    def inject(rng, obj):
        axis = int(rng.integers(3))
        scale = list(obj.scale)
        scale[axis] = 0.0 if kind == "zero" else -scale[axis]
        obj.scale = scale
        return f"{obj.name} scaled {'0' if kind == 'zero' else '-1'} on {'XYZ'[axis]}"
    return inject


def _uv_defect(kind):
    def inject(rng, obj):
        mesh = obj.data
        if not mesh.uv_layers:
            return f"{obj.name} has no UVs to damage"
        if kind == "missing":
            while mesh.uv_layers:
                mesh.uv_layers.remove(mesh.uv_layers[0])
            return f"{obj.name}'s UV map removed"
        uv = np.array([d.uv[:] for d in mesh.uv_layers[0].data], float)
        if kind == "NaN":
            uv[rng.choice(len(uv), size=max(1, len(uv) // 50), replace=False)] = math.nan
        elif kind == "stretched":
            uv = uv * rng.uniform(1.2, 2.0) - rng.uniform(0.1, 0.5)
        else:
            uv[rng.choice(len(uv), size=max(1, len(uv) // 3), replace=False)] = rng.uniform(0, 1, 2)
        mesh.uv_layers[0].data.foreach_set("uv", uv.astype(np.float32).ravel())
        return f"{obj.name}'s UVs {kind}"
    return inject


def _modifier(kind):
    def inject(rng, obj):
        if kind == "mask":
            obj.vertex_groups.new(name="Nothing")
            obj.modifiers.new("Mask", "MASK").vertex_group = "Nothing"
            return f"{obj.name} masked to no faces"
        obj.modifiers.new("Decimate", "DECIMATE").ratio = float(rng.uniform(0.02, 0.2))
        return f"{obj.name} decimated"
    return inject


def _onto_ground(rng, obj):
    """The lowest vertices of the object moved exactly into the ground's plane (z = 0)."""
    mesh = obj.data
    co = np.array([v.co[:] for v in mesh.vertices]) @ np.array(obj.matrix_world)[:3, :3].T \
        + np.array(obj.matrix_world)[:3, 3]
    low = np.argsort(co[:, 2])[: int(rng.integers(1, 4))]
    co[:, 2] -= co[low[0], 2]
    co[low, 2] = 0.0
    local = (co - np.array(obj.matrix_world)[:3, 3]) @ np.linalg.inv(np.array(obj.matrix_world)[:3, :3]).T
    mesh.vertices.foreach_set("co", local.astype(np.float32).ravel())
    mesh.update()
    return f"{len(low)} lowest vertices of {obj.name} in the ground's plane"


def _far_away(rng, obj):
    bpy = _bpy()
    # Up to 3,000 scene units away: beyond that float32 (Cycles) no longer resolves the thinner parts
    # of these models (at 1.3e4 a spot pressed to 1 mm thick bakes 0.23 RMSE apart in Cycles).
    offset = rng.uniform(-1, 1, 3) * 10.0 ** rng.uniform(2.5, 3.5)
    for other in bpy.context.scene.objects:
        other.location = other.location + __import__("mathutils").Vector(offset)
    return f"the scene moved {np.abs(offset).max():.3g} from the origin"


DEFECTS = {
    "NaN vertices": _bad_vertices("NaN"),
    "inf vertices": _bad_vertices("inf"),
    "far-flung vertices": _bad_vertices("far"),
    "faces without area": _collapse_faces,
    "duplicate faces": _duplicate_or_flip("duplicate"),
    "flipped faces": _duplicate_or_flip("flip"),
    "fins and loose vertices": _fins_and_loose,
    "a folded vertex": _folded_vertex,
    "a zero-normal flap": _flap,
    "zero scale": _scale("zero"),
    "negative scale": _scale("negative"),
    "NaN UVs": _uv_defect("NaN"),
    "stretched UVs": _uv_defect("stretched"),
    "scrambled UVs": _uv_defect("scrambled"),
    "a missing UV map": _uv_defect("missing"),
    "masked to nothing": _modifier("mask"),
    "decimated": _modifier("decimate"),
    "on the ground": _onto_ground,
    "far from the origin": _far_away,
}


# --------------------------------------------------------------------------- one seed

@dataclass
class Scan:
    """What an independent scan of the evaluated meshes finds (world space): per object, its loop
    triangles' vertex indices, which of them reach a non-finite or far-flung vertex (more than FAR
    from the median of every used vertex), and which have no area (a height within 2e-6 of their
    size: flat to float32 rounding)."""

    corners: dict = field(default_factory=dict)
    far: dict = field(default_factory=dict)
    flat: dict = field(default_factory=dict)
    nan: dict = field(default_factory=dict)      # of the far ones: those with a NaN corner

    def far_flung(self) -> set[str]:
        return {name for name, far in self.far.items() if far.any()}

    def beyond_precision(self) -> bool:
        """Whether a triangle reaches a finite or infinite far-flung corner (not only NaN ones):
        Cycles' single-precision rays hit such a sheet or not by rounding (a corner thrown far along
        one axis leaves a sliver through the scene that they partly hit, one thrown along all three
        a wedge they miss), so its bake is no reference there."""
        return any((far & ~self.nan[name]).any() for name, far in self.far.items())

    def unusable_vertices(self, name: str) -> np.ndarray:
        """(V,) bool: the vertices of ``name``'s triangles that a bake cannot use."""
        corners = self.corners[name]
        out = np.zeros(int(corners.max(initial=-1)) + 1, bool)
        out[corners[self.far[name] | self.flat[name]].ravel()] = True
        return out


def scan_meshes(scene) -> Scan:
    bpy = _bpy()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    scan, positions = Scan(), {}
    for obj in scene.objects:
        if obj.type != "MESH" or obj.hide_render:
            continue
        mesh = obj.evaluated_get(depsgraph).data
        mesh.calc_loop_triangles()
        co = np.array([v.co[:] for v in mesh.vertices], float).reshape(-1, 3)
        with np.errstate(invalid="ignore", over="ignore"):
            positions[obj.name] = co @ np.array(obj.matrix_world)[:3, :3].T + np.array(obj.matrix_world)[:3, 3]
        scan.corners[obj.name] = np.array([t.vertices[:] for t in mesh.loop_triangles], int).reshape(-1, 3)
    used = [positions[n][np.unique(c)] for n, c in scan.corners.items() if len(c)]
    points = np.concatenate(used) if used else np.zeros((0, 3))
    with np.errstate(invalid="ignore", over="ignore"):
        sane = points[np.all(np.abs(points) < 1e30, axis=1)]
        centre = np.median(sane, axis=0) if len(sane) else np.zeros(3)
        for name, corners in scan.corners.items():
            far_vertex = ~np.all(np.abs(positions[name] - centre) < FAR, axis=1)
            scan.far[name] = far_vertex[corners].any(axis=1) if len(corners) else np.zeros(0, bool)
            nan_vertex = np.any(np.isnan(positions[name]), axis=1)
            scan.nan[name] = nan_vertex[corners].any(axis=1) if len(corners) else np.zeros(0, bool)
            p = positions[name][corners] if len(corners) else np.zeros((0, 3, 3))
            e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
            longest = np.sqrt(np.max([np.sum(e * e, axis=1) for e in (e1, e2, p[:, 2] - p[:, 1])], axis=0,
                                     initial=0.0))
            height = np.linalg.norm(np.cross(e1, e2), axis=1) / np.maximum(longest, 1e-300)
            size = np.maximum(longest, np.abs(p).max(axis=(1, 2), initial=0.0))
            scan.flat[name] = ~scan.far[name] & (height <= 2e-6 * size)   # flat to float32 rounding
    return scan


def _settings(kind):
    from addon.settings import BakeSettings

    common = dict(outputs=("ao",), quality="CUSTOM", resolution=RESOLUTION, ao_distance=math.inf, threads=2)
    if kind == "IMAGE":
        # Cycles' footprint in every texel, as the reference: the defects are under test here.
        # (Adaptive anti-aliasing, the default, is measured in tests/test_antialiasing.py; on these
        # 32 x 32 maps each texel holds detail finer than itself, where it stays further from the
        # 4 x 4 bake, e.g. seed 2: excess 0.0345 against Every Texel's 0.0086: README, known limits.)
        return BakeSettings(width=SIZE, height=SIZE, margin=0, samples_per_axis=FOOTPRINT, texel_footprint="CYCLES",
                            antialiasing="EVERY_TEXEL", write_exr=False, **common)
    return BakeSettings(target="ATTRIBUTE", **common)


def _cli_check(outcome, blend: Path, target: str, kind: str, out: Path) -> None:
    """The same bake through the CLI's code path: the same status (and the same first error line)."""
    from addon import batch

    args = [str(blend), "--objects", target, "--outputs", "ao", "--resolution", str(RESOLUTION), "--ao-distance",
            "inf", "--threads", "2", "--out", str(out)]
    args += (["--size", str(SIZE), "--margin", "0", "--texel-samples", "4", "--texel-footprint", "cycles",
              "--anti-aliasing", "every-texel"]
             if kind == "IMAGE" else ["--target", "vertex"])
    stderr = io.StringIO()
    status = batch.main(args, stdout=io.StringIO(), stderr=stderr)
    errors = [line for line in stderr.getvalue().splitlines() if line.startswith("silhouette-bake: error: ")]
    if "unexpected" in stderr.getvalue():
        outcome.problems.append(f"CLI: {errors[-1] if errors else 'unexpected'}")
    elif outcome.status.startswith("baked") and status != 0:
        outcome.problems.append(f"CLI failed where the API baked: {errors}")
    elif not outcome.status.startswith("baked") and (status not in (1, 2) or len(errors) != 1):
        outcome.problems.append(f"CLI: exit {status} with {len(errors)} error lines where the API failed")


def run_seed(seed: int, bases: dict, folder: Path, with_cli: bool | None = None) -> Outcome:
    """Inject, bake with the add-on (API, and the CLI every fourth seed), bake with Cycles, check."""
    bpy = _bpy()
    from addon.blender import bake as engine
    from blend_scenes import cycles_bake
    from tests.addon_support import attribute_values, ensure_registered

    ensure_registered()
    started = time.perf_counter()
    rng = np.random.default_rng(seed)
    scene_name = sorted(bases)[int(rng.integers(len(bases)))]
    bpy.ops.wm.open_mainfile(filepath=str(bases[scene_name]), load_ui=False)
    scene = bpy.context.scene
    model = "Suzanne" if scene_name == "demo" else "Model"
    target = model if rng.random() < 0.6 else "Ground"
    kind = "VERTEX" if rng.random() < 0.25 else "IMAGE"
    outcome = Outcome(seed, scene_name, target, kind)
    meshes = sorted(o.name for o in scene.objects if o.type == "MESH")
    for _ in range(int(rng.integers(1, 4))):
        name = list(DEFECTS)[int(rng.integers(len(DEFECTS)))]
        obj = bpy.data.objects[target if rng.random() < 0.5 else meshes[int(rng.integers(len(meshes)))]]
        outcome.defects.append(DEFECTS[name](rng, obj))
        if obj.type == "MESH":
            obj.data.update()  # some edits (removing a UV map) tag nothing: evaluate what the file holds
    bpy.context.view_layer.update()
    if kind == "VERTEX":  # what Cycles bakes into (after the defects: a rebuilt mesh has none)
        bpy.data.objects[target].data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    scan = scan_meshes(scene)
    blend = folder / f"seed{seed}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))

    try:
        report = engine.bake(scene, _settings(kind), targets=[target])
    except engine.BakeError as error:
        line = str(error)
        outcome.status = f"error: {line}"
        if "\n" in line:
            outcome.problems.append("the error is not one line")
        if not any(f"'{name}'" in line for name in meshes) and "nothing to bake against" not in line:
            outcome.problems.append(f"the error names no object: {line}")
    except Exception as error:  # noqa: BLE001 - what the invariant is about
        outcome.status = f"error: unexpected {type(error).__name__}: {error}"
        outcome.problems.append(outcome.status)
    else:
        outcome.status = "baked"
        lines = report.lines()
        outcome.left_out = [line for line in lines if "Left out:" in line]
        for name in sorted(scan.far_flung()):
            if not any(f"'{name}'" in line for line in outcome.left_out):
                outcome.problems.append(f"{name} reaches far-flung or non-finite vertices but no line says so")
        if kind == "IMAGE":
            image = bpy.data.images[f"{target}_ao"]
            pixels = np.empty(SIZE * SIZE * 4, np.float32)
            image.pixels.foreach_get(pixels)
            pixels = pixels.reshape(SIZE, SIZE, 4)
            ours, baked = pixels[..., 0], pixels[..., 3] > 0
        else:
            ours = attribute_values(bpy.data.objects[target], "sb_ao")[:, 0]
            baked = np.ones(len(ours), bool)
        if not (np.all(np.isfinite(ours[baked])) and np.all((ours[baked] >= 0) & (ours[baked] <= 1 + 1e-6))):
            outcome.problems.append("values outside [0, 1] or not finite")
        if scan.beyond_precision():
            outcome.status = "baked, no reference (Cycles hits far-flung triangles by rounding)"
        elif not any(f"'{target}' is scaled 0" in line for line in lines):  # else the note is the answer
            unusable = scan.unusable_vertices(target) if kind == "VERTEX" else None
            _compare_with_cycles(outcome, blend, target, kind, ours, baked, cycles_bake, lines, unusable)
    if with_cli if with_cli is not None else seed % 4 == 0:
        _cli_check(outcome, blend, target, kind, folder / f"out{seed}")
    blend.unlink(missing_ok=True)
    outcome.seconds = time.perf_counter() - started
    return outcome


def _evaluated_triangles(obj):
    """(world corner positions (T, 3, 3), corner loops (T, 3), vertex indices (T, 3), smooth (T,),
    the mesh) of an object's evaluated loop triangles, read here with foreach_get."""
    bpy = _bpy()
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    mesh.calc_loop_triangles()

    def read(collection, name, width, dtype=np.float64):
        values = np.empty(len(collection) * width, dtype)
        collection.foreach_get(name, values)
        return values.reshape(-1, width) if width > 1 else values

    matrix = np.array(obj.matrix_world)
    corners = read(mesh.loop_triangles, "vertices", 3, np.int64)
    loops = read(mesh.loop_triangles, "loops", 3, np.int64)
    smooth = read(mesh.polygons, "use_smooth", 1, bool)[read(mesh.loop_triangles, "polygon_index", 1, np.int64)]
    world = read(mesh.vertices, "co", 3) @ matrix[:3, :3].T + matrix[:3, 3]
    # The normals Cycles shades with (``addon.shade_points``' rule, verified against Cycles' NORMAL
    # bake): without custom normals and sharp edges the vertex normals (normals domain POINT), not
    # ``corner_normals``, which split the fans at non-manifold edges (a fin's corners; seed 1069).
    from addon.shade_points import cycles_normal_domain, cycles_shading_normals

    sharp_faces = ~read(mesh.polygons, "use_smooth", 1, bool)
    sharp_edges = read(mesh.edges, "use_edge_sharp", 1, bool) if len(mesh.edges) else np.zeros(0, bool)
    custom = mesh.attributes.get("custom_normal")
    domain = cycles_normal_domain(custom.domain if custom is not None else None, sharp_faces, sharp_edges)
    loop_normals, _ = cycles_shading_normals(
        domain, read(mesh.loops, "vertex_index", 1, np.int64), read(mesh.vertex_normals, "vector", 3),
        read(mesh.corner_normals, "vector", 3), read(mesh.loop_triangles, "polygon_index", 1, np.int64), sharp_faces)
    normals = loop_normals @ np.linalg.inv(matrix[:3, :3])  # inverse transpose
    return world[corners], normals[loops], corners, loops, smooth, mesh, read


def noted_parts(obj, kind: str, lines) -> np.ndarray | None:
    """Where the plan's notes say Cycles bakes otherwise, found here from Blender's evaluated mesh:
    smooth faces wound against their normals (flipped against their neighbours), smooth faces with a
    corner normal leaning more than 60 degrees from them (fins, folds) and triangles lying exactly on
    another (duplicates). The texels (IMAGE, (SIZE, SIZE) bool, by each texel's owning
    triangle) or vertices (VERTEX, (V,) bool) they hold; None when no such note names ``obj``."""
    from addon.texels import rasterize_uv

    def noted(text):
        return any(f"'{obj.name}'" in line and text in line for line in lines)

    wound_noted, leaning_noted = noted("wound against their normals"), noted("leaning more than 60")
    coincident_noted = noted("lie exactly on another")
    if not (wound_noted or leaning_noted or coincident_noted):
        return None
    p, normals, corners, loops, smooth, mesh, read = _evaluated_triangles(obj)
    chosen = np.zeros(len(p), bool)
    winding = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) * (np.sign(np.linalg.det(
        np.array(obj.matrix_world)[:3, :3])) or 1.0)
    if wound_noted or leaning_noted:
        wound = smooth & (np.einsum("tj,tj->t", normals.sum(axis=1), winding) < 0)
        chosen |= wound if wound_noted else False
    if leaning_noted:  # a corner normal more than 60 degrees from the face's
        face = winding / np.maximum(np.linalg.norm(winding, axis=1, keepdims=True), 1e-300)
        unit = normals / np.maximum(np.linalg.norm(normals, axis=2, keepdims=True), 1e-300)
        chosen |= smooth & ~wound & (np.einsum("tkj,tj->tk", unit, face).min(axis=1) < 0.5)
    if coincident_noted:
        seen: dict = {}
        for t, triangle in enumerate(p):
            seen.setdefault(tuple(sorted(map(tuple, triangle))), []).append(t)
        for group in seen.values():
            if len(group) > 1:
                chosen[group] = True
    if kind == "VERTEX":
        out = np.zeros(len(mesh.vertices), bool)
        out[corners[chosen].ravel()] = True
        return out
    uv = read(mesh.uv_layers[0].data, "uv", 2)[loops]
    finite = np.all(np.isfinite(uv), axis=(1, 2))  # triangles with NaN UVs cover no texel
    samples = rasterize_uv(uv[finite], SIZE, SIZE)
    out = np.zeros(SIZE * SIZE, bool)
    out[samples.pixel[chosen[finite][samples.triangle]]] = True
    return out.reshape(SIZE, SIZE)


def _compare_with_cycles(outcome, blend, target, kind, ours, baked, cycles_bake, lines, unusable=None) -> None:
    bpy = _bpy()
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)
    # Faces flipped against their normals, or lying on one another, are noted in the plan: Cycles
    # bakes them otherwise (darker; by rounding).
    wound = noted_parts(bpy.data.objects[target], kind, lines)
    try:
        if kind == "IMAGE":
            uv = bpy.data.objects[target].data.uv_layers
            if not len(uv):
                outcome.problems.append("ours baked a target that has no UV map")
                return
            halves = [cycles_bake.bake_image(target, "AO", size=SIZE, samples=HALF_SAMPLES, seed=s,
                                             uv_map=uv[0].name)[0] for s in (1, 2)]
            position = cycles_bake.bake_image(target, "POSITION", size=SIZE, samples=1, uv_map=uv[0].name)[0]
        else:
            halves = [cycles_bake.bake_vertex_colors(target, "AO", samples=HALF_SAMPLES, seed=s)[0]
                      for s in (1, 2)]
    except (RuntimeError, ValueError) as error:  # Cycles refuses it (no faces, no UVs): we must have too
        outcome.problems.append(f"Cycles bakes nothing ({str(error).splitlines()[0]}) but ours baked")
        return
    if kind == "IMAGE":
        cycles_covered = halves[0][..., 3] > 0.5
        a, b = halves[0][..., 0], halves[1][..., 0]
        missing = cycles_covered & ~baked
        outcome.missing = int(missing.sum())
        target_left_out = any(f"'{target}'" in line and "of the target" in line for line in lines)
        if missing.any() and not target_left_out:
            outcome.problems.append(f"{outcome.missing} texels Cycles bakes are missing and no line says why")
        if np.any(baked & ~cycles_covered):
            outcome.problems.append(f"{int((baked & ~cycles_covered).sum())} texels only ours bakes")
        # A texel Cycles gives to a triangle with NaN UVs or corners has no position there: no reference.
        placed = np.all(np.isfinite(position[..., :3]), axis=-1)
        both = baked & cycles_covered & placed & (True if wound is None else ~wound)
        a, b, mine = a[both], b[both], ours[both]
    else:
        keep = np.ones(len(ours), bool) if wound is None else ~wound
        if unusable is not None and np.any(unusable):  # their corners on left-out triangles have no value
            keep[: len(unusable)] &= ~unusable
        a, b, mine = halves[0][keep, 0], halves[1][keep, 0], ours[keep]
    outcome.texels = len(mine)
    if not len(mine):
        return
    with np.errstate(invalid="ignore"):
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            keep = np.isfinite(a) & np.isfinite(b)
            a, b, mine = a[keep], b[keep], mine[keep]
    cycles = (a + b) / 2
    outcome.noise = float(np.sqrt(np.mean(((a - b) / 2) ** 2)))
    outcome.rmse = float(np.sqrt(np.mean((mine - cycles) ** 2)))
    outcome.excess = math.sqrt(max(outcome.rmse ** 2 - outcome.noise ** 2, 0.0))
    if outcome.excess > EXCESS_BOUND:
        outcome.problems.append(f"AO RMSE {outcome.rmse:.4f} against Cycles, noise {outcome.noise:.4f}: excess "
                                f"{outcome.excess:.4f} > {EXCESS_BOUND}")


def prepare_bases(folder: Path, names=None) -> dict:
    """{scene: base .blend} in ``folder`` (built once)."""
    bases = {}
    for name in names or available_scenes():
        path = folder / f"base_{name}.blend"
        if not path.is_file():
            build_base(name, path)
        bases[name] = path
    return bases


def main(argv=None) -> int:
    """``python3 build.py fuzz``: run many seeds, print one line per seed and a summary."""
    import tempfile

    parser = argparse.ArgumentParser(prog="build.py fuzz", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=200, help="how many seeds (default 200)")
    parser.add_argument("--first", type=int, default=1000, help="the first seed (default 1000; CI runs 0 ..)")
    parser.add_argument("--scenes", default=",".join(SCENES), help="scenes to draw from (default: all available)")
    options = parser.parse_args(argv)
    wanted = [s for s in options.scenes.split(",") if s in available_scenes()]
    if not wanted:
        print(f"fuzz: none of {options.scenes} is available (../shared/models, blend_scenes/demo.blend)",
              file=sys.stderr)
        return 2
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="silhouette-fuzz-") as tmp:
        bases = prepare_bases(Path(tmp), wanted)
        outcomes = []
        for seed in range(options.first, options.first + options.seeds):
            try:
                outcomes.append(run_seed(seed, bases, Path(tmp)))
            except Exception as error:  # noqa: BLE001 - the harness itself failed: count it, go on
                outcomes.append(Outcome(seed, "?", "?", "?", status=f"harness error: {error!r}",
                                        problems=[f"the fuzz harness failed: {error!r}"]))
            print(outcomes[-1].line(), flush=True)
    failed = [o for o in outcomes if o.problems]
    baked = [o for o in outcomes if o.status.startswith("baked")]
    excess = [o.excess for o in baked if not math.isnan(o.excess)]
    print(f"\nfuzz: {len(outcomes)} scenes ({', '.join(f'{s} {sum(o.scene == s for o in outcomes)}' for s in wanted)}) "
          f"in {time.perf_counter() - started:.0f} s: {len(baked)} baked ({sum(bool(o.left_out) for o in baked)} with "
          f"left-out triangles), {len(outcomes) - len(baked)} refused with one line; largest excess over Cycles' "
          f"noise {max(excess, default=float('nan')):.4f}; {len(failed)} broke an invariant")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
