"""Bake margins: texels filled around UV islands, of Blender's two types (pure numpy, no ``bpy``).

- ``EXTEND``: each ring copies the weighted mean of the ring inside it
  (``addon.texels.extend_margin``, Blender's ``IMB_filter_extend``).
- ``ADJACENT_FACES`` (Blender's default, ``render.bake.margin_type``): a texel beside an island's
  edge takes the value the surface has across that edge, from the face on the other side of the
  seam, wherever that face lies in the UV map; so a mip-mapped or filtered lookup near a seam
  reads the surface's own continuation instead of a smear of the island's border.

How Blender does it (``render/intern/texture_margin.cc``), reproduced step by step here:

1. A map of which polygon owns each baked texel (its sample point, as the bake rasterises it).
2. The baked texels are extended by two rings (``EXTEND``), so that bilinear look-ups just inside
   an island's edge read sensible values; the margin overwrites those rings.
3. A Dijkstra walk from the islands over the empty texels (steps of 2 along an axis, 3 along a
   diagonal), as far as ``2 (margin + 1)``, remembers for each texel the owner of the island texel
   its shortest path starts from; a texel beside several starts with the first neighbour in the
   order left-down... that Blender tries (:data:`DIRECTIONS`).
4. For each reached texel, the nearest edge of that polygon (of those the texel lies outside of,
   and onto which it projects) is found, and the texel is mirrored across the edge into the
   adjacent polygon over the shared mesh edge (the UV edge there may lie anywhere); when that
   point's texel belongs to another polygon, the look-up goes on from there, three steps at most.
   If the polygon itself has no such edge, its neighbours are tried and the nearest wins.
5. A texel whose look-up landed gets the image's bilinear value there; the rest (corners, narrow
   faces) are filled by ``EXTEND`` for ``margin`` rings.

Blender reads each look-up from the image as it is being written, in row order; here the reads
are repeated until texels that read other margin texels agree (:data:`READ_PASSES`).  Where its
heap meets ties, Blender's walk may start a texel from another texel of the same island edge than
this one does; both then mirror across the same edge.

At scale (an 8k map): the walk runs in the native core (``walk_directions``: one byte a texel
and its heap), the look-ups go :data:`CHUNK` texels at a time, and a plan is applied to its own
texels only (the margin band around the islands), reading the image where it needs it, so no
copy of an image is made; tests/margin_reference.py states the same rule texel by texel and
tests/test_margin_layouts.py holds this module to it bit for bit.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import core_library
from .texels import extend_margin, margin_passes

MARGIN_TYPES = ("ADJACENT_FACES", "EXTEND")
#: Blender's walk directions (dx, dy) and their lengths (2 along an axis, 3 along a diagonal).
DIRECTIONS = ((-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1))
LENGTHS = (2, 3, 2, 3, 2, 3, 2, 3)
#: Look-ups followed from polygon to polygon before giving up (Blender's maxPolygonSteps).
POLYGON_STEPS = 3
#: ``walk_directions``'s mark of a texel the walk did not reach.
UNREACHED = 255
#: How often margin texels that read other margin texels are read again.
READ_PASSES = 4
#: Blender's half-texel shift of UVs to texel coordinates (with its 0.001 against aligned edges).
UV_SHIFT = 0.5 + 0.001


@dataclass(frozen=True)
class UVTopology:
    """What the adjacent-faces margin needs of a mesh: its polygons' corners in order, each
    corner's UV and the mesh edge from it to the next corner of its polygon.

    - ``polygon_start`` (F,), ``polygon_size`` (F,): ``polygons.loop_start`` and ``loop_total``;
    - ``loop_uvs`` (L, 2): the bake's UV map;
    - ``loop_edges`` (L,): ``loops.edge_index``.
    """

    polygon_start: np.ndarray
    polygon_size: np.ndarray
    loop_uvs: np.ndarray
    loop_edges: np.ndarray

    def __post_init__(self):
        for name in ("polygon_start", "polygon_size", "loop_edges"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.int64))
        object.__setattr__(self, "loop_uvs", np.asarray(self.loop_uvs, dtype=np.float64))

    @cached_property
    def loop_polygon(self) -> np.ndarray:
        return np.repeat(np.arange(len(self.polygon_start)), self.polygon_size)

    @cached_property
    def next_loop(self) -> np.ndarray:
        """Each corner's successor in its polygon."""
        loops = np.arange(len(self.loop_edges))
        polygon = self.loop_polygon
        start, size = self.polygon_start[polygon], self.polygon_size[polygon]
        return start + (loops - start + 1) % size

    @cached_property
    def partner(self) -> np.ndarray:
        """Each corner's partner over its edge: the other corner that uses the mesh edge (Blender
        pairs the first two corners of an edge), -1 on a boundary."""
        edges = self.loop_edges
        order = np.argsort(edges, kind="stable")
        partner = np.full(len(edges), -1, np.int64)
        first = np.ones(len(order), bool)
        first[1:] = edges[order[1:]] != edges[order[:-1]]
        starts = np.flatnonzero(first)
        counts = np.diff(np.append(starts, len(order)))
        pairs = starts[counts >= 2]
        a, b = order[pairs], order[pairs + 1]
        partner[a], partner[b] = b, a
        return partner


