"""Alpha cutouts made exact geometry: the opaque part of each triangle of an alpha-textured surface
(foliage cards, fences), so that the visibility core sees its outline as edges and stays analytic
and noise-free (pure numpy, no ``bpy``).

1. :func:`opaque_region`: the alpha = 0.5 iso-contour of an alpha image (values at texel centres,
   bilinear between them, as Cycles' Linear interpolation reads them), traced by marching squares
   at the image's resolution (the saddle cells decided by their centre's mean), then simplified
   by Douglas-Peucker within :data:`TOLERANCE` texels.  Loops are oriented with the opaque side on
   their left (outer boundaries counter-clockwise, holes clockwise), in UV coordinates.
2. :func:`cut_triangles`: each triangle (its UVs and its corners in space) clipped to that region
   (Cyrus-Beck per contour edge, the pieces joined along the triangle's edges), the pieces
   triangulated (holes bridged, ears clipped), and mapped back through the triangle's barycentric
   coordinates.  Points on a triangle's edge are computed from that edge alone (its end points in
   a fixed order), so two triangles that share an edge cut it at bit-identical points and the
   pieces weld there.

Why 0.5: across the contour Cycles' transmittance ramps over about a texel (bilinear alpha); a
sharp cut at its middle lets through what the ramp lets through, to first order.  Cycles also
counts every surface a shadow ray passes through toward Light Paths > Transparent bounces (8 by
default) and blocks it after that; the cut geometry has no such limit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: How far (texels) the simplified contour may stray from the traced one.
TOLERANCE = 0.25
THRESHOLD = 0.5
#: Loops of less area than this (texels^2) are dropped.
MIN_LOOP_AREA = 1e-3


@dataclass(frozen=True)
class OpaqueRegion:
    """The opaque part of the UV square: loops (k, 2) of UV coordinates, opaque on their left."""

    loops: tuple
    width: int
    height: int
    traced_points: int = 0      # contour points before simplification

    @property
    def points(self) -> int:
        return sum(len(loop) for loop in self.loops)

    def contains(self, uv) -> np.ndarray:
        """(P,) bool: whether UV points lie in the region (even-odd over the loops)."""
        uv = np.atleast_2d(np.asarray(uv, dtype=np.float64))
        inside = np.zeros(len(uv), bool)
        for loop in self.loops:
            inside ^= _crossings_odd(loop, uv)
        return inside


def _crossings_odd(loop: np.ndarray, points: np.ndarray) -> np.ndarray:
    a = loop
    b = np.roll(loop, -1, axis=0)
    px, py = points[:, 0:1], points[:, 1:2]
    straddle = (a[None, :, 1] > py) != (b[None, :, 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (b[None, :, 1] - a[None, :, 1])
    return (np.count_nonzero(straddle & (px < x), axis=1) % 2) == 1


# --------------------------------------------------------------------------- marching squares

# Per case (bit k set: corner k inside; corners 0 (0,0), 1 (1,0), 2 (1,1), 3 (0,1)) the oriented
# segments (from edge, to edge), edges 0 bottom, 1 right, 2 top, 3 left; opaque on the left.
# Saddles 5 and 10 have two entries: centre outside, centre inside.
_SEGMENTS = {1: ((0, 3),), 2: ((1, 0),), 3: ((1, 3),), 4: ((2, 1),), 6: ((2, 0),), 7: ((2, 3),),
             8: ((3, 2),), 9: ((0, 2),), 11: ((1, 2),), 12: ((3, 1),), 13: ((0, 1),), 14: ((3, 0),)}
_SADDLES = {5: (((0, 3), (2, 1)), ((0, 1), (2, 3))), 10: (((1, 0), (3, 2)), ((3, 0), (1, 2)))}


def opaque_region(alpha, threshold: float = THRESHOLD, tolerance: float = TOLERANCE) -> OpaqueRegion:
    """The region where the bilinear interpolation of ``alpha`` (H, W), row 0 at the bottom,
    value (i, j) at the texel centre ((i + 0.5) / W, (j + 0.5) / H), is at least ``threshold``.
    The image is extended by its edge texels to the UV square's border and is transparent beyond."""
    values = np.asarray(alpha, dtype=np.float64)
    if values.ndim != 2 or min(values.shape) < 1:
        raise ValueError(f"alpha must be a 2-D array, got shape {values.shape}")
    height, width = values.shape
    # Two rings: the edge texels again (up to the border), then transparent.
    padded = np.pad(np.pad(values, 1, mode="edge"), 1, mode="constant", constant_values=-1.0)
    points, loops = _trace(padded, threshold)
    out = []
    for loop in loops:
        texel = points[loop] - 1.5            # padded grid index -> texel units (centre at i + 0.5)
        simple = simplify_loop(texel, tolerance)
        if len(simple) >= 3 and abs(_signed_area(simple)) >= MIN_LOOP_AREA:
            out.append(simple / (width, height))
    return OpaqueRegion(tuple(out), width, height, traced_points=sum(len(loop) for loop in loops))


