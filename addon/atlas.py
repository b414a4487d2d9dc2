"""Image sizes from a texel density, and atlases shared by several objects (pure Python and numpy).

**Texel density** (texels per metre along the surface): an object whose UV map covers a share a
of its image (the sum of its UV triangles' areas) and whose surface has the area A (world space,
square metres) gets ``density^2 A`` texels on its surface from a square image of side
``density sqrt(A / a)`` (:func:`image_side`), rounded up to a multiple of four.

**Atlas** (``image_layout = "ATLAS"``): the selected objects share one set of new images.  Each
object's UV layout (the bounding box of its UV map) goes into a rectangle of its own, as large as
the texel density asks, or, without one, with one density for all that fills the atlas's size
(:func:`layout`, shelf packing, tallest first, ``padding`` texels between rectangles so that one
object's margin does not reach another's texels).  Each object's UVs are moved into its
rectangle (:func:`to_atlas`), and the bake writes them as a UV map of its own (``sb_atlas``),
through which the atlas is read.

**Shared UV map** (``image_layout = "SHARED_UV"``): the objects' UV map (a lightmap UV map laid
out over all of them, e.g. by Blender's Lightmap Pack over the selection) already places each in
its own part of one image: they bake into one set of images through it, unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LAYOUTS = ("PER_OBJECT", "ATLAS", "SHARED_UV")
#: The UV map an atlas bake adds to each object.
ATLAS_UV_MAP = "sb_atlas"
#: Image sides are rounded up to a multiple of this.
SIDE_STEP = 4


def surface_area(positions: np.ndarray, triangles: np.ndarray) -> float:
    """World-space area of a triangle mesh (square scene units)."""
    p = np.asarray(positions, dtype=np.float64)[np.asarray(triangles, dtype=np.int64)]
    return float(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())


def uv_area(triangle_uvs: np.ndarray) -> float:
    """The share of the UV square its triangles cover (overlaps counted twice)."""
    t = np.asarray(triangle_uvs, dtype=np.float64)
    a, b = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    return float(0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum())


def _rounded(side: float, largest: int) -> int:
    return int(min(largest, max(SIDE_STEP, SIDE_STEP * math.ceil(side / SIDE_STEP - 1e-9))))


def image_side(density: float, area: float, uv_share: float, largest: int) -> int:
    """The side of a square image that gives a surface of ``area`` whose UVs cover ``uv_share``
    of the image ``density`` texels per unit length (a multiple of four, at most ``largest``)."""
    if not (density > 0 and area > 0 and uv_share > 0):
        raise ValueError(f"texel density needs a surface and UVs with an area (density {density}, area {area}, "
                         f"UV share {uv_share})")
    return _rounded(density * math.sqrt(area / uv_share), largest)


@dataclass(frozen=True)
class Piece:
    """One object's part of an atlas: what it brings (its surface area, its UVs' bounding box and
    the area its UV triangles cover in it) and where it went (a rectangle, in texels)."""

    name: str
    area: float
    uv_min: tuple[float, float]
    uv_max: tuple[float, float]
    uv_share: float
    x: int = 0
    y: int = 0
    width: int = 0
    height: int = 0

    def size_at(self, density: float) -> tuple[int, int]:
        """The rectangle (texels) that gives this object ``density`` texels per unit length."""
        bw, bh = (max(self.uv_max[k] - self.uv_min[k], 1e-12) for k in (0, 1))
        texels = density ** 2 * self.area * bw * bh / max(self.uv_share, 1e-12)   # rectangle area
        height = math.sqrt(texels * bh / bw)
        return max(1, math.ceil(height * bw / bh)), max(1, math.ceil(height))


@dataclass
class AtlasLayout:
    """Where each object lies in an atlas of ``width`` x ``height`` texels, and the density."""

    width: int
    height: int
    density: float
    pieces: list = field(default_factory=list)

    def piece(self, name: str) -> Piece:
        return next(p for p in self.pieces if p.name == name)

    def lines(self) -> list[str]:
        return [f"{p.name}: {p.width}x{p.height} at ({p.x}, {p.y})" for p in self.pieces]


def _shelves(sizes: list[tuple[int, int]], width: int, padding: int):
    """Shelf packing, tallest first: (positions, used height) of rectangles in a strip ``width``
    wide, or None if one is wider than the strip."""
    order = sorted(range(len(sizes)), key=lambda i: (-sizes[i][1], -sizes[i][0], i))
    positions = [None] * len(sizes)
    x = y = shelf = 0
    for i in order:
        w, h = sizes[i]
        if w > width:
            return None
        if x and x + w > width:
            x, y = 0, y + shelf + padding
            shelf = 0
        positions[i] = (x, y)
        x += w + padding
        shelf = max(shelf, h)
    return positions, y + shelf


def layout(pieces: list[Piece], width: int, height: int, padding: int, density: float | None = None,
           largest: int = 65536) -> AtlasLayout:
    """The atlas of ``pieces``: with a ``density``, rectangles that size and the smallest square
    (a multiple of four) that holds them; without, the largest common density whose rectangles fit
    ``width`` x ``height``.  ValueError where nothing fits."""
    if not pieces:
        raise ValueError("an atlas needs at least one object")
    if density:
        sizes = [p.size_at(density) for p in pieces]
        side = _rounded(max(max(w for w, _ in sizes), math.sqrt(sum(w * h for w, h in sizes))), largest)
        while True:
            packed = _shelves(sizes, side, padding)
            if packed is not None and packed[1] <= side:
                break
            if side >= largest:
                raise ValueError(f"a texel density of {density:g} per unit needs an atlas larger than "
                                 f"{largest}x{largest}: lower it")
            side = _rounded(side * 1.1 + SIDE_STEP, largest)
        width = height = side
    else:
        low, high = 0.0, 1.0
        while _fits(pieces, high, width, height, padding):
            high *= 2.0
        for _ in range(40):
            middle = 0.5 * (low + high)
            low, high = (middle, high) if _fits(pieces, middle, width, height, padding) else (low, middle)
        density = low
        if density <= 0:
            raise ValueError(f"{len(pieces)} objects do not fit an atlas of {width}x{height} with {padding} texels "
                             "between them: make it larger")
        sizes = [p.size_at(density) for p in pieces]
        packed = _shelves(sizes, width, padding)
    positions, _ = packed
    placed = [Piece(p.name, p.area, p.uv_min, p.uv_max, p.uv_share, x, y, w, h)
              for p, (x, y), (w, h) in zip(pieces, positions, sizes, strict=True)]
    return AtlasLayout(int(width), int(height), float(density), placed)


def _fits(pieces, density: float, width: int, height: int, padding: int) -> bool:
    if density <= 0:
        return True
    packed = _shelves([p.size_at(density) for p in pieces], width, padding)
    return packed is not None and packed[1] <= height


def to_atlas(loop_uvs: np.ndarray, piece: Piece, width: int, height: int) -> np.ndarray:
    """An object's UVs moved into its rectangle of the atlas (its bounding box onto the rectangle,
    keeping its proportions)."""
    uv = np.asarray(loop_uvs, dtype=np.float64)
    lo = np.asarray(piece.uv_min)
    span = np.maximum(np.asarray(piece.uv_max) - lo, 1e-12)
    scale = min(piece.width / span[0], piece.height / span[1])   # texels per UV unit
    texels = (uv - lo) * scale + (piece.x, piece.y)
    return texels / (width, height)