def walk_directions(covered: np.ndarray, owner: np.ndarray, margin: int) -> np.ndarray:
    """Blender's Adjacent Faces margin walk over an image, in the native core: ``covered`` (H, W)
    bool (the baked texels), ``owner`` (H, W) their polygons (< 0 for none), ``margin`` texels.
    Returns (H, W) uint8: for each empty texel the walk reached, the index into
    ``DIRECTIONS`` of the step that reached it (it came from the texel minus that step);
    255 elsewhere.  One byte a texel and the walk's heap: no per-texel Python."""
    covered = np.ascontiguousarray(covered, dtype=bool)
    owner = np.ascontiguousarray(owner, dtype=np.int32)
    if covered.ndim != 2 or owner.shape != covered.shape:
        raise ValueError(f"covered and owner must be (H, W) images of one shape, got {covered.shape} and "
                         f"{owner.shape}")
    height, width = covered.shape
    direction = np.empty((height, width), np.uint8)
    status = core_library.Status()
    pointer = core_library.ptr
    core_library.load_library().sb_margin_walk(pointer(covered.view(np.uint8), ctypes.c_uint8),
                                               pointer(owner, ctypes.c_int32), width, height, int(margin),
                                               pointer(direction, ctypes.c_uint8), ctypes.byref(status))
    core_library.check(status, "margin walk")
    return direction