def _trace(grid: np.ndarray, threshold: float):
    """(crossing points (P, 2) in grid coordinates, loops as index arrays into them)."""
    ny, nx = grid.shape
    inside = grid >= threshold
    # Crossing points on horizontal edges (i, j)-(i+1, j) and vertical edges (i, j)-(i, j+1).
    horizontal = np.full((ny, nx - 1), -1, np.int64)
    vertical = np.full((ny - 1, nx), -1, np.int64)
    hj, hi = np.nonzero(inside[:, :-1] != inside[:, 1:])
    vj, vi = np.nonzero(inside[:-1, :] != inside[1:, :])
    t_h = np.clip((threshold - grid[hj, hi]) / (grid[hj, hi + 1] - grid[hj, hi]), 1e-9, 1 - 1e-9)
    t_v = np.clip((threshold - grid[vj, vi]) / (grid[vj + 1, vi] - grid[vj, vi]), 1e-9, 1 - 1e-9)
    points = np.concatenate([np.stack([hi + t_h, hj], 1), np.stack([vi, vj + t_v], 1)]).astype(np.float64)
    horizontal[hj, hi] = np.arange(len(hj))
    vertical[vj, vi] = len(hj) + np.arange(len(vj))
    case = (inside[:-1, :-1].astype(np.int64) | inside[:-1, 1:] << 1 | inside[1:, 1:] << 2 | inside[1:, :-1] << 3)
    following = np.full(len(points), -1, np.int64)
    centre = grid[:-1, :-1] + grid[:-1, 1:] + grid[1:, 1:] + grid[1:, :-1] >= 4 * threshold
    for code in range(1, 15):
        cj, ci = np.nonzero(case == code)
        if not len(cj):
            continue
        edge_ids = (horizontal[cj, ci], vertical[cj, ci + 1], horizontal[cj + 1, ci], vertical[cj, ci])
        if code in _SADDLES:
            for which, segments in enumerate(_SADDLES[code]):
                pick = centre[cj, ci] == bool(which)
                for a, b in segments:
                    following[edge_ids[a][pick]] = edge_ids[b][pick]
        else:
            for a, b in _SEGMENTS[code]:
                following[edge_ids[a]] = edge_ids[b]
    loops, seen = [], np.zeros(len(points), bool)
    for start in range(len(points)):
        if seen[start]:
            continue
        loop, at = [], start
        while not seen[at]:
            seen[at] = True
            loop.append(at)
            at = following[at]
        loops.append(np.asarray(loop, np.int64))
    return points, loops


