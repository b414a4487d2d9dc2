"""Blender's Adjacent Faces bake margin stated texel by texel in plain Python, apart from
``addon/margins.py`` (its vectorised plan, the native walk, its sparse reads): the reference that
tests/test_margin_layouts.py holds it to, bit for bit.

The rule (``render/intern/texture_margin.cc``, as ``addon/margins.py``'s docstring gives it):
two rings of EXTEND around the baked texels; a Dijkstra walk from the islands over the empty
texels with Blender's seeds and the C++ standard library's heap (libstdc++'s ``push_heap`` /
``pop_heap``, Blender's comparator), up to ``2 (margin + 1)``; each reached texel mirrored across
the nearest edge of the polygon its walk starts from into the polygon over that mesh edge (its
neighbours tried where it has none), three polygon steps at most; the landed texels read the
image bilinearly one after another in row order, each seeing the values written before it; a
last EXTEND of ``margin`` rings over what is filled, counting texels the walk did not reach as
filled zeros.  Only ``texels.extend_margin`` (checked against Cycles' EXTEND margin on its own)
is shared with the add-on.
"""
from __future__ import annotations

import heapq
import math

import numpy as np

from addon.texels import extend_margin

STEPS = ((-1, 0, 2), (-1, -1, 3), (0, -1, 2), (1, -1, 3), (1, 0, 2), (1, 1, 3), (0, 1, 2), (-1, 1, 3))


