"""The shade points of a bake's targets, target by target: its texels (texture set by texture set;
with adaptive anti-aliasing one point per texel and each set's refiner), or its face corners;
with selected to active where their rays hit the sources (``source_mapping.py``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..antialiasing import TexelRefiner
from ..results import TargetWork
from ..texels import rasterize_uv, texel_shade_points
from ..vertex_samples import corner_shade_points, loop_vertices


@dataclass
class ShadePointList:
    """The bake's shade points as they are made, target by target."""

    position: list = field(default_factory=list)
    normal: list = field(default_factory=list)
    surface_position: list = field(default_factory=list)  # before the shadow terminator's lift
    count: int = 0
    works: int = 0          # the index of the target being added

    def add(self, points) -> tuple[int, int]:
        """Appends ShadePoints; their (start, stop) in the bake's arrays."""
        self.position.append(points.position)
        self.normal.append(points.normal)
        self.surface_position.append(points.surface_position)
        self.count += len(points)
        return self.count - len(points), self.count

    def concatenated(self, name: str) -> np.ndarray:
        parts = getattr(self, name)
        return np.concatenate(parts) if parts else np.zeros((0, 3))


def texel_points(work: TargetWork, sets, surface, settings, mapper, target_cage, shade_points: ShadePointList,
                 refiners: dict) -> None:
    """The shade points of a target's texels, texture set by texture set (selected to active:
    where their rays hit the sources).  With adaptive anti-aliasing, one point per texel and each
    texture set's refiner in ``refiners`` ({(work index, set index): refiner}, ``addon/antialiasing.py``)."""
    for index, texture_set in enumerate(sets):
        refiner = None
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
            refiners[(shade_points.works, index)] = refiner
        texture_set.samples = samples
        if settings.margin and settings.margin_type == "ADJACENT_FACES":
            texture_set.owner = texel_owners(surface, texture_set, samples, settings)
        if work.tangents is not None:  # the target's own point of each sample
            work.frames.append((samples.triangle, samples.barycentric))
        texture_set.start, texture_set.stop = shade_points.add(points)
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


def corner_points(work: TargetWork, surface, mapper, target_cage, shade_points: ShadePointList) -> None:
    """The shade points of a target's face corners (selected to active: where their rays hit the sources)."""
    points = corner_shade_points(surface)
    frame = (points.triangle, points.barycentric)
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
    work.start, work.stop = shade_points.add(points)