def _signed_area(loop: np.ndarray) -> float:
    x, y = loop[:, 0], loop[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def simplify_loop(loop, tolerance: float) -> np.ndarray:
    """A closed polyline simplified by Douglas-Peucker within ``tolerance`` (split at its first
    point and the point farthest from it)."""
    loop = np.asarray(loop, dtype=np.float64)
    if len(loop) <= 4 or tolerance <= 0:
        return loop
    far = int(np.argmax(np.linalg.norm(loop - loop[0], axis=1)))
    first = _douglas_peucker(loop[:far + 1], tolerance)
    second = _douglas_peucker(np.vstack([loop[far:], loop[:1]]), tolerance)
    return np.vstack([first[:-1], second[:-1]])


def _douglas_peucker(line: np.ndarray, tolerance: float) -> np.ndarray:
    keep = np.zeros(len(line), bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(line) - 1)]
    while stack:
        a, b = stack.pop()
        if b <= a + 1:
            continue
        chord = line[b] - line[a]
        length = np.hypot(*chord)
        rest = line[a + 1:b] - line[a]
        if length > 0:
            distance = np.abs(chord[0] * rest[:, 1] - chord[1] * rest[:, 0]) / length
        else:
            distance = np.hypot(rest[:, 0], rest[:, 1])
        k = int(np.argmax(distance))
        if distance[k] > tolerance:
            keep[a + 1 + k] = True
            stack.extend(((a, a + 1 + k), (a + 1 + k, b)))
    return line[keep]


# --------------------------------------------------------------------------- cutting triangles

@dataclass(frozen=True)
class Cut:
    """Triangles cut to an opaque region: world-space ``vertices`` (N, 3) and ``triangles``
    (M, 3); ``source`` (M,) the input triangle each came from."""

    vertices: np.ndarray
    triangles: np.ndarray
    source: np.ndarray


def cut_triangles(uvs, corners, region: OpaqueRegion) -> Cut:
    """The parts of triangles (UVs (T, 3, 2), corners (T, 3, 3)) that lie in ``region``, as
    triangles with the input triangles' winding."""
    uvs = np.asarray(uvs, dtype=np.float64)
    corners = np.asarray(corners, dtype=np.float64)
    scale = np.array([region.width, region.height], np.float64)
    loops = [loop * scale for loop in region.loops]          # texel units: the tolerances' unit
    boxes = [(loop.min(axis=0), loop.max(axis=0)) for loop in loops]
    vertices, triangles, source = [], [], []
    offset = 0
    clipped = {}   # triangles with the same UVs (cards sharing a texture) are clipped once
    for t in range(len(uvs)):
        q = uvs[t] * scale
        key = q.tobytes()
        if key not in clipped:
            lo, hi = q.min(axis=0), q.max(axis=0)
            near = [loop for loop, (a, b) in zip(loops, boxes) if np.all(a <= hi) and np.all(b >= lo)]
            clipped[key] = _clip_triangle(q, near)
        for points, on_edge, triangle in clipped[key]:
            world = _to_world(q, corners[t], points, on_edge)
            vertices.append(world)
            triangles.append(triangle + offset)
            source.append(np.full(len(triangle), t, np.int64))
            offset += len(world)
    if not vertices:
        return Cut(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64))
    return Cut(np.concatenate(vertices), np.concatenate(triangles).astype(np.int64), np.concatenate(source))


def _edge_function(a, b, p):
    """cross(b - a, p - a) with a, b in a fixed (lexicographic) order, times the orientation: the
    same numbers for both triangles of a shared edge (up to sign)."""
    swap = (a[0] > b[0]) or (a[0] == b[0] and a[1] > b[1])
    lo, hi = (b, a) if swap else (a, b)
    value = (hi[0] - lo[0]) * (p[..., 1] - lo[1]) - (hi[1] - lo[1]) * (p[..., 0] - lo[0])
    return -value if swap else value


def _clip_triangle(q: np.ndarray, loops):
    """Pieces of the region inside UV triangle q (texel units) as [(points (n, 2), edge of each
    point (n,) (-1 inside, k on edge k, 3 + k at corner k), triangles (m, 3) into points)]."""
    ccw = _edge_function(q[0], q[1], q[2]) > 0
    order = [0, 1, 2] if ccw else [0, 2, 1]
    tri = q[order]
    edges = [(tri[k], tri[(k + 1) % 3]) for k in range(3)]
    rings, events = [], []      # closed rings inside; open runs (points, edges, entry s, exit s)
    for loop in loops:
        rings_of, runs = _runs_inside(loop, edges)
        rings.extend(rings_of)
        events.extend(runs)
    outers, holes = [], []
    for ring in rings:
        (outers if _signed_area(ring[0]) > 0 else holes).append(ring)
    outers.extend(_stitch(events, tri))
    if not events and not outers and loops and _point_in_loops(loops, tri[0]):
        outers.append((tri.copy(), np.array([3, 4, 5])))
    pieces = []
    for outer in outers:
        mine = [h for h in holes if _inside_polygon(outer[0], h[0][0])]
        points, labels, triangles = _triangulate(outer, mine)
        if not ccw:
            triangles = triangles[:, ::-1]
            labels = np.where(labels >= 3, 3 + np.array(order)[np.clip(labels - 3, 0, 2)],
                              np.where(labels >= 0, _unflip_edge(labels), labels))
        pieces.append((points, labels, triangles))
    return pieces


