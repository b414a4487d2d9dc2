"""Geometry a bake cannot use, found before the core sees it (pure numpy, no ``bpy``).

Meshes from scans, decimators and importers carry vertices that no renderer can place: NaN
coordinates, infinite ones (Blender stores ``inf`` as the float32 maximum, 3.4e38), and vertices so
far out (a stray vertex at 1e30) that a triangle through them is wider than the scene's precision.
Cycles bakes through them: it skips triangles with non-finite corners, and its single-precision ray
tests cannot hit the parts of such a huge triangle near the rest of the scene (measured with bpy
5.0.1: a cube over a plane with one corner moved to 1e10, 1e30 or inf bakes the plane exactly as
with the triangles through that corner removed; at 1e6 they still occlude).  The core instead
normalises the whole scene by its extent, so one such vertex would squeeze everything else below
its rounding (every texel of the plane came out 0 or 1).

So the bake leaves those triangles out of the occluders and of the targets, and says which object,
how many triangles and why (:class:`GeometryDefect`, one line each, in the plan and report.json).

**The scene's precision** (:func:`precision_limit`): the vertices of the whole bake are measured by
their distance from its median vertex (max norm).  Sorted, those distances grow smoothly over the
scene's body; a vertex more than ``PRECISION_RATIO`` = 2^24 times farther out than every vertex
nearer than it is beyond the scene's precision: at that distance one float32 rounding step of its
coordinates is larger than the whole scene, so no renderer can place the scene against it (a
ground plane 10^6 times the size of a model on it is kept; a corner thrown 10^10 model sizes away
is not).  A triangle with such a corner is left out.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Blender keeps coordinates in float32 and stores an infinite one as this (its largest finite value).
FLOAT32_MAX = float(np.finfo(np.float32).max)
#: How far beyond the scene's body (as a ratio of distances from its centre) a vertex is past its
#: precision: float32 has a 24-bit significand.
PRECISION_RATIO = 2.0 ** 24

NAN = "NaN coordinates"
INFINITE = "infinite coordinates (Blender stores inf as 3.4e+38)"
NO_UV = "NaN or infinite UVs"
NO_AREA = "no area (collinear or coincident corners, to float rounding): no surface to bake"
#: A triangle has no area when its height over its longest edge is within this many float32 rounding
#: units (2^-24) of its size (the larger of its longest edge and its largest coordinate): Blender
#: stores corners in float32, so corners moved onto a line come back off it by that much, and Cycles'
#: single-precision bake of such a triangle has no normal (it writes 1.0, as if nothing occluded it).
AREA_FLOAT32_UNITS = 16.0


@dataclass(frozen=True)
class PrecisionLimit:
    """Where the scene's precision ends: vertices farther than ``reach`` (max norm) from ``centre``
    are beyond it; ``body`` is the distance of the farthest vertex within it."""

    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reach: float = np.inf
    body: float = 0.0

    def beyond(self, positions: np.ndarray) -> np.ndarray:
        """(N,) bool: finite vertices past the reach (non-finite ones are not counted here)."""
        positions = np.asarray(positions, dtype=np.float64)
        with np.errstate(invalid="ignore", over="ignore"):
            distance = np.abs(positions - np.asarray(self.centre)).max(axis=1, initial=0.0)
        return np.isfinite(distance) & (distance > self.reach)


def finite_vertices(positions: np.ndarray) -> np.ndarray:
    """(N,) bool: vertices with every coordinate finite and below Blender's stored infinity."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        below = np.abs(positions) < FLOAT32_MAX
    return below[:, 0] & below[:, 1] & below[:, 2]   # np.all(axis=1), 3x faster on a sculpt's millions


def precision_limit(point_sets) -> PrecisionLimit:
    """The :class:`PrecisionLimit` of all vertices in ``point_sets`` (arrays of shape (N, 3), world
    space), NaN and infinite ones ignored; an unlimited one when none is finite."""
    arrays = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in point_sets]
    points = np.concatenate(arrays) if arrays else np.zeros((0, 3))
    points = points[finite_vertices(points)]
    if len(points) == 0:
        return PrecisionLimit()
    centre = np.median(points, axis=0)
    ordered = np.sort(np.abs(points - centre).max(axis=1))
    distance = ordered[np.concatenate(([True], ordered[1:] != ordered[:-1]))]   # np.unique of the sorted
    # The body starts at the median distance (or the nearest non-zero one): the gap that matters
    # is one beyond it, not between vertices that sit at the centre and their neighbours.
    start = max(float(np.median(ordered)), float(distance[distance > 0][0]) if np.any(distance > 0) else 0.0)
    if start == 0.0:
        return PrecisionLimit(tuple(centre), np.inf, 0.0)
    body = distance[distance >= start]
    gaps = np.flatnonzero(body[1:] > PRECISION_RATIO * body[:-1])
    last = body[gaps[0]] if len(gaps) else body[-1]
    return PrecisionLimit(tuple(float(c) for c in centre), float(PRECISION_RATIO * last), float(last))


