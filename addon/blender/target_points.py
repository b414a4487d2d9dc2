"""What a target's tiles of shade points need from Blender (``addon/tiles.py`` makes them): the
material's normals (``materials.MaterialNormals``) and slots of its triangles (TargetShading),
glossy's roughness and the tangent space."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..settings import BakeSettings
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
