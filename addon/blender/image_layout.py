"""The sizes and sharing of a bake's new images, read from the targets: texel density, atlases and
shared UV maps (the geometry of it in ``addon/atlas.py``)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .. import atlas
from ..outputs import REGISTRY
from ..results import TextureSet
from ..settings import MAX_IMAGE_SIZE
from . import export
from .errors import BakeError


def _metres(scene) -> float:
    """Metres per scene unit (Scene > Units > Unit Scale)."""
    return float(scene.unit_settings.scale_length) if scene is not None else 1.0


def surface(obj, mesh, uv: str, scene, triangles=None) -> tuple[float, np.ndarray]:
    """(world surface area in square metres, (T, 3, 2) UVs) of a target's loop triangles (those
    given, else all)."""
    mesh.calc_loop_triangles()
    count = len(mesh.loop_triangles)
    corners = np.empty(count * 3, np.int32)
    mesh.loop_triangles.foreach_get("vertices", corners)
    positions = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", positions)
    matrix = np.array(obj.matrix_world)
    world = positions.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    corners = corners.reshape(-1, 3)
    uvs = export.triangle_uvs(mesh, uv)
    if triangles is not None:
        corners, uvs = corners[triangles], uvs[triangles]
    return atlas.surface_area(world, corners) * _metres(scene) ** 2, uvs


def sized_by_density(obj, mesh, uv: str, sets: list, settings, scene) -> list:
    """New images of one object, each sized from its surface at the texel density."""
    out = []
    for texture_set in sets:
        area, uvs = surface(obj, mesh, uv, scene, texture_set.triangles)
        try:
            side = atlas.image_side(settings.texel_density, area, atlas.uv_area(uvs), MAX_IMAGE_SIZE)
        except ValueError as error:
            raise BakeError(f"'{obj.name}': {error}") from None
        out.append(dataclasses.replace(texture_set, width=side, height=side))
    return out


@dataclass
class SharedImage:
    """New images shared by several targets: their size, and for an atlas where each object went."""

    name: str
    width: int
    height: int
    layout: atlas.AtlasLayout | None = None        # ATLAS: the objects' rectangles
    density: float = 0.0                           # texels per metre it gives (0: not known)
    pieces: dict = field(default_factory=dict)     # ATLAS: {object name: atlas.Piece}

    def lines(self, kind: str) -> list[str]:
        what = "atlas" if kind == "ATLAS" else "shared UV map"
        density = f", {self.density:.4g} texels per metre" if self.density else ""
        head = [f"{what.capitalize()} '{self.name}': {self.width}x{self.height}{density}"]
        if self.layout is not None:
            head += [f"  {line}" for line in self.layout.lines()]
        return head


def share(targets, depsgraph, settings, scene) -> SharedImage:
    """One set of new images for all ``targets`` (the plan's, with ``obj`` and ``uv``): their
    texture sets become one shared set each; BakeError where they do not fit."""
    pieces, total_area, total_share = [], 0.0, 0.0
    for target in targets:
        area, uvs = surface(target.obj, target.obj.evaluated_get(depsgraph).data, target.uv, scene)
        share_of = atlas.uv_area(uvs)
        flat = uvs.reshape(-1, 2)
        pieces.append(atlas.Piece(target.obj.name, area, tuple(flat.min(axis=0)), tuple(flat.max(axis=0)), share_of))
        total_area += area
        total_share += share_of
    if settings.image_layout == "ATLAS":
        padding = 2 * settings.margin + 2          # margins meet between the rectangles, never reach in
        try:
            layout = atlas.layout(pieces, settings.width, settings.height, padding, settings.texel_density or None,
                                  MAX_IMAGE_SIZE)
        except ValueError as error:
            raise BakeError(str(error)) from None
        shared = SharedImage(settings.atlas_name, layout.width, layout.height, layout, layout.density,
                             {p.name: p for p in layout.pieces})
    else:
        width, height = settings.width, settings.height
        if settings.texel_density:
            width = height = atlas.image_side(settings.texel_density, total_area, total_share, MAX_IMAGE_SIZE)
        density = float(np.sqrt(total_share * width * height / total_area)) if total_area > 0 else 0.0
        shared = SharedImage(settings.atlas_name, width, height, density=density)
    for target in targets:
        target.texture_sets = [TextureSet(settings.atlas_name, None, shared.width, shared.height, shared=True)]
    return shared


def in_atlas(surface_mesh, piece: atlas.Piece, shared: SharedImage):
    """A target's SurfaceMesh with its UVs moved into its rectangle of the atlas."""
    return dataclasses.replace(surface_mesh, loop_uvs=atlas.to_atlas(surface_mesh.loop_uvs, piece, shared.width,
                                                                     shared.height))


def overlaps(works) -> str | None:
    """A note where targets sharing a UV map's image cover the same texels (their UV maps overlap:
    the later target's texels win), else None.  Reads the texels each target's tiles filled (its
    output buffers, ``results.TextureSet.buffers``)."""
    covered: dict = {}
    for work in works:
        for texture_set in work.texture_sets:
            if texture_set.shared and texture_set.buffers is not None:
                covered.setdefault(texture_set.base, []).append((work.object_name, texture_set.buffers.covered))
    notes = []
    for name, masks in covered.items():
        count = np.sum([m.astype(np.int32) for _, m in masks], axis=0) if masks else 0
        twice = int(np.count_nonzero(count > 1))
        if twice:
            notes.append(f"{twice:,} texels of '{name}' are covered by more than one of "
                         f"{', '.join(n for n, _ in masks)}: their UV maps overlap there and the later object's texels "
                         "win; lay the UV map out over all of them (UV > Lightmap Pack of the selection) or bake an "
                         "atlas")
    return "; ".join(notes) or None


def write_atlas_uv_maps(atlas_uvs: dict, warnings: list) -> list[str]:
    """Each atlas target gets its moved UVs as the UV map ``sb_atlas`` (through which the atlas is
    read); the objects written.  ``atlas_uvs``: {object name: (L, 2) UVs per face corner}."""
    import bpy

    written = []
    for name, uvs in atlas_uvs.items():
        obj = bpy.data.objects.get(name)
        if obj is None or obj.type != "MESH" or len(obj.data.loops) != len(uvs):
            warnings.append(f"'{name}' changed (or its modifiers change its faces): the UV map {atlas.ATLAS_UV_MAP} "
                            "of its part of the atlas was not written")
            continue
        layer = obj.data.uv_layers.get(atlas.ATLAS_UV_MAP) or obj.data.uv_layers.new(name=atlas.ATLAS_UV_MAP,
                                                                                   do_init=False)
        layer.data.foreach_set("uv", np.asarray(uvs, np.float32).ravel())
        obj.data.update()
        written.append(name)
    return written


def shared_destination(target_plan, target, shared, settings) -> None:
    """A target's part of the shared images, in its plan (``planning.TargetPlan``)."""
    images = sum(len(REGISTRY[o].groups(settings)) for o in settings.outputs)
    where = ""
    if shared.layout is not None:
        piece = shared.pieces[target.obj.name]
        where = f"its {piece.width}x{piece.height} at ({piece.x}, {piece.y}) of "
        target_plan.shade_points = int(min(1.0, piece.uv_share / max(
            (piece.uv_max[0] - piece.uv_min[0]) * (piece.uv_max[1] - piece.uv_min[1]), 1e-12)) * piece.width
            * piece.height * settings.first_pass_samples ** 2)
    target_plan.destination = (f"{where}{images} shared new images '{shared.name}_...' {shared.width}x{shared.height}"
                               f" via UV map '{atlas.ATLAS_UV_MAP if shared.layout is not None else target.uv}'")
