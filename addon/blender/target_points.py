"""What a target's tiles of shade points need from Blender (``addon/tiles.py`` makes them): the
material's normals (``materials.MaterialNormals``) and slots of its triangles (TargetShading),
glossy's roughness, the tangent space, and (WIP, stream-merge: still over the whole texture set)
the polygon owning each texel for the Adjacent Faces margin."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..settings import BakeSettings
from ..texels import rasterize_uv
from . import export, glossy_materials, materials
from .errors import BakeError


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


def texel_owners(surface, texture_set, samples, settings) -> np.ndarray:
    """(H * W,) the polygon that owns each baked texel (its sample point), -1 elsewhere: the
    adjacent-faces margin's map (``addon/margins.py``)."""
    if settings.first_pass_footprint == "TEXEL" and settings.first_pass_samples > 1:  # points on several triangles
        samples = rasterize_uv(surface.triangle_uvs(), texture_set.width, texture_set.height,
                               triangles=texture_set.triangles, uv_origin=texture_set.uv_origin)
    owner = np.full(texture_set.width * texture_set.height, -1, np.int64)
    owner[samples.pixel] = surface.triangle_polygons[samples.triangle]
    return owner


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
