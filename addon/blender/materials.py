"""What a bake takes from the materials, evaluated by Blender's own baker: the shading normals of
the targets, and how the occluders let light through.

**Shading normals** (``settings.shading_normals == "MATERIAL"``).  Where a target's material (the
sources' with selected to active) tilts the normal -- a shader's Normal input linked to Bump,
Normal Map or any node tree, or a displacement used as bump (``material_trees.normal_inputs``) --
Cycles' AO and Diffuse bakes integrate around that normal.  :class:`MaterialNormals` gets it as
Cycles sees it: a one-sample Normal bake in object space (``material_bakes.py``) into the bake's
own texel grid (times the texel samples, for several per texel) or face corners, which lies on the
shade points themselves, turned into world space by the target's matrix (Blender writes
M^-1 n; measured: 0.007 degrees from our normals on a rotated, non-uniformly scaled sphere).
What that normal then does at the horizon is ``addon/surface_integration.py``'s.

**Transparency** (``settings.transparency == "MATERIAL"``).  :func:`occluder_set` sorts each
occluder's triangles by their material (``material_trees.transparency``): opaque ones stay,
invisible ones (alpha 0, a white Transparent BSDF) go, a constant alpha in between makes the
object a partial occluder (``addon/transparency.py``: exact for planar ones, up to three), and an
alpha texture is baked per texel (an Emission of the transparent weight, EMIT bake at the largest
image's resolution) and the opaque part of each triangle cut out (``addon/alpha_cutout.py``).
The plan names each material, what it does, and the triangles before and after.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import bpy
import numpy as np

from .. import alpha_cutout, mesh_checks
from ..transparency import MAX_PARTIAL, OccluderSet, PartialOccluder, is_planar
from . import export, material_bakes, material_trees
from .errors import BakeError
from .images import active_image

#: Largest side of a normal bake (the texel grid times the texel samples is capped at it).
MAX_NORMAL_BAKE = 8192


def _context_for(scene, view_layer):
    """A context override in which bpy.ops bake ``scene`` (which may not be the context's)."""
    if bpy.context.scene == scene and bpy.context.view_layer == view_layer:
        return contextlib.nullcontext(bpy.context)
    return bpy.context.temp_override(scene=scene, view_layer=view_layer)


# --------------------------------------------------------------------------- shading normals

@dataclass
class _TargetNormals:
    """The baked normals of one target: per texture set (by index) or per corner."""

    scale: int = 1                                  # bake texels per bake texel, each axis
    texels: dict = field(default_factory=dict)      # texture set index -> (H, W, 4) object-space bake
    corners: np.ndarray | None = None               # (L, 4)
    matrix: np.ndarray | None = None                # the target's matrix_world 3x3
    slots: set = field(default_factory=set)         # material slots that tilt the normal (None: all)
    missed: int = 0


def normal_materials(obj, sources=()) -> list[tuple[str, list[str]]]:
    """(material name, what tilts its normal) for each material of ``obj`` (or of the sources)
    whose tree tilts the shading normal."""
    found = []
    for ob in (sources or [obj]):
        for slot in ob.material_slots:
            inputs = material_trees.normal_inputs(slot.material)
            if inputs and slot.material.name not in [f[0] for f in found]:
                found.append((slot.material.name, inputs))
    return found


class MaterialNormals:
    """The materials' shading normals of a bake's targets (see the module docstring)."""

    def __init__(self, settings, selection):
        self.settings = settings
        self.selection = selection
        self.found = {}                 # target name -> [(material, inputs)]
        self.baked: dict[str, _TargetNormals] = {}
        if settings.shading_normals != "MATERIAL":
            return
        for obj in selection.targets:
            materials = normal_materials(obj, selection.sources)
            if materials:
                self.found[obj.name] = materials

    def plan_lines(self) -> list[str]:
        if self.settings.shading_normals != "MATERIAL":
            return ["shading normals: the meshes' (Shading Normals: Mesh)"]
        if not self.found:
            return ["shading normals: the meshes' (no material of the targets tilts its normal)"]
        how = "per face corner" if self.settings.target == "ATTRIBUTE" else "per texel"
        out = []
        for target, materials in self.found.items():
            named = "; ".join(f"'{m}' ({', '.join(inputs)})" for m, inputs in materials)
            whose = " (from the sources)" if self.selection.sources else ""
            out.append(f"shading normals of '{target}' from its material{'s' if len(materials) > 1 else ''}"
                       f"{whose}: {named}, by Blender's one-sample Normal bake {how}")
        return out

    def bake(self, scene, view_layer, targets) -> None:
        """Runs the Normal bakes for every target that needs them (``targets``: the plan's
        per-target records with ``obj``, ``uv`` and ``texture_sets``).  Before any mesh is read:
        a bake re-evaluates the scene."""
        s2a = (material_bakes.SelectedToActive(self.selection.sources, self.settings)
               if self.selection.sources else None)
        with _context_for(scene, view_layer) as context:
            for target in targets:
                obj = target.obj
                if obj.name not in self.found:
                    continue
                record = _TargetNormals(matrix=np.array(obj.matrix_world)[:3, :3])
                names = {m for m, _ in self.found[obj.name]}
                record.slots = None if s2a is not None else {
                    i for i, slot in enumerate(obj.material_slots) if slot.material is not None
                    and slot.material.name in names}
                if self.settings.target == "ATTRIBUTE":
                    record.corners = material_bakes.bake_corners(context, obj, "NORMAL", selected_to_active=s2a)
                else:
                    record.scale = self._scale(target.texture_sets)
                    for index, texture_set in enumerate(target.texture_sets):
                        record.texels[index] = material_bakes.bake_texels(
                            context, obj, "NORMAL", texture_set.width * record.scale,
                            texture_set.height * record.scale, target.uv, uv_origin=texture_set.uv_origin,
                            materials=_set_materials(obj, texture_set), selected_to_active=s2a)
                self.baked[obj.name] = record

    def _scale(self, texture_sets) -> int:
        n = self.settings.samples_per_axis
        if self.selection.sources and self.settings.texel_footprint == "CYCLES":
            n = 1   # the jittered points lie on the sources: one normal per texel
        largest = max(max(t.width, t.height) for t in texture_sets)
        while n > 1 and largest * n > MAX_NORMAL_BAKE:
            n -= 1
        return n

    def texel_normals(self, obj_name: str, set_index: int, texture_set, samples, points, surface,
                      triangle_slots) -> np.ndarray | None:
        """World-space shading normals of a texture set's shade points (None: the mesh's)."""
        record = self.baked.get(obj_name)
        if record is None:
            return None
        image = record.texels[set_index]
        height, width = image.shape[:2]
        if len(samples) == len(points):
            uv = np.einsum("qk,qkj->qj", samples.barycentric, surface.triangle_uvs()[samples.triangle])
            uv = uv - np.asarray(texture_set.uv_origin, np.float64)
            column = np.clip(np.floor(uv[:, 0] * width).astype(np.int64), 0, width - 1)
            row = np.clip(np.floor(uv[:, 1] * height).astype(np.int64), 0, height - 1)
        else:   # several points per sample (Cycles' footprint on the sources): the texel's own
            column = points.target % texture_set.width * record.scale
            row = points.target // texture_set.width * record.scale
        baked = image[row, column]
        mask = baked[:, 3] > 0
        if record.slots is not None and triangle_slots is not None and len(samples) == len(points):
            mask &= np.isin(triangle_slots[samples.triangle], list(record.slots))
        return self._world(record, baked, mask, points)

    def corner_normals(self, obj_name: str, points, triangle_slots, hit_triangles) -> np.ndarray | None:
        """World-space shading normals of a target's corner shade points (None: the mesh's)."""
        record = self.baked.get(obj_name)
        if record is None:
            return None
        baked = record.corners[points.target]
        mask = np.ones(len(points), bool)
        if record.slots is not None and triangle_slots is not None:
            mask &= np.isin(triangle_slots[hit_triangles], list(record.slots))
        return self._world(record, baked, mask, points)

    @staticmethod
    def _world(record: _TargetNormals, baked: np.ndarray, mask: np.ndarray, points) -> np.ndarray:
        normals = points.normal.copy()
        n = (baked[mask, :3].astype(np.float64) * 2.0 - 1.0) @ record.matrix.T
        length = np.linalg.norm(n, axis=1, keepdims=True)
        good = length[:, 0] > 0.5
        rows = np.flatnonzero(mask)[good]
        normals[rows] = n[good] / length[good]
        record.missed += int(len(points) - len(rows))
        return normals


def _set_materials(obj, texture_set):
    """The materials whose triangles bake into ``texture_set`` (None: all)."""
    if texture_set.image_name is None:
        return None
    return [slot.material for slot in obj.material_slots
            if slot.material is not None and (image := active_image(slot.material)) is not None
            and image.name == texture_set.image_name]


# --------------------------------------------------------------------------- transparency

@dataclass
class MaterialTransparency:
    """The occluders' transparent materials, and what the bake did with them."""

    settings: object
    classes: dict = field(default_factory=dict)     # material name -> Transparency
    users: dict = field(default_factory=dict)       # material name -> object names
    problems: list = field(default_factory=list)
    notes: dict = field(default_factory=dict)       # material name -> what was done (after prepare)
    passes: int = 1

    @classmethod
    def survey(cls, settings, occluders) -> MaterialTransparency:
        found = cls(settings)
        if settings.transparency != "MATERIAL":
            return found
        for piece in occluders.pieces:
            for material in piece.materials:
                if material is None:
                    continue
                if material.name not in found.classes:
                    found.classes[material.name] = material_trees.transparency(material)
                if found.classes[material.name].kind != "OPAQUE":
                    users = found.users.setdefault(material.name, [])
                    if piece.object_name not in users:
                        users.append(piece.object_name)
        partial = [m for m, t in found.classes.items() if t.kind == "CONSTANT" and m in found.users]
        for name, kind in found.classes.items():
            if kind.kind == "UNSUPPORTED" and name in found.users:
                found.problems.append(f"material '{name}' (on {_names(found.users[name])}): {kind.reason}; not "
                                      "supported yet (NotImplementedError): make it opaque or fully transparent, or "
                                      "bake with Transparency: Opaque")
        partial_objects = sum(len(found.users[m]) for m in partial)
        if partial_objects > MAX_PARTIAL:
            found.problems.append(f"{partial_objects} partially transparent occluders ({', '.join(partial)}): a bake "
                                  f"takes at most {MAX_PARTIAL}, each doubles the core's passes (NotImplementedError "
                                  "beyond); make some opaque or fully transparent, or bake with Transparency: "
                                  "Opaque")
        found.passes = 2 ** min(partial_objects, MAX_PARTIAL)
        return found

    def plan_lines(self) -> list[str]:
        if self.settings.transparency != "MATERIAL":
            return ["transparency: none, every occluder blocks light (Transparency: Opaque)"]
        lines = []
        for name, users in self.users.items():
            kind = self.classes[name]
            what = {"INVISIBLE": "does not occlude (left out)",
                    "CONSTANT": f"lets {kind.transmittance:.3g} through (alpha {1 - kind.transmittance:.3g}): a "
                                "partial occluder, integrated exactly",
                    "TEXTURE": f"alpha from a texture, baked at {kind.size[0]}x{kind.size[1]}, cut to its alpha "
                               f"= {alpha_cutout.THRESHOLD} contour (within {alpha_cutout.TOLERANCE} texel)",
                    "UNSUPPORTED": f"not supported: {kind.reason}"}[kind.kind]
            note = self.notes.get(name, "")
            lines.append(f"transparent '{name}' ({kind.what}) on {_names(users)}: {what}"
                         + (f"; {note}" if note else ""))
        if self.passes > 1:
            lines.append(f"transparency: {self.passes} occluder sets integrated (2 per partial occluder)")
        return lines


def _names(names, most: int = 3) -> str:
    shown = ", ".join(f"'{n}'" for n in names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")


def occluder_set(scene, view_layer, depsgraph, occluders, found: MaterialTransparency) -> OccluderSet:
    """The occluders as the core integrates them: transparent triangles left out, partial ones as
    partial occluders, alpha-textured ones cut out.  BakeError for what is not supported."""
    if not found.users:
        return OccluderSet(occluders.vertices, occluders.triangles)
    if found.problems:
        raise BakeError(found.problems[0])
    fields = _TransparentPieces(occluders, found)
    fields.bake_alpha(scene, view_layer)
    return fields.assemble(depsgraph)


class _TransparentPieces:
    """The pieces of the occluder soup whose materials let light through, and their alpha fields."""

    def __init__(self, occluders, found: MaterialTransparency):
        self.occluders, self.found = occluders, found
        self.pieces = [p for p in occluders.pieces
                       if any(m is not None and m.name in found.users for m in p.materials)]
        self.regions: dict[str, tuple] = {}   # material name -> (UV map, OpaqueRegion)

    def bake_alpha(self, scene, view_layer) -> None:
        """The opaque region of each alpha-textured material, from an EMIT bake of its transparent
        weight on one object that uses it (the weight depends on UVs alone, so one bake serves
        every object: ``material_trees.transparency`` refuses any other)."""
        first_user = {}
        for piece in self.pieces:
            for material in piece.materials:
                if material is not None and self.found.classes[material.name].kind == "TEXTURE":
                    first_user.setdefault(material.name, (material, piece.object_name))
        with _context_for(scene, view_layer) as context:
            for name, (_material, object_name) in first_user.items():
                obj = bpy.data.objects[object_name]
                kind = self.found.classes[name]
                uv = kind.uv_map or _render_uv(obj)
                if uv is None:
                    raise BakeError(f"'{object_name}' has no UV map, which the alpha texture of material '{name}' is "
                                    "read through: unwrap it")
                width, height = kind.size
                with material_bakes.transmittance_materials(obj) as copies:
                    baked = material_bakes.bake_texels(context, obj, "EMIT", width, height, uv, margin=2,
                                                       materials=[copies[name]])
                alpha = np.where(baked[..., 3] > 0, 1.0 - baked[..., 0], 0.0)
                self.regions[name] = (uv, alpha_cutout.opaque_region(alpha))

    def assemble(self, depsgraph) -> OccluderSet:
        """The soup without the transparent triangles, with the cut ones, and the partial occluders."""
        occluders, found = self.occluders, self.found
        keep = np.ones(len(occluders.triangles), bool)
        partial = []
        counts: dict[str, list] = {}
        to_cut: dict[str, list] = {}     # material -> [(UVs, corners)] of its triangles, cut at once
        cache: dict[str, tuple] = {}
        defects = {(d.object_name, d.role): d for d in occluders.defects}
        for piece in self.pieces:
            rows = np.arange(piece.start, piece.start + piece.count)
            slots = self._slots(cache, depsgraph, piece.object_name)[piece.loop_triangles(rows)]
            for index, material in enumerate(piece.materials):
                if material is None or material.name not in found.users:
                    continue
                mine = rows[slots == index] if len(piece.materials) > 1 else rows
                kind = found.classes[material.name]
                keep[mine] = False
                before_after = counts.setdefault(material.name, [0, 0])
                before_after[0] += len(mine)
                if kind.kind == "CONSTANT":
                    v, t = _sub_mesh(occluders.vertices, occluders.triangles[mine])
                    who = f"material '{material.name}' on '{piece.object_name}'"
                    if not is_planar(v, t):
                        raise BakeError(f"{who} has a constant alpha of {1 - kind.transmittance:.3g} and is not "
                                        "planar: a direction may cross it more than once, which binary visibility "
                                        "cannot weigh (not supported yet, NotImplementedError); make it opaque or "
                                        "fully transparent, or bake with Transparency: Opaque")
                    partial.append(PartialOccluder(who, v, t, kind.transmittance))
                    before_after[1] += len(mine)
                elif kind.kind == "TEXTURE":
                    uv_map = self.regions[material.name][0]
                    triangle_uvs = self._uvs(cache, depsgraph, piece.object_name, uv_map)[piece.loop_triangles(mine)]
                    no_uv = ~np.all(np.isfinite(triangle_uvs), axis=(1, 2))   # no alpha to cut them by
                    mesh_checks.add_left_out(defects, piece.object_name, "occluder",
                                             {mesh_checks.NO_UV: int(no_uv.sum())}, piece.count)
                    mine, triangle_uvs = mine[~no_uv], triangle_uvs[~no_uv]
                    if len(mine) and (triangle_uvs.min() < -1e-6 or triangle_uvs.max() > 1 + 1e-6):
                        raise BakeError(f"'{piece.object_name}': the UVs of material '{material.name}' reach outside "
                                        "the 0-1 square, where its alpha texture was not baked (not supported yet, "
                                        "NotImplementedError): keep alpha-textured UVs within it")
                    to_cut.setdefault(material.name, []).append((triangle_uvs,
                                                                 occluders.vertices[occluders.triangles[mine]],
                                                                 piece))
        cut_v, cut_t, offset = [], [], len(occluders.vertices)
        for name, parts in to_cut.items():
            cut = alpha_cutout.cut_triangles(np.concatenate([p[0] for p in parts]),
                                             np.concatenate([p[1] for p in parts]), self.regions[name][1])
            cut_v.append(cut.vertices)
            cut_t.append(cut.triangles[_checked_cut(cut, parts, occluders.precision, defects)] + offset)
            offset += len(cut.vertices)
            counts[name][1] += len(cut_t[-1])
        occluders.defects = list(defects.values())
        for name, (before, after) in counts.items():
            kind = found.classes[name].kind
            if kind == "INVISIBLE":
                found.notes[name] = f"{before:,} triangles left out"
            elif kind == "TEXTURE":
                found.notes[name] = f"{before:,} triangles cut into {after:,}"
            else:
                found.notes[name] = f"{before:,} triangles"
        vertices = np.concatenate([occluders.vertices, *cut_v]) if cut_v else occluders.vertices
        if cut_v:  # the core refuses non-finite vertices even unused (a cut triangle left out)
            used = np.zeros(len(vertices), bool)
            used[np.concatenate([occluders.triangles[keep], *cut_t]).ravel()] = True
            vertices = mesh_checks.finite_positions(vertices, used & mesh_checks.finite_vertices(vertices))
        triangles = np.concatenate([occluders.triangles[keep], *cut_t]) if cut_t else occluders.triangles[keep]
        return OccluderSet(vertices, triangles, tuple(partial))

    @staticmethod
    def _slots(cache: dict, depsgraph, name: str) -> np.ndarray:
        """Material slot per loop triangle of an object's evaluated mesh (the soup's order)."""
        if (name, None) not in cache:
            cache[(name, None)] = _mesh_slots_and_uvs(depsgraph, name, None)[0]
        return cache[(name, None)]

    @staticmethod
    def _uvs(cache: dict, depsgraph, name: str, uv_map: str) -> np.ndarray:
        """(T, 3, 2) UVs per loop triangle of an object's evaluated mesh."""
        if (name, uv_map) not in cache:
            uvs = _mesh_slots_and_uvs(depsgraph, name, uv_map)[1]
            if uvs is None:
                raise BakeError(f"'{name}' has no UV map '{uv_map}', which its alpha texture is read through")
            cache[(name, uv_map)] = uvs
        return cache[(name, uv_map)]


def _checked_cut(cut, parts, limit, defects: dict) -> np.ndarray:
    """(M,) bool: the cut triangles the bake can use (``mesh_checks.check_triangles``, as the scene's
    are); those it cannot are added to ``defects`` under the object each was cut from."""
    check = mesh_checks.check_triangles(cut.vertices, cut.triangles, limit)
    if check.left_out:
        owners = np.concatenate([np.full(len(p[0]), i) for i, p in enumerate(parts)])[cut.source]
        for i, (_uvs, _corners, piece) in enumerate(parts):
            bad = int(np.count_nonzero(~check.usable & (owners == i)))
            if bad:
                reasons = mesh_checks.check_triangles(cut.vertices, cut.triangles[(owners == i) & ~check.usable],
                                                      limit).reasons
                mesh_checks.add_left_out(defects, piece.object_name, "occluder",
                                         {f"{why} (cut out by its alpha texture)": n for why, n in reasons.items()},
                                         piece.count)
    return check.usable


def _render_uv(obj) -> str | None:
    layers = obj.data.uv_layers
    render = next((u.name for u in layers if u.active_render), None)
    return render or (layers.active.name if layers.active is not None else None)


def _mesh_slots_and_uvs(depsgraph, name: str, uv_map: str | None):
    """(material slot per loop triangle, UVs (T, 3, 2) or None) of an object's evaluated mesh, in
    the order the occluder soup has its triangles."""
    obj = bpy.data.objects[name]
    with export.evaluated_mesh(obj, depsgraph) as mesh:
        slots = export.triangle_materials(mesh)
        uvs = export.triangle_uvs(mesh, uv_map) if uv_map and uv_map in mesh.uv_layers else None
    return slots, uvs


def _sub_mesh(vertices: np.ndarray, triangles: np.ndarray):
    used, inverse = np.unique(triangles, return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3).astype(np.int64)
