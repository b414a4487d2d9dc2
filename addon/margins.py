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
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .texels import extend_margin

MARGIN_TYPES = ("ADJACENT_FACES", "EXTEND")
#: Blender's walk directions (dx, dy) and their lengths (2 along an axis, 3 along a diagonal).
DIRECTIONS = ((-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1))
LENGTHS = (2, 3, 2, 3, 2, 3, 2, 3)
#: Look-ups followed from polygon to polygon before giving up (Blender's maxPolygonSteps).
POLYGON_STEPS = 3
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

    @property
    def loop_polygon(self) -> np.ndarray:
        return np.repeat(np.arange(len(self.polygon_start)), self.polygon_size)

    @property
    def next_loop(self) -> np.ndarray:
        """Each corner's successor in its polygon."""
        loops = np.arange(len(self.loop_edges))
        polygon = self.loop_polygon
        start, size = self.polygon_start[polygon], self.polygon_size[polygon]
        return start + (loops - start + 1) % size

    @property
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


class MarginPlan:
    """The margin of one texture set, worked out once from its coverage and applied to each of
    its images (:func:`plan`)."""

    def __init__(self, mask: np.ndarray, margin: int, margin_type: str, look_ups=None):
        self.mask = np.asarray(mask, dtype=bool)
        self.margin = int(margin)
        self.margin_type = margin_type
        self.look_ups = look_ups        # ADJACENT_FACES: (reached (H, W), hit texels, destinations)
        _, self.filled = self._finish(np.zeros(self.mask.shape + (1,)))

    def apply(self, image: np.ndarray) -> np.ndarray:
        """``image`` (H, W, C), valid where the mask is, with its margin filled (zero elsewhere)."""
        return self._finish(np.asarray(image, dtype=np.float64))[0].astype(np.result_type(image.dtype, np.float32))

    def _finish(self, image: np.ndarray):
        if self.margin_type == "EXTEND" or self.look_ups is None:
            out, grown = extend_margin(image, self.mask, self.margin)
            out[~grown] = 0.0
            return out, grown
        height, width = self.mask.shape
        reached, hit, where = self.look_ups
        before, _ = extend_margin(image, self.mask, 2)               # step 2 (zero beyond the two rings)
        values = _read_in_row_order(before.reshape(height * width, -1), hit, where, width, height)   # step 5
        # The last EXTEND fills the texels whose look-up failed; Blender counts the texels the walk did
        # not reach as filled there (with what the image holds: nothing), so they take part as zeros.
        filled = self.mask.ravel() | ~reached.ravel()
        filled[hit] = True
        values[~reached.ravel() & ~self.mask.ravel()] = 0.0
        out, grown = extend_margin(values.reshape(height, width, -1), filled.reshape(height, width), self.margin)
        grown &= reached | self.mask
        out[~grown] = 0.0
        return out, grown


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
    owner = np.where(mask, np.asarray(owner, dtype=np.int64).reshape(height, width), -1)
    source = _walk(owner, mask, margin)
    reached = source >= 0
    todo = np.flatnonzero(reached.ravel())
    found, dest = _look_up(todo, source.ravel()[todo], owner, topology, uv_origin, width, height)
    return MarginPlan(mask, margin, margin_type, (reached, todo[found], dest[found]))