class MarginPlan:
    """The margin of one texture set, worked out once from its coverage and applied to each of
    its images (:func:`plan`).  An Adjacent Faces plan holds only its margin texels (sorted flat
    indices) and their look-ups, and applies itself to them alone: its memory follows the margin
    (about the islands' outline times ``margin``), not the image."""

    def __init__(self, mask: np.ndarray, margin: int, margin_type: str, look_ups=None):
        self.mask = np.asarray(mask, dtype=bool)
        self.margin = int(margin)
        self.margin_type = margin_type
        self.look_ups = look_ups        # ADJACENT_FACES: MarginLookUps
        if self.margin_type == "EXTEND" or self.look_ups is None:
            _, self.filled = self._extend(np.zeros(self.mask.shape + (1,)))
        else:
            texels, _ = self._adjacent(None, 1)
            self.filled = self.mask.copy()
            self.filled.ravel()[texels] = True

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``image`` (H, W, C), valid where the mask is, with its margin filled (zero elsewhere)."""
        dtype = np.result_type(image.dtype, np.float32)
        if self.margin_type == "EXTEND" or self.look_ups is None:
            return self._extend(np.asarray(image, dtype=np.float64))[0].astype(dtype)
        out = np.zeros(image.shape, dtype)
        out[self.mask] = image[self.mask]
        texels, values = self._adjacent(image, image.shape[2])
        out.reshape(-1, image.shape[2])[texels] = values
        return out

    def apply_in_place(self, image: np.ndarray) -> None:
        """As :meth:`apply`, written into ``image`` (H, W, C) itself (a view of a larger buffer
        will do): the margin's texels only are computed, no copy of the image is made."""
        if self.margin_type == "EXTEND" or self.look_ups is None:
            image[...] = self.apply(image)
            return
        texels, values = self._adjacent(image, image.shape[2])
        np.copyto(image, 0, where=~self.filled[..., None])
        rows, columns = np.divmod(texels, self.mask.shape[1])
        image[rows, columns] = values

    def _extend(self, image: np.ndarray):
        out, grown = extend_margin(image, self.mask, self.margin)
        out[~grown] = 0.0
        return out, grown

    def _adjacent(self, image, channels: int):
        """(flat indices of the margin texels filled, ascending; their (N, C) float64 values): the
        values main's dense steps 2 and 5 give them, computed for these texels alone.  ``image``
        None: zeros (for the filled mask)."""
        height, width = self.mask.shape
        look_ups = self.look_ups
        # Step 2: two rings of EXTEND (what the look-ups read where they fall just outside an island).
        padded = _padded(self.mask)
        rings = [(_unpad(candidates, width, height), mean) for candidates, mean in
                 margin_passes(padded.ravel(), width, height, _outline(padded, width), 2,
                               lambda neighbours: np.zeros(neighbours.shape + (0,)))]
        state = _ImageState(image, self.mask, channels, np.union1d(look_ups.reached, np.concatenate(
            [texels for texels, _ in rings] + [np.zeros(0, np.int64)])))
        padded = _padded(self.mask)
        for candidates, mean in margin_passes(padded.ravel(), width, height, _outline(padded, width), 2,
                                              state.read_padded):
            state.write(_unpad(candidates, width, height), mean)
        # Step 5: each margin texel reads its bilinear value, in row order.
        hit_slot = state.slots(look_ups.hit)
        hit_index = np.full(len(state.region), -1, np.int64)
        hit_index[hit_slot] = np.arange(len(hit_slot))
        hit_values = state.values[hit_slot]
        for _ in range(READ_PASSES):
            new = np.empty_like(hit_values)
            for first in range(0, len(look_ups.hit), CHUNK):
                rows = slice(first, first + CHUNK)
                new[rows] = _bilinear(state, hit_index, hit_values, np.arange(first, first + len(new[rows])),
                                      look_ups.where[rows], width, height)
            if np.array_equal(new, hit_values):
                break
            hit_values = new
        # The last EXTEND fills the texels whose look-up failed; Blender counts the texels the walk did
        # not reach as filled there (with what the image holds: nothing), so they take part as zeros.
        state.finish(state.slots(look_ups.reached), hit_slot, hit_values)
        missed = np.setdiff1d(look_ups.reached, look_ups.hit, assume_unique=True)
        padded[1:-1, 1:-1] = True
        flat = padded.ravel()
        flat[_pad(missed, width)] = False
        newest = np.unique((_pad(missed, width)[:, None] + np.array([-1, 1, -width - 2, width + 2])).ravel())
        newest = newest[flat[newest]]
        grown = [look_ups.hit]
        for candidates, mean in margin_passes(flat, width, height, newest, self.margin, state.read_padded):
            texels = _unpad(candidates, width, height)
            state.write(texels, mean)
            grown.append(texels)
        texels = np.sort(np.concatenate(grown))
        return texels, state.values[state.slots(texels)]


@dataclass(frozen=True)
class MarginLookUps:
    """An Adjacent Faces plan's texels (flat indices, ascending): those the walk reached, those of
    them whose look-up landed (``hit``) and where they read (``where`` (N, 2), texel coordinates)."""

    reached: np.ndarray
    hit: np.ndarray
    where: np.ndarray


#: Texels looked up and read per numpy pass (bounds the temporaries of a large map's margin).
CHUNK = 1 << 18


