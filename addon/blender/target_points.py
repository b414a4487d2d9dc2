"""A target's shade points, texture set by texture set or corner by corner (selected to active:
where their rays hit the sources), with the material's normals where it has them
(``materials.MaterialNormals``), gathered into one list for the bake (``bake.py``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import surface_integration as surfaces
from ..results import TargetWork
from ..settings import BakeSettings
from ..texels import texel_shade_points
from ..vertex_samples import corner_shade_points, loop_vertices
from . import export, materials
from .errors import BakeError


@dataclass
class ShadePointList:
    """The bake's shade points as they are made, target by target."""

    parts: list = field(default_factory=list)     # SurfacePoints
    count: int = 0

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


def texel_points(work: TargetWork, sets, surface, settings, mapper, target_cage, shade_points: ShadePointList,
                  shading: TargetShading) -> None:
    """The shade points of a target's texels, texture set by texture set (selected to active:
    where their rays hit the sources)."""
    for index, texture_set in enumerate(sets):
        if mapper is None:
            points, samples = texel_shade_points(surface, texture_set.width, texture_set.height,
                                                 triangles=texture_set.triangles,
                                                 samples_per_axis=settings.samples_per_axis,
                                                 uv_origin=texture_set.uv_origin, footprint=settings.texel_footprint)
        else:
            every, samples, points = mapper.texels(target_cage, surface, texture_set, settings)
            work.sampled += int(every.mask.sum())
            work.missed += int(every.mask.sum() - samples.mask.sum())
        texture_set.samples = samples
        if work.tangents is not None:  # the target's own point of each sample
            work.frames.append((samples.triangle, samples.barycentric))
        normals = shading.normals.texel_normals(shading.name, index, texture_set, samples, points, surface,
                                                None if mapper is not None else shading.triangle_slots)
        texture_set.start, texture_set.stop = shade_points.add(points, surface_points(points, surface, mapper,
                                                                                        normals))
    work.texture_sets = sets
    work.start, work.stop = sets[0].start, sets[-1].stop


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
    work.start, work.stop = shade_points.add(points, surface_points(points, surface, mapper, normals))


def surface_points(points, surface, mapper, normals=None) -> surfaces.SurfacePoints:
    """The shade points with their faces; ``normals`` (a material's) replace theirs."""
    edges = None
    if mapper is None:  # on the target itself (selected to active: on the sources)
        edges = surfaces.edge_distances(surface.positions, surface.triangle_vertices, points.triangle,
                                        points.barycentric)
    return surfaces.SurfacePoints.from_shade_points(points, normals, edges)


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