def fill(image: np.ndarray, mask: np.ndarray, margin: int, margin_type: str, owner: np.ndarray | None = None,
         topology: UVTopology | None = None, uv_origin=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """``image`` (H, W, C) with ``margin`` texels of ``margin_type`` around the islands of
    ``mask`` (see :func:`plan`).  Returns (image, filled mask)."""
    margin_plan = plan(mask, margin, margin_type, owner, topology, uv_origin)
    return margin_plan.apply(image), margin_plan.filled


def _read_in_row_order(before: np.ndarray, hit: np.ndarray, where: np.ndarray, width: int, height: int):
    """The image after each margin texel ``hit`` (flat indices, ascending) has read its bilinear
    value at ``where``, one after another in row order as Blender writes them: a texel reads the
    new value of margin texels before it and the old value of those after it."""
    values = before.copy()
    order = np.zeros(height * width, np.int64) - 1
    order[hit] = np.arange(len(hit))
    for _ in range(READ_PASSES):
        new = _bilinear(values, before, order, where, width, height)
        if np.array_equal(new, values[hit]):
            break
        values[hit] = new
    return values


def _walk(owner: np.ndarray, mask: np.ndarray, margin: int) -> np.ndarray:
    """(H, W) the polygon whose island each empty texel's walk starts from (-1: not reached).

    Blender's Dijkstra exactly, ties included: the texels beside an island are seeded in row
    order (each with the first direction of DIRECTIONS that has an island texel behind it; note
    Blender's bound on that texel's row is the image's width), the list is used as a heap without
    being made one, and texels are popped and relaxed (strictly shorter only) in the order of the
    C++ standard library's heap operations (:class:`_BinaryHeap`), up to ``2 (margin + 1)``."""
    height, width = owner.shape
    free = (~mask).ravel()
    faces = owner.ravel()
    distance = np.full(height * width, np.iinfo(np.int64).max, np.int64)
    previous = np.full(height * width, -1, np.int64)     # the texel a walk came from
    ys, xs = np.mgrid[0:height, 0:width]
    seeded = np.zeros((height, width), bool)
    seed_length = np.zeros((height, width), np.int64)
    seed_from = np.full((height, width), -1, np.int64)
    for (dx, dy), length in zip(DIRECTIONS, LENGTHS, strict=True):
        nx, ny = xs - dx, ys - dy
        inside = (nx >= 0) & (nx < width) & (ny >= 0) & (ny < width) & (ny < height)
        behind = np.full((height, width), -1, np.int64)
        behind[inside] = owner[ny[inside], nx[inside]]
        new = ~mask & ~seeded & (behind >= 0)
        seed_length[new], seed_from[new] = length, (ny * width + nx)[new]
        seeded |= new
    seeds = np.flatnonzero(seeded.ravel())                 # row order
    distance[seeds], previous[seeds] = seed_length.ravel()[seeds], seed_from.ravel()[seeds]
    heap = _BinaryHeap([int(d) for d in distance[seeds]], seeds.tolist())
    limit = 2 * (margin + 1)
    steps = [(dx + dy * width, dx, dy, length) for (dx, dy), length in zip(DIRECTIONS, LENGTHS, strict=True)]
    dist_list, free_list = distance.tolist(), free.tolist()
    prev_list = previous.tolist()
    while heap:
        reach, texel = heap.pop()
        if reach >= limit:
            continue
        x, y = texel % width, texel // width
        for offset, dx, dy, length in steps:
            tx, ty = x + dx, y + dy
            if 0 <= tx < width and 0 <= ty < height:
                target = texel + offset
                if free_list[target] and dist_list[target] > reach + length:
                    dist_list[target] = reach + length
                    prev_list[target] = texel
                    heap.push(reach + length, target)
    previous = np.asarray(prev_list, np.int64)
    # Follow each reached texel's walk back to the island texel it starts from.
    source = np.full(height * width, -1, np.int64)
    reached = np.flatnonzero(previous >= 0)
    at = previous[reached]
    while True:
        pending = free[at]
        if not pending.any():
            break
        at = np.where(pending, previous[at], at)
    source[reached] = faces[at]
    return source.reshape(height, width)


class _BinaryHeap:
    """The C++ standard library's (libstdc++) ``push_heap`` / ``pop_heap`` on a vector, with
    Blender's comparator (the larger distance is "less": the top is the smallest distance), so
    that equal distances come out in Blender's order.  The vector need not start as a heap."""

    def __init__(self, keys: list, items: list):
        self.keys, self.items = keys, items

    def __bool__(self) -> bool:
        return bool(self.keys)

    def _sift_up(self, hole: int, top: int, key, item) -> None:
        keys, items = self.keys, self.items
        parent = (hole - 1) // 2
        while hole > top and keys[parent] > key:
            keys[hole], items[hole] = keys[parent], items[parent]
            hole = parent
            parent = (hole - 1) // 2
        keys[hole], items[hole] = key, item

    def push(self, key, item) -> None:
        self.keys.append(key)
        self.items.append(item)
        self._sift_up(len(self.keys) - 1, 0, key, item)

    def pop(self):
        keys, items = self.keys, self.items
        last = len(keys) - 1
        if last > 0:
            key, item = keys[last], items[last]
            keys[last], items[last] = keys[0], items[0]
            # __adjust_heap(first, 0, last, value)
            hole, child, length = 0, 0, last
            while child < (length - 1) // 2:
                child = 2 * (child + 1)
                if keys[child] > keys[child - 1]:
                    child -= 1
                keys[hole], items[hole] = keys[child], items[child]
                hole = child
            if length % 2 == 0 and child == (length - 2) // 2:
                child = 2 * (child + 1)
                keys[hole], items[hole] = keys[child - 1], items[child - 1]
                hole = child - 1
            self._sift_up(hole, 0, key, item)
        return keys.pop(), items.pop()


def _texel_points(topology: UVTopology, loops: np.ndarray, uv_origin, width: int, height: int) -> np.ndarray:
    """UVs of corners in texel coordinates (texel (i, j) at (i, j)), as Blender's look-up places them."""
    uv = topology.loop_uvs[loops] - np.asarray(uv_origin, dtype=np.float64)
    return np.stack([uv[..., 0] * width - UV_SHIFT, uv[..., 1] * height - UV_SHIFT], axis=-1)


def _mirror(points: np.ndarray, polygons: np.ndarray, topology: UVTopology, uv_origin, width, height):
    """Blender's ``lookup_pixel`` for many texels at once: (found, destination (N, 2), polygon
    across, distance to the edge)."""
    count = len(points)
    best = np.full(count, np.inf)
    best_loop = np.full(count, -1, np.int64)
    best_t = np.zeros(count)
    size = topology.polygon_size[polygons]
    nxt = topology.next_loop
    for corner in range(int(size.max()) if count else 0):
        has = corner < size
        loop = np.where(has, topology.polygon_start[polygons] + corner, 0)
        a = _texel_points(topology, loop, uv_origin, width, height)
        b = _texel_points(topology, nxt[loop], uv_origin, width, height)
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
    a = _texel_points(topology, np.maximum(partner, 0), uv_origin, width, height)
    b = _texel_points(topology, nxt[np.maximum(partner, 0)], uv_origin, width, height)
    back = a - b                       # the shared edge walked the other way in the adjacent polygon
    foot = b + best_t[:, None] * back
    normal = np.stack([back[:, 1], -back[:, 0]], axis=1)
    scale = np.divide(best, np.linalg.norm(normal, axis=1), out=np.zeros(count), where=found)
    return found, foot + scale[:, None] * normal, other, best


def _look_up(texels: np.ndarray, polygons: np.ndarray, owner: np.ndarray, topology: UVTopology, uv_origin,
             width: int, height: int):
    """(found (N,) bool, destination (N, 2) texel coordinates) of each margin texel (flat index)
    walked from ``polygons``: Blender's lookup_pixel_polygon_neighborhood and its polygon steps."""
    points = np.stack([texels % width, texels // width], axis=1).astype(np.float64)
    found, dest, other, _ = _mirror(points, polygons, topology, uv_origin, width, height)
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
            ok, d, o, dist = _mirror(points[rows], topology.loop_polygon[partner[usable]], topology, uv_origin,
                                     width, height)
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
        at[inside] = owner[ny[inside], nx[inside]]
        here = at == other[active]
        landed[active[here]] = True
        again = active[~here]
        if not len(again):
            break
        ok, d, o, _ = _mirror(np.stack([nx[~here], ny[~here]], axis=1).astype(np.float64), other[again], topology,
                              uv_origin, width, height)
        found[again[~ok]] = False
        keep = again[ok]
        dest[keep], other[keep] = d[ok], o[ok]
    return landed, dest


def _bilinear(values: np.ndarray, before: np.ndarray, order: np.ndarray, where: np.ndarray, width: int,
              height: int) -> np.ndarray:
    """Bilinear values at texel coordinates ``where`` (texel (i, j) at (i, j); outside the image
    counts as 0), the k-th reader taking ``values`` at margin texels written before it (``order``
    < k) and ``before`` elsewhere."""
    x, y = where[:, 0], where[:, 1]
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    reader = np.arange(len(where))
    out = np.zeros((len(where), values.shape[1]))
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)
        flat = yi[inside] * width + xi[inside]
        written = (order[flat] >= 0) & (order[flat] < reader[inside])
        tap = np.where(written[:, None], values[flat], before[flat])
        out[inside] += w[inside, None] * tap
    return out