@dataclass(frozen=True)
class TriangleCheck:
    """Which triangles of a mesh can be used, and why the others cannot."""

    usable: np.ndarray                                   # (T,) bool
    reasons: dict[str, int] = field(default_factory=dict)  # reason -> triangles left out for it

    @property
    def left_out(self) -> int:
        return int(np.count_nonzero(~self.usable))


def zero_area(triangle_positions: np.ndarray) -> np.ndarray:
    """(T,) bool: (T, 3, 3) triangles without area (see AREA_FLOAT32_UNITS); finite corners expected."""
    p = np.asarray(triangle_positions, dtype=np.float64)
    edges = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)
    longest = np.sqrt(np.einsum("tkj,tkj->tk", edges, edges).max(axis=1, initial=0.0))
    doubled = np.linalg.norm(np.cross(edges[:, 0], -edges[:, 2]), axis=1)   # = height x longest edge
    size = np.maximum(longest, np.abs(p).max(axis=(1, 2), initial=0.0))
    return doubled <= AREA_FLOAT32_UNITS * 2.0 ** -24 * size * longest


#: Triangles per block of the passes over a mesh's triangles that compute each triangle's result on
#: its own (:func:`check_triangles`' area, :func:`shading_notes`, the longest edge of ``tiles``): a
#: block's (T, 3, 3) float64 temporaries stay in the cache (a sculpt's millions at once take twice
#: as long), and the results are the same bits whatever its size.  Their corners are gathered with
#: ``np.take(..., axis=0)``: the same rows as indexing, about 2.5x faster on a sculpt's millions.
TRIANGLE_BLOCK = 1 << 13


