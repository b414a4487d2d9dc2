"""The diffuse colour (albedo) of a mesh object's surface, per texel or per face corner, as Cycles'
Diffuse Color bake gives it: the input that bounced light needs (each occluder's and target's
share of the light it receives that it sends on).

    from silhouette_bake.blender import albedo          # addon.blender.albedo in the repository
    texels = albedo.texel_albedo(obj, 256, 256)          # TexelAlbedo: rgb (H, W, 3), mask (H, W)
    corners = albedo.corner_albedo(obj)                  # CornerAlbedo: rgb (L, 3) per face corner
    per_vertex = corners.per_vertex()                    # (V, 3), the mean of each vertex's corners

The node tree is evaluated by Blender itself (``material_bakes.py``: a one-sample Cycles bake of
type Diffuse with the Color pass only), so it is whatever Cycles' diffuse closures weigh: a
Diffuse BSDF's colour; for the Principled BSDF its base colour times (1 - metallic) times (1 -
transmission), under its specular layer's share (at the default IOR 1.5 and roughness 0.5, 0.9625
of the base colour seen straight on); image textures, vertex colours and any other node included.
Texels lie where Cycles samples them (``addon/texels.py``: pixel (i, j) at UV ((i + 0.501) / W,
(j + 0.502) / H), row 0 at the bottom), corners where Cycles' vertex bakes put them
(``addon/vertex_samples.py``), so they line up with the bake's own shade points.  Values are
linear (scene-referred), as a float image holds them.  An object without a material has Cycles'
default surface (0.770 grey, a Principled BSDF of base colour 0.8).  Each call leaves the file as it
found it.
"""
from __future__ import annotations

from dataclasses import dataclass

import bpy
import numpy as np

from . import export, material_bakes
from .errors import BakeError


@dataclass(frozen=True)
class TexelAlbedo:
    """An object's albedo on a W x H texel grid of UV map ``uv_map`` (UDIM tile ``tile``)."""

    object_name: str
    uv_map: str
    tile: int
    rgb: np.ndarray          # (H, W, 3) float32, linear, row 0 at the bottom
    mask: np.ndarray         # (H, W) bool: texels a UV triangle covers (and the margin)

    def at(self, uv) -> np.ndarray:
        """(P, 3) albedo at UV points: the texel each falls in (uv in the tile's 0-1 square)."""
        uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        height, width = self.mask.shape
        column = np.clip(np.floor(uv[:, 0] * width).astype(np.int64), 0, width - 1)
        row = np.clip(np.floor(uv[:, 1] * height).astype(np.int64), 0, height - 1)
        return self.rgb[row, column]


@dataclass(frozen=True)
class CornerAlbedo:
    """An object's albedo at each face corner (loop), and the corners' vertices."""

    object_name: str
    rgb: np.ndarray          # (L, 3) float32, linear
    loop_vertex: np.ndarray  # (L,) vertex of each corner

    def per_vertex(self) -> np.ndarray:
        """(V, 3) the mean over each vertex's corners (how Cycles fills a point-domain attribute)."""
        count = int(self.loop_vertex.max()) + 1 if len(self.loop_vertex) else 0
        total = np.zeros((count, 3))
        np.add.at(total, self.loop_vertex, self.rgb)
        uses = np.bincount(self.loop_vertex, minlength=count)[:, None]
        return (total / np.maximum(uses, 1)).astype(np.float32)


def _object(obj):
    if isinstance(obj, str):
        found = bpy.data.objects.get(obj)
        if found is None:
            raise BakeError(f"no object named {obj!r}")
        obj = found
    if obj.type != "MESH":
        raise BakeError(f"{obj.name!r} is a {obj.type.lower()} object; albedo is baked on meshes")
    return obj


def texel_albedo(obj, width: int, height: int, uv_map: str = "", *, tile: int = 1001, margin: int = 0,
                 context=None) -> TexelAlbedo:
    """The albedo of ``obj`` (an object or its name) per texel of a ``width`` x ``height`` grid
    through ``uv_map`` ("": the active one), in UDIM tile ``tile``; ``margin`` texels around the
    islands are filled from their edges.  BakeError when it cannot be baked (no UV map)."""
    obj = _object(obj)
    if int(width) != width or int(height) != height or width < 1 or height < 1:
        raise ValueError(f"width and height must be positive integers, got {width} x {height}")
    uv = export.uv_layer_name(obj.data, uv_map)
    if uv is None:
        raise BakeError(f"'{obj.name}' has no UV map {uv_map!r}" if uv_map else f"'{obj.name}' has no UV map")
    origin = ((tile - 1001) % 10, (tile - 1001) // 10)
    context = context if context is not None else bpy.context
    pixels = material_bakes.bake_texels(context, obj, "DIFFUSE_COLOR", int(width), int(height), uv,
                                        uv_origin=origin, margin=int(margin))
    return TexelAlbedo(obj.name, uv, int(tile), pixels[..., :3].copy(), pixels[..., 3] > 0)


def corner_albedo(obj, *, context=None) -> CornerAlbedo:
    """The albedo of ``obj`` (an object or its name) at each face corner."""
    obj = _object(obj)
    context = context if context is not None else bpy.context
    values = material_bakes.bake_corners(context, obj, "DIFFUSE_COLOR")
    loop_vertex = np.empty(len(obj.data.loops), np.int64)
    obj.data.loops.foreach_get("vertex_index", loop_vertex)
    return CornerAlbedo(obj.name, values[:, :3].copy(), loop_vertex)


__all__ = ["CornerAlbedo", "TexelAlbedo", "corner_albedo", "texel_albedo"]