def _unflip_edge(labels):
    """Edge k of the reordered triangle (0, 2, 1) is which edge of the input triangle."""
    # reordered edges: 0 = (0 -> 2), 1 = (2 -> 1), 2 = (1 -> 0); input edges: 0 = (0, 1), 1 = (1, 2), 2 = (2, 0)
    return np.array([2, 1, 0])[np.clip(labels, 0, 2)]


def _point_in_loops(loops, point) -> bool:
    inside = False
    for loop in loops:
        inside ^= bool(_crossings_odd(loop, point[None, :])[0])
    return inside


def _inside_polygon(polygon: np.ndarray, point) -> bool:
    return bool(_crossings_odd(polygon, np.asarray(point, np.float64)[None, :])[0])


def _runs_inside(loop: np.ndarray, edges):
    """A loop's parts inside the triangle: closed rings (wholly inside) and runs from an entry on
    the triangle's boundary to an exit, each run (points, labels, entry perimeter s, exit s)."""
    n = len(loop)
    f = np.stack([_edge_function(a, b, loop) for a, b in edges], axis=1)       # (n, 3)
    inside = np.all(f > 0, axis=1)
    if inside.all():
        return [(loop.copy(), np.full(n, -1))], []
    pieces = []
    # Per loop edge i -> i + 1: the interval of t inside, its entry and exit edges.
    for i in range(n):
        j = (i + 1) % n
        lo, hi, k_lo, k_hi = 0.0, 1.0, -1, -1
        empty = False
        for k, (a, b) in enumerate(edges):
            fp, fq = f[i, k], f[j, k]
            if fp > 0 and fq > 0:
                continue
            if fp <= 0 and fq <= 0:
                empty = True
                break
            t = _crossing(loop[i], loop[j], a, b)
            if fp <= 0:
                if t >= lo:
                    lo, k_lo = t, k
            elif t <= hi:
                hi, k_hi = t, k
        if empty or lo > hi:
            continue
        pieces.append((i, lo, hi, k_lo, k_hi))
    # Join consecutive pieces (a run continues through inside vertices).
    runs, current = [], None
    start = next((p for p in range(len(pieces)) if pieces[p][3] >= 0), None)
    if start is None:
        return [], []
    ordered = pieces[start:] + pieces[:start]
    for i, lo, hi, k_lo, k_hi in ordered:
        if k_lo >= 0:
            entry = _point_on_edge(loop[i], loop[(i + 1) % n], edges[k_lo], lo)
            current = ([entry], [k_lo], _perimeter(edges, k_lo, entry))
        if current is None:
            continue
        if k_hi >= 0:
            exit_point = _point_on_edge(loop[i], loop[(i + 1) % n], edges[k_hi], hi)
            current[0].append(exit_point)
            current[1].append(k_hi)
            runs.append((np.asarray(current[0]), np.asarray(current[1]), current[2],
                         _perimeter(edges, k_hi, exit_point)))
            current = None
        else:
            current[0].append(loop[(i + 1) % n])
            current[1].append(-1)
    return [], runs


def _crossing(p, q, a, b) -> float:
    """t along p -> q where it meets the line of edge (a, b) (the edge in its fixed order)."""
    fp = _edge_function(a, b, p)
    fq = _edge_function(a, b, q)
    return float(fp / (fp - fq))