def _zero_area_of(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """:func:`zero_area` of ``triangles`` (T, 3) over ``positions`` (N, 3), block by block (each
    triangle's result is its own: the same bits)."""
    flat = np.empty(len(triangles), bool)
    for start in range(0, len(triangles), TRIANGLE_BLOCK):
        block = slice(start, start + TRIANGLE_BLOCK)
        flat[block] = zero_area(np.take(positions, triangles[block], axis=0))
    return flat


def check_triangles(positions: np.ndarray, triangles: np.ndarray, limit: PrecisionLimit,
                    need_area: bool = False) -> TriangleCheck:
    """Which of ``triangles`` (T, 3) over ``positions`` (N, 3, world space) the bake can use: not
    those with a NaN or infinite corner, or one beyond the scene's precision (``limit``), and with
    ``need_area`` (a target's triangles, which hold shade points) not those without area (Cycles
    bakes their texels as if nothing occluded them: a point on a line has no side to look from).
    A triangle is counted under the first of those reasons that applies."""
    positions = np.asarray(positions, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    nan_vertex = np.any(np.isnan(positions), axis=1)
    finite = finite_vertices(positions)
    infinite_vertex = ~nan_vertex & ~finite
    far_vertex = limit.beyond(positions) & finite
    usable = np.ones(len(triangles), bool)
    reasons = {}
    for vertex_flag, reason in ((nan_vertex, NAN), (infinite_vertex, INFINITE), (far_vertex, None)):
        if not vertex_flag.any():
            continue
        hit = usable & vertex_flag[triangles].any(axis=1)
        if hit.any():
            if reason is None:
                corners = np.unique(triangles[hit])
                corners = corners[far_vertex[corners]]
                farthest = float(np.abs(positions[corners] - np.asarray(limit.centre)).max())
                reason = (f"corners as far as {farthest:.3g} from the scene's centre, more than 2^24 times the "
                          f"{limit.body:.3g} within which its other vertices lie (beyond float precision)")
            reasons[reason] = int(hit.sum())
            usable &= ~hit
    if need_area and usable.any():
        flat = np.zeros(len(triangles), bool)
        flat[usable] = _zero_area_of(positions, triangles if usable.all() else triangles[usable])
        if flat.any():
            reasons[NO_AREA] = int(flat.sum())
            usable &= ~flat
    return TriangleCheck(usable, reasons)


def also_unusable(check: TriangleCheck, left_out: np.ndarray, reason: str) -> TriangleCheck:
    """``check`` with the triangles of ``left_out`` (T,) bool not yet left out added under ``reason``."""
    hit = check.usable & np.asarray(left_out, dtype=bool)
    if not hit.any():
        return check
    return TriangleCheck(check.usable & ~hit, {**check.reasons, reason: int(hit.sum())})


ROLES = {"occluder": "the occluders", "target": "the target", "source": "the sources"}


@dataclass(frozen=True)
class GeometryDefect:
    """Triangles of one object left out of one part of the bake, and why."""

    object_name: str
    role: str                # a key of ROLES
    left_out: int            # triangles left out (over all instances)
    triangles: int           # triangles it has (over all instances)
    reasons: dict[str, int]  # reason -> triangles
    instances: int = 1

    def line(self) -> str:
        why = "; ".join(f"{count:,} with {reason}" for reason, count in self.reasons.items())
        where = f" (in {self.instances} instances)" if self.instances > 1 else ""
        return (f"'{self.object_name}': {self.left_out:,} of {self.triangles:,} triangles left out of "
                f"{ROLES[self.role]}{where}: {why}")

    def as_dict(self) -> dict:
        return {"object": self.object_name, "role": self.role, "left_out": self.left_out,
                "triangles": self.triangles, "instances": self.instances, "reasons": dict(self.reasons),
                "line": self.line()}


def merge_defect(defects: dict, object_name: str, role: str, check: TriangleCheck) -> None:
    """Adds ``check`` of one instance of ``object_name`` into ``defects`` ({(name, role): defect})."""
    key = (object_name, role)
    earlier = defects.get(key)
    if earlier is None and check.left_out == 0:
        return
    reasons = dict(earlier.reasons) if earlier else {}
    for reason, count in check.reasons.items():
        reasons[reason] = reasons.get(reason, 0) + count
    defects[key] = GeometryDefect(object_name, role, (earlier.left_out if earlier else 0) + check.left_out,
                                  (earlier.triangles if earlier else 0) + len(check.usable), reasons,
                                  (earlier.instances + 1) if earlier else 1)


def add_left_out(defects: dict, object_name: str, role: str, reasons: dict, triangles: int) -> None:
    """Adds triangles left out of ``object_name`` for ``reasons`` ({reason: count}) into ``defects``
    ({(name, role): defect}) after its other checks (a later step's, e.g. cut-out geometry's);
    ``triangles``: the object's triangle count where it had no defect yet."""
    count = sum(reasons.values())
    if not count:
        return
    key = (object_name, role)
    earlier = defects.get(key)
    if earlier is None:
        defects[key] = GeometryDefect(object_name, role, count, triangles, dict(reasons))
        return
    merged = dict(earlier.reasons)
    for reason, n in reasons.items():
        merged[reason] = merged.get(reason, 0) + n
    defects[key] = GeometryDefect(object_name, role, earlier.left_out + count, earlier.triangles, merged,
                                  earlier.instances)


def wound_against_normals(triangle_positions: np.ndarray, corner_normals: np.ndarray, smooth: np.ndarray,
                          mirrored: bool = False) -> np.ndarray:
    """(T,) bool: smooth triangles whose corner (shading) normals, summed, point against the normal of
    their winding: faces flipped against their neighbours (their normals come from the neighbours).
    ``triangle_positions`` and ``corner_normals`` (T, 3, 3), ``smooth`` (T,) bool."""
    return _Shading.of_triangles(triangle_positions, corner_normals, smooth, mirrored).wound()


def unit_normals(normals: np.ndarray) -> np.ndarray:
    """``normals`` (..., 3) divided by their lengths row by row, zero rows left zero: each row's
    bits are its own, so unit rows gathered are the same bits as the gathered rows made unit."""
    lengths = np.linalg.norm(normals, axis=-1, keepdims=True)
    return np.divide(normals, lengths, out=np.zeros_like(normals, dtype=np.float64), where=lengths > 0)


class _Shading:
    """A mesh's triangles' windings and unit corner normals, computed once for the checks that read
    both (:func:`shading_notes` of a sculpt: millions of triangles)."""

    def __init__(self, corners, corner_normals, smooth, mirrored: bool, unit_corner_normals=None):
        p0, p1, p2 = corners   # (T, 3) float64 each: the triangles' first, second and third corners
        winding = np.cross(p1 - p0, p2 - p0)
        self.winding = -winding if mirrored else winding
        # ``unit_corner_normals``: the (T, 3, 3) corner normals already made unit (by unit_normals)
        self.unit = unit_normals(corner_normals) if unit_corner_normals is None else unit_corner_normals
        self.smooth = np.asarray(smooth, bool)
        self._wound = None

    @classmethod
    def of_triangles(cls, triangle_positions, corner_normals, smooth, mirrored: bool) -> _Shading:
        p = np.asarray(triangle_positions, dtype=np.float64)
        return cls((p[:, 0], p[:, 1], p[:, 2]), corner_normals, smooth, mirrored)

    def wound(self) -> np.ndarray:
        if self._wound is None:
            self._wound = self.smooth & (np.einsum("tj,tj->t", self.unit.sum(axis=1), self.winding) < 0.0)
        return self._wound

    def leaning(self) -> np.ndarray:
        length = np.linalg.norm(self.winding, axis=1, keepdims=True)
        face = np.divide(self.winding, length, out=np.zeros_like(self.winding), where=length > 0)
        cosine = np.einsum("tkj,tj->tk", self.unit, face)
        return self.smooth & ~self.wound() & (cosine.min(axis=1) < LEAN_COSINE) & (length[:, 0] > 0)


#: An odd 64-bit multiplier (the golden ratio's fraction) that spreads a position's bits over its hash.
_HASH_MULTIPLIER = np.uint64(0x9E3779B97F4A7C15)


def _mixed(values: np.ndarray, more: np.ndarray) -> np.ndarray:
    """``values`` (uint64) with ``more`` folded in; the high bits are folded down, so that float32
    coordinates (their float64's low 29 bits are 0) still vary every bit."""
    values = values * _HASH_MULTIPLIER
    values ^= values >> np.uint64(29)
    return values ^ more


def coincident_among(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T,) bool: which of ``triangles`` (T, 3) over ``positions`` (N, 3) have their three corners
    exactly at those of another of them (:func:`coincident_triangles`)."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles).reshape(-1, 3)
    found = np.zeros(len(triangles), bool)
    if len(triangles) < 2:
        return found
    # Equal positions have equal hashes of their bits (-0 made +0, which compares equal), so
    # triangles with the same corners have the same three vertex hashes (in some order): only
    # triangles that share their sorted hashes with another are compared exactly, by coordinates.
    bits = (positions + 0.0).view(np.uint64)
    vertex = _mixed(_mixed(bits[:, 0], bits[:, 1]), bits[:, 2])
    a, b, c = (vertex[triangles[:, k]] for k in range(3))
    low, high = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    middle = a ^ b ^ c ^ low ^ high
    digest = _mixed(_mixed(low, middle), high)
    ordered = np.sort(digest)
    repeated = ordered[1:][ordered[1:] == ordered[:-1]]
    if len(repeated) == 0:
        return found
    shared = np.flatnonzero(np.isin(digest, repeated))
    found[shared] = _coincident_exactly(positions[triangles[shared]])
    return found


def _coincident_exactly(p: np.ndarray) -> np.ndarray:
    """:func:`coincident_triangles` by comparing each (T, 3, 3) triangle's corners, in a canonical
    order (lexicographic by x, y, z), as rows of nine floats."""
    idx = np.lexsort((p[:, :, 2], p[:, :, 1], p[:, :, 0]), axis=1)
    canonical = np.take_along_axis(p, idx[:, :, None], axis=1).reshape(len(p), 9)
    _, inverse, counts = np.unique(canonical, axis=0, return_inverse=True, return_counts=True)
    return counts[inverse.reshape(-1)] > 1


def coincident_triangles(triangle_positions: np.ndarray) -> np.ndarray:
    """(T,) bool: triangles whose three corners are exactly those of another triangle of the set
    (duplicate faces, or a flap folded back onto itself), in any order and winding."""
    p = np.asarray(triangle_positions, dtype=np.float64).reshape(-1, 3, 3)
    return coincident_among(p.reshape(-1, 3), np.arange(3 * len(p)).reshape(-1, 3))


def coincident_note(object_name: str, count: int) -> str:
    """The plan's note on triangles that lie exactly on one another (duplicate faces)."""
    return (f"'{object_name}': {count:,} triangles lie exactly on another of its triangles (duplicate faces): two "
            "surfaces meet there, so they bake as fully occluded, as Cycles' rays find where the coordinates are "
            "exact (elsewhere rounding decides each of them)")


#: A corner normal leaning more than this from its face (cosine 0.5: 60 degrees) puts much of its
#: hemisphere behind the face, which hides it here and which Cycles' rays pass (README, Known limits).
LEAN_COSINE = 0.5


def leaning_normals(triangle_positions: np.ndarray, corner_normals: np.ndarray, smooth: np.ndarray,
                    mirrored: bool = False) -> np.ndarray:
    """(T,) bool: smooth triangles, not wound against their normals, with a corner normal leaning more
    than 60 degrees from the triangle's own normal (a fin on an edge, a fold)."""
    return _Shading.of_triangles(triangle_positions, corner_normals, smooth, mirrored).leaning()


def leaning_note(object_name: str, count: int, total: int) -> str:
    """The plan's note on smooth triangles whose normals lean far from their faces."""
    return (f"'{object_name}': {count:,} of {total:,} smooth triangles have corner normals leaning more than 60 "
            "degrees from their face (fins, folds): the face hides what lies behind it, where Cycles' rays pass it")


def wound_note(object_name: str, count: int, total: int) -> str:
    """The plan's note on smooth faces wound against their normals (flipped faces)."""
    return (f"'{object_name}': {count:,} of {total:,} smooth triangles are wound against their normals (flipped "
            "faces): they are baked from the side their normals face, where Cycles' bake of them differs; recalculate "
            "the normals (Mesh > Normals > Recalculate Outside) to bake them alike")


def shading_notes(object_name: str, positions: np.ndarray, triangles: np.ndarray, normals: np.ndarray,
                  corner_normals: np.ndarray, smooth: np.ndarray, mirrored: bool = False) -> list[str]:
    """The plan's notes on the (usable) ``triangles`` (T, 3) over ``positions`` (N, 3) that hold an
    object's shade points, where the bake differs from Cycles' by rule: faces wound against their
    normals, corner normals (``normals[corner_normals]``, (L, 3) and (T, 3)) leaning far from their
    faces, triangles lying exactly on one another."""
    notes = []
    total = int(np.count_nonzero(smooth))
    positions = np.asarray(positions, dtype=np.float64)
    wound = leaning = 0
    # Fewer normal rows than corners (a sculpt source's, per vertex, shared by about six corners
    # each): each row is made unit once, not at every corner that reads it.
    unit = unit_normals(normals) if len(normals) < np.size(corner_normals) else None
    for start in range(0, len(triangles), TRIANGLE_BLOCK):   # each triangle's flags are its own
        block = slice(start, start + TRIANGLE_BLOCK)
        corners = np.take(positions, triangles[block], axis=0)
        corners = (corners[:, 0], corners[:, 1], corners[:, 2])
        if unit is None:
            shading = _Shading(corners, np.take(normals, corner_normals[block], axis=0), smooth[block], mirrored)
        else:
            shading = _Shading(corners, None, smooth[block], mirrored,
                               unit_corner_normals=np.take(unit, corner_normals[block], axis=0))
        wound += int(np.count_nonzero(shading.wound()))
        leaning += int(np.count_nonzero(shading.leaning()))
    if wound:
        notes.append(wound_note(object_name, wound, total))
    if leaning:
        notes.append(leaning_note(object_name, leaning, total))
    coincident = coincident_among(positions, triangles)
    if coincident.any():
        notes.append(coincident_note(object_name, int(coincident.sum())))
    return notes


def flattened_note(object_name: str, axes: str) -> str:
    """The plan's note on an object scaled 0 on ``axes``, which is baked as the flat shape that leaves."""
    return (f"'{object_name}' is scaled 0 on {axes}: it is baked as the flat shape that leaves; faces pressed onto "
            "one another (a closed mesh) rest on each other and bake as fully occluded, as in Cycles, and faces "
            "turned edge-on have no area to bake (Cycles bakes them as if nothing occluded them)")


def finite_normals(normals: np.ndarray) -> np.ndarray:
    """Normals with non-finite rows replaced by zero vectors (which fall back to the face's normal
    where the shade points are built, as Cycles falls back from a zero smooth normal)."""
    normals = np.asarray(normals, dtype=np.float64)
    bad = ~np.all(np.isfinite(normals), axis=1)
    if not bad.any():
        return normals
    out = normals.copy()
    out[bad] = 0.0
    return out


def finite_positions(positions: np.ndarray, usable_vertices: np.ndarray) -> np.ndarray:
    """Positions with the vertices no usable triangle uses moved to the first usable one (or the
    origin), so that arrays which must be finite are, and nothing that is baked moves."""
    positions = np.asarray(positions, dtype=np.float64)
    if usable_vertices.all():
        return positions
    out = positions.copy()
    anchor = out[usable_vertices][0] if usable_vertices.any() else np.zeros(3)
    out[~usable_vertices] = anchor
    return out
