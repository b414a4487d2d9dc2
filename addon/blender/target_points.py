"""The shade points of a bake's targets, target by target: its texels (texture set by texture set;
with adaptive anti-aliasing one point per texel and each set's refiner), or its face corners;
with selected to active where their rays hit the sources (``source_mapping.py``); with the
material's normals where it has them (``materials.MaterialNormals``), gathered into one list of
SurfacePoints for the bake (``bake.py``, ``addon/surface_integration.py``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import surface_integration as surfaces
from ..antialiasing import TexelRefiner
from ..results import TargetWork
from ..settings import BakeSettings
from ..texels import rasterize_uv, texel_shade_points
from ..tiles import surface_points
from ..vertex_samples import corner_shade_points, loop_vertices
from . import export, glossy_materials, materials
from .errors import BakeError


@dataclass
class ShadePointList:
    """The bake's shade points as they are made, target by target."""

    parts: list = field(default_factory=list)     # SurfacePoints
    count: int = 0
    works: int = 0          # the index of the target being added
    roughness_of: object = None    # glossy: the current target's roughness per loop triangle, or a number

    def add(self, points, surface: surfaces.SurfacePoints | None = None) -> tuple[int, int]:
        """Appends ShadePoints (as ``surface``, their SurfacePoints, where given); their (start,
        stop) in the bake's arrays."""
        self.parts.append(surface if surface is not None else surfaces.SurfacePoints.from_shade_points(points))
        self.count += len(points)
        return self.count - len(points), self.count

    def concatenated(self) -> surfaces.SurfacePoints:
        return surfaces.SurfacePoints.concatenate(self.parts)


@dataclass
class TargetShading:
    """A target's material normals (``materials.MaterialNormals``) and its triangles' material slots."""

    normals: materials.MaterialNormals
    name: str
    triangle_slots: np.ndarray

    def texel_normals(self, index: int, texture_set, surface, mapper):
        """``material_normals(samples, points)`` of texture set ``index``'s shade points: the
        material's shading normals (None: the mesh's), for the one-point pass and the refiners."""
        slots = None if mapper is not None else self.triangle_slots
        return lambda samples, points: self.normals.texel_normals(self.name, index, texture_set, samples, points,
                                                                  surface, slots)


def texel_points(work: TargetWork, sets, surface, settings, mapper, target_cage, shade_points: ShadePointList,
                 shading: TargetShading, refiners: dict) -> None:
    """The shade points of a target's texels, texture set by texture set (selected to active:
    where their rays hit the sources).  With adaptive anti-aliasing, one point per texel and each
    texture set's refiner in ``refiners`` ({(work index, set index): refiner}, ``addon/antialiasing.py``),
    which gives its footprints' points the same material normals."""
    for index, texture_set in enumerate(sets):
        refiner = None
        normals_of = shading.texel_normals(index, texture_set, surface, mapper)
        if mapper is None:
            points, samples = texel_shade_points(surface, texture_set.width, texture_set.height,
                                                 triangles=texture_set.triangles,
                                                 samples_per_axis=settings.first_pass_samples,
                                                 uv_origin=texture_set.uv_origin,
                                                 footprint=settings.first_pass_footprint)
            if settings.adaptive:
                refiner = TexelRefiner(surface, texture_set.uv_origin)
        else:
            every, samples, points, refiner = mapper.texels(target_cage, surface, texture_set, settings)
            work.sampled += int(every.mask.sum())
            work.missed += int(every.mask.sum() - samples.mask.sum())
        if refiner is not None:
            refiner.material_normals = normals_of
            refiner.roughness_of = shade_points.roughness_of
            refiners[(shade_points.works, index)] = refiner
        texture_set.samples = samples
        if settings.margin and settings.margin_type == "ADJACENT_FACES":
            texture_set.owner = texel_owners(surface, texture_set, samples, settings)
        if work.tangents is not None:  # the target's own point of each sample
            work.frames.append((samples.triangle, samples.barycentric))
        texture_set.start, texture_set.stop = shade_points.add(points, surface_points(
            points, surface, mapper, normals_of(samples, points), shade_points.roughness_of))
    work.texture_sets = sets
    work.start, work.stop = sets[0].start, sets[-1].stop


def texel_owners(surface, texture_set, samples, settings) -> np.ndarray:
    """(H * W,) the polygon that owns each baked texel (its sample point), -1 elsewhere: the
    adjacent-faces margin's map (``addon/margins.py``)."""
    if settings.first_pass_footprint == "TEXEL" and settings.first_pass_samples > 1:  # points on several triangles
        samples = rasterize_uv(surface.triangle_uvs(), texture_set.width, texture_set.height,
                               triangles=texture_set.triangles, uv_origin=texture_set.uv_origin)
    owner = np.full(texture_set.width * texture_set.height, -1, np.int64)
    owner[samples.pixel] = surface.triangle_polygons[samples.triangle]
    return owner


def corner_points(work: TargetWork, surface, mapper, target_cage, shade_points: ShadePointList,
                  shading: TargetShading) -> None:
    """The shade points of a target's face corners (selected to active: where their rays hit the sources)."""
    points = corner_shade_points(surface)
    frame = (points.triangle, points.barycentric)
    triangles = points.triangle
    if mapper is not None:
        hits, points = mapper.map(target_cage, points.triangle, points.barycentric, points.target)
        work.sampled, work.missed = len(hits.source), hits.misses
        frame = (frame[0][hits.hit], frame[1][hits.hit])
    if work.tangents is not None:
        work.frames.append(frame)
    work.points = points
    work.loop_count = surface.loop_count
    work.vertex_count = len(surface.positions)
    work.loop_vertex = loop_vertices(surface)
    slots = None if mapper is not None else shading.triangle_slots
    normals = shading.normals.corner_normals(shading.name, points, slots, triangles)
    work.start, work.stop = shade_points.add(points, surface_points(points, surface, mapper, normals,
                                                                    shade_points.roughness_of))


def target_roughness(obj, mesh, surface, settings, mapper):
    """Glossy: the target's roughness per loop triangle (selected to active: the setting), else None."""
    if "glossy" not in settings.outputs:
        return None
    if mapper is not None:
        return settings.glossy_roughness
    return glossy_materials.triangle_roughness(obj, mesh, surface.triangle_polygons, settings)


def tangent_space(obj, mesh, settings: BakeSettings, uv: str | None):
    """The target's tangent space for the bake's UV map (attributes: the chosen or active one)."""
    name = uv or export.uv_layer_name(mesh, settings.uv_map)
    if name is None:
        raise BakeError(f"'{obj.name}' has no UV map, which tangent space is built from: unwrap it, or bake "
                        "bent normals in world or object space")
    try:
        return export.tangent_space(mesh, obj.matrix_world, name)
    except ValueError as error:
        raise BakeError(f"'{obj.name}': {error}") from None