def _point_on_edge(p, q, edge, t):
    """The crossing point: on the loop edge at t, then put onto the triangle edge's own line by
    its parameter along the edge (so both triangles of a shared edge get the same point)."""
    a, b = edge
    x = p + t * (q - p)
    swap = (a[0] > b[0]) or (a[0] == b[0] and a[1] > b[1])
    lo, hi = (b, a) if swap else (a, b)
    d = hi - lo
    s = float(np.dot(x - lo, d) / np.dot(d, d))
    s = min(max(s, 0.0), 1.0)
    return lo + s * d


def _perimeter(edges, k: int, point) -> float:
    a, b = edges[k]
    d = b - a
    return k + min(max(float(np.dot(point - a, d) / np.dot(d, d)), 0.0), 1.0 - 1e-12)


def _stitch(runs, tri):
    """Closed boundaries of (region inside the triangle) from runs joined along its edges
    counter-clockwise: after each run's exit, the next entry along the perimeter."""
    if not runs:
        return []
    entries = sorted(range(len(runs)), key=lambda r: runs[r][2])
    entry_s = np.array([runs[r][2] for r in entries])
    used = [False] * len(runs)
    out = []
    for first in range(len(runs)):
        if used[first]:
            continue
        points, labels, r = [], [], first
        while not used[r]:
            used[r] = True
            run_points, run_labels, _, exit_s = runs[r]
            points.extend(run_points)
            labels.extend(run_labels)
            # The next entry counter-clockwise after exit_s (wrapping).
            k = int(np.searchsorted(entry_s, exit_s, side="left")) % len(entries)
            nxt = entries[k]
            corner_from = int(np.floor(exit_s)) + 1
            corner_to = int(np.floor(runs[nxt][2])) + (3 if runs[nxt][2] < exit_s else 0)
            for c in range(corner_from, corner_to + 1):
                points.append(tri[c % 3])
                labels.append(3 + c % 3)
            r = nxt
        out.append(_without_repeats(np.asarray(points), np.asarray(labels)))
    return out


def _without_repeats(points: np.ndarray, labels: np.ndarray):
    """A ring without consecutive repeated points (a run that touches the edge and goes on)."""
    keep = np.any(points != np.roll(points, 1, axis=0), axis=1)
    if not keep.any():
        keep[0] = True
    return points[keep], labels[keep]