class _ImageState:
    """What main's dense float64 image held at each texel as the margin's steps went, without
    making that image: the baked image, and at the texels of ``region`` (flat, ascending: the
    texels the walk reached and the two EXTEND rings) the values written there (the rings, then,
    after ``finish``, the look-ups' values, zero where the walk did not reach, the last EXTEND's)."""

    def __init__(self, image, mask: np.ndarray, channels: int, region: np.ndarray):
        self.image, self.mask, self.channels, self.region = image, mask.ravel(), channels, region
        self.width = mask.shape[1]
        self.values = self._image_at(region)
        self.finished = False
        # Each texel's row in ``values`` (-1: none), 4 bytes a texel while the margin is applied:
        # the reads below are random, and a search of the region costs ten times more.
        self.slot = np.full(mask.size, -1, np.int32)
        self.slot[region] = np.arange(len(region), dtype=np.int32)

    def locate(self, texels: np.ndarray):
        """(in the region (n,) bool, their rows in ``values`` (valid where they are))."""
        at = self.slot[texels]
        return at >= 0, at

    def _image_at(self, texels: np.ndarray) -> np.ndarray:
        if self.image is None:
            return np.zeros((len(texels), self.channels))
        rows, columns = np.divmod(texels, self.width)
        return np.asarray(self.image[rows, columns], dtype=np.float64)

    def slots(self, texels: np.ndarray) -> np.ndarray:
        """Rows in ``values`` of ``texels``, all of the region."""
        return self.slot[texels].astype(np.int64)

    def write(self, texels: np.ndarray, values: np.ndarray) -> None:
        self.values[self.slots(texels)] = values

    def read(self, texels: np.ndarray, located=None) -> np.ndarray:
        """(n, C) the values at ``texels`` (flat indices of the image); ``located``: their
        :func:`_find` in the region, if known."""
        held, at = self.locate(texels) if located is None else located
        out = self._image_at(texels)
        if self.finished:
            out[~held & ~self.mask[texels]] = 0.0
        out[held] = self.values[at[held]]
        return out

    def read_padded(self, neighbours: np.ndarray) -> np.ndarray:
        """(Q, 8, C) the values at padded texels ``neighbours`` (Q, 8) (the frame reads 0)."""
        texels = _unpad(neighbours.ravel(), self.width, len(self.mask) // self.width)
        inside = texels >= 0
        out = np.zeros((len(texels), self.channels))
        out[inside] = self.read(texels[inside])
        return out.reshape(neighbours.shape + (self.channels,))

    def finish(self, reached_slots: np.ndarray, hit_slots: np.ndarray, hit_values: np.ndarray) -> None:
        """The image after step 5: zero where the walk did not reach, the look-ups' values."""
        unreached = np.ones(len(self.region), bool)
        unreached[reached_slots] = False
        self.values[unreached] = 0.0
        self.values[hit_slots] = hit_values
        self.finished = True


def _padded(mask: np.ndarray) -> np.ndarray:
    """``mask`` in a frame of one texel (``texels.margin_passes``' layout), (H + 2, W + 2)."""
    padded = np.zeros((mask.shape[0] + 2, mask.shape[1] + 2), bool)
    padded[1:-1, 1:-1] = mask
    return padded


def _outline(padded: np.ndarray, width: int) -> np.ndarray:
    """Flat padded indices of the set texels of ``padded`` with an unset 4-neighbour."""
    inner = padded[1:-1, 1:-1]
    edge = inner & ~(padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:])
    return _pad(np.flatnonzero(edge), width)


def _pad(texels: np.ndarray, width: int) -> np.ndarray:
    rows, columns = np.divmod(np.asarray(texels, np.int64), width)
    return (rows + 1) * (width + 2) + columns + 1


def _unpad(padded: np.ndarray, width: int, height: int) -> np.ndarray:
    """Flat image indices of padded ones (-1 on the frame)."""
    rows, columns = np.divmod(np.asarray(padded, np.int64), width + 2)
    rows, columns = rows - 1, columns - 1
    frame = (columns < 0) | (columns >= width) | (rows < 0) | (rows >= height)
    return np.where(frame, -1, rows * width + columns)


def plan(mask: np.ndarray, margin: int, margin_type: str, owner: np.ndarray | None = None,
         topology: UVTopology | None = None, uv_origin=(0.0, 0.0)) -> MarginPlan:
    """The margin of ``margin`` texels of ``margin_type`` around the texels of ``mask`` (H, W);
    ADJACENT_FACES needs ``owner`` (H, W) (the polygon of each baked texel, -1 elsewhere) and the
    mesh's ``topology`` (steps 1, 3 and 4 of the module docstring)."""
    if margin_type not in MARGIN_TYPES:
        raise ValueError(f"margin_type must be one of {MARGIN_TYPES}, got {margin_type!r}")
    mask = np.asarray(mask, dtype=bool)
    if margin_type == "EXTEND" or not margin:
        return MarginPlan(mask, margin, "EXTEND")
    if owner is None or topology is None:
        raise ValueError("the adjacent-faces margin needs the texels' polygons and the mesh's UV topology")
    height, width = mask.shape
    owner = np.asarray(owner).reshape(height, width)
    reached, source = _walk(owner, mask, margin)
    corners = _texel_points(topology, np.arange(len(topology.loop_uvs)), uv_origin, width, height)
    hits, wheres = [], []
    for first in range(0, len(reached), CHUNK):
        texels = reached[first:first + CHUNK]
        found, dest = _look_up(texels, source[first:first + CHUNK], owner, mask, topology, corners, width, height)
        hits.append(texels[found])
        wheres.append(dest[found])
    hit = np.concatenate(hits) if hits else np.zeros(0, np.int64)
    where = np.concatenate(wheres) if wheres else np.zeros((0, 2))
    return MarginPlan(mask, margin, margin_type, MarginLookUps(reached, hit, where))