class LibstdcxxHeap:
    """A list used as libstdc++ uses a vector with ``push_heap`` / ``pop_heap``: ``comp(a, b)`` is
    Blender's (``a`` is "less" when its distance is larger), entries (distance, texel)."""

    def __init__(self, entries: list):
        self.entries = list(entries)

    def __bool__(self) -> bool:
        return bool(self.entries)

    @staticmethod
    def _less(a, b) -> bool:
        return a[0] > b[0]

    def _push_up(self, hole: int, top: int, value) -> None:          # std::__push_heap
        heap = self.entries
        while hole > top and self._less(heap[(hole - 1) // 2], value):
            heap[hole] = heap[(hole - 1) // 2]
            hole = (hole - 1) // 2
        heap[hole] = value

    def push(self, key, item) -> None:
        self.entries.append((key, item))
        self._push_up(len(self.entries) - 1, 0, (key, item))

    def pop(self):
        heap = self.entries
        if len(heap) > 1:                                              # std::pop_heap
            value, heap[-1] = heap[-1], heap[0]
            length, hole, child = len(heap) - 1, 0, 0                  # std::__adjust_heap
            while child < (length - 1) // 2:
                child = 2 * (child + 1)
                if self._less(heap[child], heap[child - 1]):
                    child -= 1
                heap[hole] = heap[child]
                hole = child
            if length % 2 == 0 and child == (length - 2) // 2:
                child = 2 * (child + 1)
                heap[hole] = heap[child - 1]
                hole = child - 1
            self._push_up(hole, 0, value)
        return heap.pop()


class PlainHeap:
    """A plain priority queue (Python's heapq, first pushed first among equal distances) in place of
    libstdc++'s heap order: the walk the tests show to differ from Blender's on ties."""

    def __init__(self, entries: list):
        self.entries = [(key, n, item) for n, (key, item) in enumerate(entries)]
        heapq.heapify(self.entries)
        self.count = len(self.entries)

    def __bool__(self) -> bool:
        return bool(self.entries)

    def push(self, key, item) -> None:
        self.count += 1
        heapq.heappush(self.entries, (key, self.count, item))

    def pop(self):
        key, _, item = heapq.heappop(self.entries)
        return key, item


def walk(mask, owner, margin: int, heap=LibstdcxxHeap) -> dict:
    """{(x, y): polygon its walk starts from} for the empty texels the walk reaches; ``heap``
    makes the queue from the seeds' (distance, texel) list (push, pop, truth)."""
    height, width = mask.shape
    distance, came_from, seeds = {}, {}, []
    for y in range(height):
        for x in range(width):
            if mask[y, x]:
                continue
            for dx, dy, length in STEPS:
                nx, ny = x - dx, y - dy
                if 0 <= nx < width and 0 <= ny < min(width, height) and mask[ny, nx] and owner[ny, nx] >= 0:
                    distance[x, y], came_from[x, y] = length, (nx, ny)
                    seeds.append((length, (x, y)))
                    break
    queue = heap(seeds)
    while queue:
        reach, (x, y) = queue.pop()
        if reach >= 2 * (margin + 1):
            continue
        for dx, dy, length in STEPS:
            tx, ty = x + dx, y + dy
            if 0 <= tx < width and 0 <= ty < height and not mask[ty, tx] \
                    and distance.get((tx, ty), math.inf) > reach + length:
                distance[tx, ty], came_from[tx, ty] = reach + length, (x, y)
                queue.push(reach + length, (tx, ty))
    sources = {}
    for texel in came_from:
        at = came_from[texel]
        while not mask[at[1], at[0]]:
            at = came_from[at]
        sources[texel] = int(owner[at[1], at[0]])
    return sources


class Mesh:
    """Corners of polygons, their UVs in texel coordinates and their partners over mesh edges."""

    def __init__(self, topology, uv_origin, width: int, height: int):
        self.start = [int(v) for v in topology.polygon_start]
        self.size = [int(v) for v in topology.polygon_size]
        self.polygon_of = [p for p, n in enumerate(self.size) for _ in range(n)]
        shift = 0.5 + 0.001                    # Blender's half texel and its 0.001 against aligned edges
        self.point = [((float(u) - uv_origin[0]) * width - shift, (float(v) - uv_origin[1]) * height - shift)
                      for u, v in np.asarray(topology.loop_uvs, dtype=np.float64)]
        users: dict = {}
        for loop, edge in enumerate(topology.loop_edges):
            users.setdefault(int(edge), []).append(loop)
        self.partner = [-1] * len(self.point)
        for loops in users.values():
            if len(loops) >= 2:                # Blender pairs an edge's first two corners
                self.partner[loops[0]], self.partner[loops[1]] = loops[1], loops[0]

    def next(self, loop: int) -> int:
        polygon = self.polygon_of[loop]
        return self.start[polygon] + (loop - self.start[polygon] + 1) % self.size[polygon]

    def mirror(self, px: float, py: float, polygon: int):
        """Blender's lookup_pixel: (destination, polygon across, distance) or None."""
        best, best_loop, best_t = math.inf, -1, 0.0
        for loop in range(self.start[polygon], self.start[polygon] + self.size[polygon]):
            (ax, ay), (bx, by) = self.point[loop], self.point[self.next(loop)]
            abx, aby = bx - ax, by - ay
            length_sq = abx * abx + aby * aby
            t = (abx * (px - ax) + aby * (py - ay)) / length_sq if length_sq > 0 else -1.0
            rx, ry = ax + t * abx - px, ay + t * aby - py
            distance = math.sqrt(rx * rx + ry * ry)
            if 0.0 <= t <= 1.0 and abx * ry - aby * rx > 0.0 and distance < best:
                best, best_loop, best_t = distance, loop, t
        if best_loop < 0 or self.partner[best_loop] < 0:
            return None
        partner = self.partner[best_loop]
        (ax, ay), (bx, by) = self.point[partner], self.point[self.next(partner)]
        backx, backy = ax - bx, ay - by        # the shared edge walked the other way
        scale = best / math.sqrt(backy * backy + backx * backx)
        return (bx + best_t * backx + scale * backy, by + best_t * backy + scale * -backx), \
            self.polygon_of[partner], best

    def look_up(self, x: int, y: int, polygon: int, mask, owner):
        """Where texel (x, y), walked from ``polygon``, reads (texel coordinates), or None."""
        found = self.mirror(float(x), float(y), polygon)
        if found is None:                      # the neighbours of the polygon; the nearest wins
            for loop in range(self.start[polygon], self.start[polygon] + self.size[polygon]):
                if self.partner[loop] >= 0:
                    other = self.mirror(float(x), float(y), self.polygon_of[self.partner[loop]])
                    if other is not None and (found is None or other[2] < found[2]):
                        found = other
        if found is None:
            return None
        (dx, dy), other, _ = found
        height, width = mask.shape
        for _ in range(3):
            nx, ny = round(dx), round(dy)
            if 0 <= nx < width and 0 <= ny < height and mask[ny, nx] and owner[ny, nx] == other:
                return dx, dy
            again = self.mirror(float(nx), float(ny), other)
            if again is None:
                return None
            (dx, dy), other, _ = again
        return None


def bilinear(image, x: float, y: float) -> np.ndarray:
    """``image`` (H, W, C) float64 at texel coordinates (x, y); outside the image reads 0."""
    height, width = image.shape[:2]
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0
    out = np.zeros(image.shape[2])
    for dx, dy, weight in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy),
                           (1, 1, fx * fy)):
        if 0 <= x0 + dx < width and 0 <= y0 + dy < height:
            out += weight * image[y0 + dy, x0 + dx]
    return out


def adjacent_faces(image, mask, margin: int, owner, topology, uv_origin=(0.0, 0.0), heap=LibstdcxxHeap):
    """(image (H, W, C) float32 with Blender's Adjacent Faces margin, filled mask)."""
    mask = np.asarray(mask, bool)
    owner = np.where(mask, owner, -1)
    height, width = mask.shape
    values, _ = extend_margin(np.asarray(image, dtype=np.float64), mask, 2)
    values = values.astype(np.float64)
    sources = walk(mask, owner, margin, heap)
    mesh = Mesh(topology, uv_origin, width, height)
    filled = mask.copy()
    for y in range(height):                    # row order, each reading what is written before it
        for x in range(width):
            if (x, y) in sources:
                where = mesh.look_up(x, y, sources[x, y], mask, owner)
                if where is not None:
                    values[y, x] = bilinear(values, *where)
                    filled[y, x] = True
    reached = np.zeros_like(mask)
    for x, y in sources:
        reached[y, x] = True
    values[~reached & ~mask] = 0.0
    out, grown = extend_margin(values, filled | ~reached, margin)
    grown &= reached | mask
    out[~grown] = 0.0
    return out.astype(np.float32), grown