def _to_world(q: np.ndarray, corners: np.ndarray, points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Points in the UV triangle q -> space: triangle corners exactly, points on an edge from the
    edge's end points in a fixed order, the rest by barycentric coordinates."""
    out = np.empty((len(points), 3))
    e1, e2 = q[1] - q[0], q[2] - q[0]
    det = e1[0] * e2[1] - e1[1] * e2[0]
    for i, (p, label) in enumerate(zip(points, labels)):
        if label >= 3:
            out[i] = corners[label - 3]
            continue
        if label >= 0:
            a, b = label, (label + 1) % 3
            swap = (q[a][0] > q[b][0]) or (q[a][0] == q[b][0] and q[a][1] > q[b][1])
            lo, hi = (b, a) if swap else (a, b)
            d = q[hi] - q[lo]
            s = float(np.dot(p - q[lo], d) / np.dot(d, d))
            out[i] = corners[lo] + s * (corners[hi] - corners[lo])
            continue
        r = p - q[0]
        b1 = (r[0] * e2[1] - r[1] * e2[0]) / det
        b2 = (e1[0] * r[1] - e1[1] * r[0]) / det
        out[i] = corners[0] + b1 * (corners[1] - corners[0]) + b2 * (corners[2] - corners[0])
    return out


# --------------------------------------------------------------------------- triangulation

def _triangulate(outer, holes):
    """Ear clipping of a counter-clockwise polygon with clockwise holes bridged into it: (points,
    labels, triangles (m, 3) into points)."""
    points = [np.asarray(outer[0], np.float64)]
    labels = [np.asarray(outer[1])]
    ring = list(range(len(outer[0])))
    count = len(outer[0])
    for hole_points, hole_labels in sorted(holes, key=lambda h: -h[0][:, 0].max()):
        hole_points = np.asarray(hole_points, np.float64)
        all_points = np.concatenate(points)
        m = int(np.argmax(hole_points[:, 0]))
        bridge = _bridge_vertex(all_points, ring, hole_points[m])
        hole_ring = [count + (m + k) % len(hole_points) for k in range(len(hole_points))]
        at = ring.index(bridge)
        ring = ring[:at + 1] + hole_ring + [hole_ring[0], bridge] + ring[at + 1:]
        points.append(hole_points)
        labels.append(np.asarray(hole_labels))
        count += len(hole_points)
    all_points = np.concatenate(points)
    return all_points, np.concatenate(labels), _ear_clip(all_points, ring)


def _bridge_vertex(points: np.ndarray, ring, m) -> int:
    """A vertex of the ring visible from m (Eberly): where the ray from m to +x first meets the
    ring, the edge's end point to its right, or a reflex vertex in the triangle between."""
    best_x, best_edge = np.inf, None
    n = len(ring)
    for i in range(n):
        a, b = points[ring[i]], points[ring[(i + 1) % n]]
        if (a[1] > m[1]) == (b[1] > m[1]):
            continue
        x = a[0] + (m[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
        if m[0] <= x < best_x:
            best_x, best_edge = x, i
    if best_edge is None:
        return ring[int(np.argmin(np.linalg.norm(points[ring] - m, axis=1)))]
    a, b = ring[best_edge], ring[(best_edge + 1) % n]
    candidate = a if points[a][0] > points[b][0] else b
    hit = np.array([best_x, m[1]])
    tri = np.array([m, hit, points[candidate]])
    best, best_angle = candidate, np.inf
    for i in range(n):
        v = ring[i]
        p = points[v]
        if v == candidate or not _reflex(points, ring, i):
            continue
        if _in_triangle(tri, p[None, :])[0]:
            angle = abs(np.arctan2(p[1] - m[1], p[0] - m[0]))
            if angle < best_angle:
                best, best_angle = v, angle
    return best


def _reflex(points, ring, i) -> bool:
    n = len(ring)
    a, b, c = points[ring[i - 1]], points[ring[i]], points[ring[(i + 1) % n]]
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 0


def _in_triangle(tri: np.ndarray, p: np.ndarray, closed: bool = False) -> np.ndarray:
    """(P,) bool: inside the counter-clockwise triangle (strictly, or with its boundary)."""
    out = np.ones(len(p), bool)
    for k in range(3):
        a, b = tri[k], tri[(k + 1) % 3]
        side = (b[0] - a[0]) * (p[:, 1] - a[1]) - (b[1] - a[1]) * (p[:, 0] - a[0])
        out &= side >= 0 if closed else side > 0
    return out


def _ear_clip(points: np.ndarray, ring) -> np.ndarray:
    ring = list(ring)
    triangles = []
    while len(ring) > 3:
        n = len(ring)
        idx = np.asarray(ring)
        p = points[idx]
        prev, nxt = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        cross = (p[:, 0] - prev[:, 0]) * (nxt[:, 1] - prev[:, 1]) - (p[:, 1] - prev[:, 1]) * (nxt[:, 0] - prev[:, 0])
        convex = cross > 0
        reflex_points = p[~convex]
        clipped = False
        for i in np.flatnonzero(convex):
            tri = np.array([prev[i], p[i], nxt[i]])
            others = reflex_points
            if len(others):
                same = np.zeros(len(others), bool)
                for corner in tri:
                    same |= np.all(others == corner, axis=1)
                # A vertex on the ear's boundary blocks it too: cutting there would pinch the rest.
                if _in_triangle(tri, others[~same], closed=True).any():
                    continue
            triangles.append((ring[(i - 1) % n], ring[i], ring[(i + 1) % n]))
            del ring[i]
            clipped = True
            break
        if not clipped:
            # Degenerate (collinear) remainder: drop the flattest vertex.
            i = int(np.argmin(np.abs(cross)))
            if abs(cross[i]) > 0:
                triangles.append((ring[(i - 1) % n], ring[i], ring[(i + 1) % n]))
            del ring[i]
    if len(ring) == 3:
        a, b, c = points[ring]
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0:
            triangles.append(tuple(ring))
    return np.asarray(triangles, np.int64).reshape(-1, 3)