def fill(image: np.ndarray, mask: np.ndarray, margin: int, margin_type: str, owner: np.ndarray | None = None,
         topology: UVTopology | None = None, uv_origin=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """``image`` (H, W, C) with ``margin`` texels of ``margin_type`` around the islands of
    ``mask`` (see :func:`plan`).  Returns (image, filled mask)."""
    margin_plan = plan(mask, margin, margin_type, owner, topology, uv_origin)
    return margin_plan.apply(image), margin_plan.filled


def _walk(owner: np.ndarray, mask: np.ndarray, margin: int) -> tuple[np.ndarray, np.ndarray]:
    """(the empty texels the walk reached (flat, ascending), the polygon of the island texel each
    one's walk starts from).

    Blender's Dijkstra exactly, ties included (``walk_directions``, native): the texels beside an
    island are seeded in row order (each with the first direction of DIRECTIONS that has an island
    texel behind it; note Blender's bound on that texel's row is the image's width), the list is
    used as a heap without being made one, and texels are popped and relaxed (strictly shorter
    only) in the order of the C++ standard library's heap operations, up to ``2 (margin + 1)``.
    The walk leaves one byte a texel, the direction each texel was reached from; the walks are
    followed back to their islands here, over the reached texels only."""
    height, width = mask.shape
    direction = walk_directions(mask, owner, margin).ravel()
    reached = np.flatnonzero(direction != UNREACHED)
    steps = np.array([dx + dy * width for dx, dy in DIRECTIONS], np.int64)
    at = reached - steps[direction[reached]]
    free = ~mask.ravel()
    while True:
        pending = np.flatnonzero(free[at])
        if not len(pending):
            break
        at[pending] -= steps[direction[at[pending]]]
    return reached, owner.ravel()[at].astype(np.int64)


def _texel_points(topology: UVTopology, loops: np.ndarray, uv_origin, width: int, height: int) -> np.ndarray:
    """UVs of corners in texel coordinates (texel (i, j) at (i, j)), as Blender's look-up places them."""
    uv = topology.loop_uvs[loops] - np.asarray(uv_origin, dtype=np.float64)
    return np.stack([uv[..., 0] * width - UV_SHIFT, uv[..., 1] * height - UV_SHIFT], axis=-1)


def _mirror(points: np.ndarray, polygons: np.ndarray, topology: UVTopology, corners: np.ndarray):
    """Blender's ``lookup_pixel`` for many texels at once: (found, destination (N, 2), polygon
    across, distance to the edge); ``corners`` (L, 2): :func:`_texel_points` of every corner."""
    count = len(points)
    best = np.full(count, np.inf)
    best_loop = np.full(count, -1, np.int64)
    best_t = np.zeros(count)
    size = topology.polygon_size[polygons]
    nxt = topology.next_loop
    for corner in range(int(size.max()) if count else 0):
        has = corner < size
        loop = np.where(has, topology.polygon_start[polygons] + corner, 0)
        a = corners[loop]
        b = corners[nxt[loop]]
        ab, ap = b - a, points - a
        length_sq = np.einsum("nk,nk->n", ab, ab)
        t = np.divide(np.einsum("nk,nk->n", ab, ap), length_sq, out=np.full(count, -1.0), where=length_sq > 0)
        foot = a + t[:, None] * ab
        reflect = foot - points
        distance = np.sqrt(np.einsum("nk,nk->n", reflect, reflect))
        outside = ab[:, 0] * reflect[:, 1] - ab[:, 1] * reflect[:, 0] > 0.0
        take = has & (t >= 0.0) & (t <= 1.0) & outside & (distance < best)
        best[take], best_loop[take], best_t[take] = distance[take], loop[take], t[take]
    partner = np.where(best_loop >= 0, topology.partner[np.maximum(best_loop, 0)], -1)
    found = partner >= 0
    other = np.where(found, topology.loop_polygon[np.maximum(partner, 0)], -1)
    a = corners[np.maximum(partner, 0)]
    b = corners[nxt[np.maximum(partner, 0)]]
    back = a - b                       # the shared edge walked the other way in the adjacent polygon
    foot = b + best_t[:, None] * back
    normal = np.stack([back[:, 1], -back[:, 0]], axis=1)
    scale = np.divide(best, np.linalg.norm(normal, axis=1), out=np.zeros(count), where=found)
    return found, foot + scale[:, None] * normal, other, best


def _look_up(texels: np.ndarray, polygons: np.ndarray, owner: np.ndarray, mask: np.ndarray, topology: UVTopology,
             corners: np.ndarray, width: int, height: int):
    """(found (N,) bool, destination (N, 2) texel coordinates) of each margin texel (flat index)
    walked from ``polygons``: Blender's lookup_pixel_polygon_neighborhood and its polygon steps."""
    points = np.stack([texels % width, texels // width], axis=1).astype(np.float64)
    found, dest, other, _ = _mirror(points, polygons, topology, corners)
    # Where the polygon has no edge to mirror across, its neighbours are tried; the nearest wins.
    missing = np.flatnonzero(~found)
    if len(missing):
        near = np.full(len(missing), np.inf)
        start, size = topology.polygon_start[polygons[missing]], topology.polygon_size[polygons[missing]]
        for corner in range(int(size.max())):
            has = corner < size
            partner = topology.partner[np.where(has, start + corner, 0)]
            usable = has & (partner >= 0)
            if not usable.any():
                continue
            rows = missing[usable]
            ok, d, o, dist = _mirror(points[rows], topology.loop_polygon[partner[usable]], topology, corners)
            take = ok & (dist < near[usable])
            chosen = rows[take]
            found[chosen], dest[chosen], other[chosen] = True, d[take], o[take]
            near[np.flatnonzero(usable)[take]] = dist[take]
    landed = np.zeros(len(texels), bool)
    for _ in range(POLYGON_STEPS):
        active = np.flatnonzero(found & ~landed)
        if not len(active):
            break
        nx = np.round(dest[active, 0]).astype(np.int64)
        ny = np.round(dest[active, 1]).astype(np.int64)
        inside = (nx >= 0) & (nx < width) & (ny >= 0) & (ny < height)
        at = np.full(len(active), -2, np.int64)
        at[inside] = np.where(mask[ny[inside], nx[inside]], owner[ny[inside], nx[inside]], -1)
        here = at == other[active]
        landed[active[here]] = True
        again = active[~here]
        if not len(again):
            break
        ok, d, o, _ = _mirror(np.stack([nx[~here], ny[~here]], axis=1).astype(np.float64), other[again], topology,
                              corners)
        found[again[~ok]] = False
        keep = again[ok]
        dest[keep], other[keep] = d[ok], o[ok]
    return landed, dest


def _bilinear(state: _ImageState, hit_index: np.ndarray, hit_values: np.ndarray, reader: np.ndarray,
              where: np.ndarray, width: int, height: int) -> np.ndarray:
    """Bilinear values at texel coordinates ``where`` (texel (i, j) at (i, j); outside the image
    counts as 0) for the margin texels ``reader`` (indices into the look-ups' ``hit``): the k-th
    takes ``hit_values`` at margin texels written before it (``hit_index``, per texel of the
    state's region: its index in ``hit``, < k) and the image before step 5 elsewhere."""
    x, y = where[:, 0], where[:, 1]
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    out = np.zeros((len(where), state.channels))
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)
        flat = yi[inside] * width + xi[inside]
        held, at = state.locate(flat)
        index = np.where(held, hit_index[at], -1)
        written = (index >= 0) & (index < reader[inside])
        tap = state.read(flat, (held, at))
        tap[written] = hit_values[index[written]]
        out[inside] += w[inside, None] * tap
    return out
