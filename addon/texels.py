"""Texel shade points: rasterise loop triangles in UV space, and write results back into images.

Pure numpy (no ``bpy``).  Conventions (each verified against a real Cycles bake with the pip
``bpy`` 5.0.1 module, see tests/test_shade_points.py):

- Pixel (i, j) of a W x H image is ``pixels[j * W + i]`` in Blender's buffer, row j = 0 at the
  bottom (v = 0); its centre is UV ((i + 0.5) / W, (j + 0.5) / H).  Cycles samples a texel not at
  its centre but at ((i + 0.501) / W, (j + 0.502) / H): Blender's bake rasteriser shifts the UVs by
  that much to keep samples off pixel-aligned edges.  The default ``sample_position`` is that
  point (``CYCLES_SAMPLE_POSITION``), so coverage masks match Cycles' texel for texel;
  ``TEXEL_CENTRE`` samples the exact centres.
- A sample exactly on an edge belongs to the triangle that a displacement by an infinitesimal
  (+1, +2) texel step moves it into (the side Cycles' finite shift picks), so on a shared edge
  or vertex exactly one triangle covers it.
- Where UV triangles overlap, the last loop triangle (highest index) wins, as in Cycles; the
  number of overlapping samples is reported.
- Image files are stored top-down; :func:`to_top_down` flips Blender's bottom-up buffer into file
  order (what ``Image.save_render`` writes).
- Several samples per texel come in two footprints.  ``"TEXEL"``: an n x n grid over the whole
  texel, each sample on whatever triangle covers it (a box filter over the texel: anti-aliased
  island edges, partial coverage).  ``"CYCLES"``: what a multi-sample Cycles bake averages (read
  from bake.cc and init_from_bake.h, checked in tests/test_cycles_conventions.py): a box of
  +-1/4 texel around the sample point, clipped to the triangle that owns the texel's sample point;
  the coverage mask is the one-sample mask.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .shade_points import ShadePointBuilder, ShadePoints, SurfaceMesh

# Where Cycles samples inside a texel, in texel units (bake.cc shifts UVs by 0.501, 0.502).
CYCLES_SAMPLE_POSITION = (0.501, 0.502)
TEXEL_CENTRE = (0.5, 0.5)
FOOTPRINTS = ("TEXEL", "CYCLES")
# Half-width of Cycles' jitter box, in texels: bake.cc hands Cycles half the UV differentials.
CYCLES_JITTER_HALF_WIDTH = 0.25
# Jitters Cycles draws before it falls back to the sample point (bake_jitter_barycentric).
_CYCLES_JITTER_TRIES = 10
# Direction of the infinitesimal displacement that decides ties, and the fallback direction for
# edges parallel to it.
_TIE_DIRECTION = (1.0, 2.0)
_TIE_FALLBACK = (1.0, 0.0)
# Work per vectorised step (candidate samples), to bound temporary memory.
_CANDIDATE_BUDGET = 1 << 17
_ROW_BUDGET = 1 << 18


@dataclass(frozen=True)
class TexelSamples:
    """The sample positions of a W x H image that a UV layout covers.

    Each image texel holds ``samples_per_axis``^2 stratified sample positions; the arrays list the
    covered ones (S of them), in order of triangle, then row, then column:

    - ``pixel`` (S,) int64: flat index ``j * width + i`` of the texel (row 0 at the bottom).
    - ``triangle`` (S,) int64: the loop triangle covering the sample (the last one if several).
    - ``barycentric`` (S, 3) float64: weights of that triangle's corners 0, 1, 2 at the sample.
    - ``coverage`` (height, width) float32: fraction of each texel's samples that are covered.
    - ``overlapping_samples``: how many sample positions more than one triangle covers.
    - ``weight`` (S,) float64 or None: each sample's share of its texel's mean (None: equal
      shares); the ``"CYCLES"`` footprint weights its samples.
    - ``slot`` (S,) int64 or None: in the ``"CYCLES"`` footprint, each sample's place in its
      texel's n x n grid (``a * n + b``, row a, column b), -1 for the texel's sample point.
    - ``window`` (x0, y0, w, h) or None: the samples of only this block of texels (a bake's tile,
      ``addon/tiles.py``); ``pixel`` stays the whole image's index, ``coverage`` is (h, w).
    """

    width: int
    height: int
    samples_per_axis: int
    pixel: np.ndarray
    triangle: np.ndarray
    barycentric: np.ndarray
    coverage: np.ndarray
    overlapping_samples: int
    weight: np.ndarray | None = None
    slot: np.ndarray | None = None
    window: tuple[int, int, int, int] | None = None

    def __len__(self) -> int:
        return len(self.pixel)

    @property
    def block(self) -> tuple[int, int, int, int]:
        """(x0, y0, w, h): the texels these samples were taken from (the whole image unless a window)."""
        return self.window if self.window is not None else (0, 0, self.width, self.height)

    def local_pixel(self, pixel=None) -> np.ndarray:
        """The flat index of each sample's texel (or of ``pixel``) within :attr:`block`, row by row."""
        x0, y0, w, _ = self.block
        pixel = self.pixel if pixel is None else pixel
        if self.window is None:
            return pixel
        row, column = np.divmod(pixel, self.width)
        return (row - y0) * w + (column - x0)

    def coverage_of(self, pixel, per_texel: float | None = None) -> np.ndarray:
        """(h, w) float32 coverage of :attr:`block` by samples at ``pixel``: their count over
        ``per_texel`` (None: 1 where any sample is)."""
        _, _, w, h = self.block
        count = np.bincount(self.local_pixel(pixel), minlength=w * h)
        coverage = (count > 0).astype(np.float64) if per_texel is None else count / per_texel
        return coverage.astype(np.float32).reshape(h, w)

    @property
    def mask(self) -> np.ndarray:
        """(height, width) bool: texels with at least one covered sample."""
        return self.coverage > 0.0


def _edge_planes(q: np.ndarray, orient: np.ndarray):
    """Per triangle and edge (the edge opposite corner 0, 1, 2): the canonical edge terms.

    Each edge a->b is written from its lexicographically smaller endpoint o with direction d, and
    its function at sample p is  sign * (d.x * (p.y - o.y) - d.y * (p.x - o.x)),  positive inside.
    Two triangles sharing an edge then evaluate bit-identical products and differ only in the
    (exact) sign, so a sample is inside exactly one of them whatever the rounding.  ``tie`` says
    whether a sample exactly on the edge is inside: whether the tie direction points inward.
    Returns (ox, oy, dx, dy, sign, tie), each (t, 3).
    """
    a = q[:, [1, 2, 0]]
    b = q[:, [2, 0, 1]]
    ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
    swap = (ax > bx) | ((ax == bx) & (ay > by))
    ox = np.where(swap, bx, ax)
    oy = np.where(swap, by, ay)
    dx = np.where(swap, ax - bx, bx - ax)
    dy = np.where(swap, ay - by, by - ay)
    sign = np.where(swap, -1.0, 1.0) * orient[:, None]
    # The gradient of the oriented edge function is sign * (-dy, dx).
    toward = sign * (-dy * _TIE_DIRECTION[0] + dx * _TIE_DIRECTION[1])
    fallback = sign * (-dy * _TIE_FALLBACK[0] + dx * _TIE_FALLBACK[1])
    tie = (toward > 0.0) | ((toward == 0.0) & (fallback > 0.0))
    return ox, oy, dx, dy, sign, tie


def _rows_of(q: np.ndarray, first_row: int, end_row: int):
    """Sample rows m (integers) in [first_row, end_row) each triangle can touch: ceil(min y) .. floor(max y)."""
    y = q[:, :, 1]
    first = np.maximum(np.ceil(y.min(axis=1)), float(first_row))
    last = np.minimum(np.floor(y.max(axis=1)), end_row - 1.0)
    count = np.where(last >= first, last - first + 1.0, 0.0).astype(np.int64)
    return first.astype(np.int64), count


def _span_slack(q: np.ndarray, rows: int) -> np.ndarray:
    """Per triangle, a bound on the rounding error of :func:`_row_spans`' x values.

    x = a.x + (m - a.y) / d.y * d.x with |d.y| >= 1 is off by at most about 4 ulp * S * (1 + S),
    S bounding the coordinates' magnitudes; four times that, plus a floor, keeps every sample the
    exact test would accept inside the span."""
    magnitude = 4.0 * np.abs(q).max(axis=(1, 2)) + rows
    return 1e-9 + 4e-15 * (1.0 + magnitude) ** 2


def _row_spans(q: np.ndarray, row_y: np.ndarray, slack: np.ndarray, first_column: int, end_column: int):
    """Columns in [first_column, end_column) to test on each (triangle, row): the triangle's extent
    on the row's line y, widened by ``slack`` against rounding (the exact test then decides).  An
    edge flatter than one sample per row contributes its whole x extent, where interpolating would
    be ill-conditioned."""
    lo = np.full(len(row_y), np.inf)
    hi = np.full(len(row_y), -np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        ax, ay, bx, by = q[:, a, 0], q[:, a, 1], q[:, b, 0], q[:, b, 1]
        crosses = (np.minimum(ay, by) <= row_y) & (row_y <= np.maximum(ay, by))
        dy = by - ay
        steep = np.abs(dy) >= 1.0
        x = ax + (row_y - ay) / np.where(steep, dy, 1.0) * (bx - ax)
        x_lo = np.where(steep, x, np.minimum(ax, bx))
        x_hi = np.where(steep, x, np.maximum(ax, bx))
        lo = np.where(crosses, np.minimum(lo, x_lo), lo)
        hi = np.where(crosses, np.maximum(hi, x_hi), hi)
    valid = hi >= lo
    first = np.maximum(np.ceil(np.where(valid, lo - slack, 0.0)), float(first_column))
    last = np.minimum(np.floor(np.where(valid, hi + slack, -1.0)), end_column - 1.0)
    count = np.where(valid & (last >= first), last - first + 1.0, 0.0).astype(np.int64)
    return first.astype(np.int64), count


def _row_coefficients(planes, rows_per_triangle: np.ndarray, row: np.ndarray):
    """Each edge function restricted to a (triangle, row) pair, as  offset - slope * x.

    With m the row, the canonical edge function is  sign * ((d.x * (m - o.y) + d.y * o.x) - d.y * x).
    Both triangles sharing an edge compute the same canonical terms in the same order, so their
    values stay exact negatives of each other.  ``planes`` per triangle, expanded to the pairs by
    ``rows_per_triangle``.  Returns (offset, slope, tie), each (pairs, 3).
    """
    ox, oy, dx, dy, sign, tie = (np.repeat(a, rows_per_triangle, axis=0) for a in planes)
    m = row.astype(np.float64)[:, None]
    return sign * (dx * (m - oy) + dy * ox), sign * dy, tie


def _cover_row_runs(offset, slope, tie, counts: np.ndarray, x: np.ndarray):
    """Inside test and edge values of the samples at columns ``x`` of consecutive runs of
    ``counts`` samples, one run per (triangle, row) pair.  Returns (inside, (w0, w1, w2))."""
    inside = np.ones(len(x), dtype=bool)
    weights = []
    for e in range(3):
        value = np.repeat(offset[:, e], counts) - np.repeat(slope[:, e], counts) * x
        inside &= (value > 0.0) | ((value == 0.0) & np.repeat(tie[:, e], counts))
        weights.append(value)
    return inside, weights


def _chunks(counts: np.ndarray, budget: int):
    """Split consecutive items into runs whose counts sum to at most ``budget`` (at least one)."""
    ends = np.cumsum(counts)
    start = 0
    while start < len(counts):
        base = ends[start - 1] if start else 0
        stop = int(np.searchsorted(ends, base + budget, side="right"))
        stop = max(stop, start + 1)
        yield start, stop
        start = stop


def _expand(counts: np.ndarray):
    """For items with ``counts``, the owning item and the rank within it of each expanded entry."""
    owner = np.repeat(np.arange(len(counts)), counts)
    starts = np.cumsum(counts) - counts
    return owner, np.arange(len(owner)) - starts[owner]


def rasterize_uv(triangle_uvs, width: int, height: int, *, triangles=None, samples_per_axis: int = 1,
                 sample_position=CYCLES_SAMPLE_POSITION, uv_origin=(0.0, 0.0),
                 footprint: str = "TEXEL", window=None) -> TexelSamples:
    """Find the sample positions of a ``width`` x ``height`` image covered by UV triangles.

    - ``triangle_uvs`` (T, 3, 2): UVs of each loop triangle's corners (``SurfaceMesh.triangle_uvs``).
    - ``triangles``: indices of the loop triangles that bake into this image (for an image used by
      some materials only); default all.  A higher index wins where they overlap.
    - ``samples_per_axis`` n: n x n stratified samples per texel, at offsets ((a + 0.5) / n - 0.5)
      texels around ``sample_position``; n = 1 samples at ``sample_position`` only.  Each sample
      finds its own triangle, so :func:`texel_image` averages a texel over all the surface it
      covers (anti-aliased island edges, partial-coverage alpha).  Cycles' multi-sample bakes
      differ (read from bake.cc and init_from_bake.h): they jitter within +-0.25 texel and stay
      on the centre sample's triangle; ``footprint="CYCLES"`` samples that instead.
    - ``sample_position``: where in a texel its single sample lies, in texel units: by default
      where Cycles samples (``CYCLES_SAMPLE_POSITION``), or ``TEXEL_CENTRE``.
    - ``uv_origin``: UV of the image's lower-left corner, (k, l) for UDIM tile 1001 + k + 10 l.
    - ``footprint``: ``"TEXEL"`` (the grid above) or ``"CYCLES"``: the n x n grid at offsets
      ((a + 0.5) / n - 0.5) / 2 texels around ``sample_position``, i.e. over Cycles' +-1/4-texel
      jitter box, keeping the samples strictly inside the triangle that owns the texel's sample
      point (as Cycles redraws jitters that leave it); a texel whose grid misses that triangle
      keeps its one sample.  Covered texels are exactly the one-sample ones (coverage 1).
      Cycles gives up after 10 jitters outside the triangle and uses the sample point, which it
      therefore weights by (1 - f)^10, f the share of the box on the owner (estimated by the
      share of grid points on it); the samples carry those weights (``TexelSamples.weight``).
    - ``window`` (x0, y0, w, h): only the samples of that block of texels, exactly as the whole
      image's rasterisation has them (the same samples, barycentrics and order: each sample's
      arithmetic depends only on its triangle and its row), so a bake can take an image tile by
      tile (``addon/tiles.py``); None: the whole image.
    """
    if footprint not in FOOTPRINTS:
        raise ValueError(f"footprint must be one of {FOOTPRINTS}, got {footprint!r}")
    if footprint == "CYCLES" and samples_per_axis != 1:
        centre = rasterize_uv(triangle_uvs, width, height, triangles=triangles, samples_per_axis=1,
                              sample_position=sample_position, uv_origin=uv_origin, window=window)
        return cycles_footprint(centre, triangle_uvs, samples_per_axis, uv_origin)
    if int(width) != width or int(height) != height or width <= 0 or height <= 0:
        raise ValueError(f"width and height must be positive integers, got {width} x {height}")
    if int(samples_per_axis) != samples_per_axis or samples_per_axis < 1:
        raise ValueError(f"samples_per_axis must be a positive integer, got {samples_per_axis}")
    width, height, n = int(width), int(height), int(samples_per_axis)
    uvs = np.asarray(triangle_uvs, dtype=np.float64)
    if uvs.ndim != 3 or uvs.shape[1:] != (3, 2):
        raise ValueError(f"triangle_uvs must have shape (T, 3, 2), got {uvs.shape}")
    if not np.all(np.isfinite(uvs)):
        raise ValueError("triangle_uvs contains NaN or infinite values")
    if triangles is None:
        order = np.arange(len(uvs), dtype=np.int64)
    else:
        order = np.unique(np.asarray(triangles, dtype=np.int64))
        if order.size and (order[0] < 0 or order[-1] >= len(uvs)):
            raise ValueError(f"triangles has indices outside [0, {len(uvs)})")

    columns, rows = width * n, height * n
    window = _checked_window(window, width, height)
    x0, y0, window_width, window_height = window if window is not None else (0, 0, width, height)
    # The window's fine samples: columns [c0, c0 + window_columns), rows [m0, m0 + window_rows).
    c0, m0, window_columns, window_rows = x0 * n, y0 * n, window_width * n, window_height * n
    # Sample (k, m) of the fine grid lies at texel-unit position k / n + s - 0.5 + 0.5 / n;
    # shift the triangles so that the samples are the integer lattice points.
    shift = 0.5 + n * (np.asarray(sample_position, dtype=np.float64) - 0.5)
    q_all = (uvs[order] - np.asarray(uv_origin, dtype=np.float64)) * (columns, rows) - shift
    area = ((q_all[:, 1, 0] - q_all[:, 0, 0]) * (q_all[:, 2, 1] - q_all[:, 0, 1])
            - (q_all[:, 2, 0] - q_all[:, 0, 0]) * (q_all[:, 1, 1] - q_all[:, 0, 1]))
    keep = area != 0.0  # zero-area UV triangles cover nothing (Cycles skips them too)
    if window is not None:
        # Triangles near the window (a column of slack: the spans are widened against rounding).
        lo, hi = q_all.min(axis=1), q_all.max(axis=1)
        keep &= ((hi[:, 0] >= c0 - 1.0) & (lo[:, 0] <= c0 + window_columns) & (hi[:, 1] >= m0)
                 & (lo[:, 1] <= m0 + window_rows - 1.0))
    order, q_all, orient_all = order[keep], q_all[keep], np.sign(area[keep])

    # The winning (highest) triangle per fine sample of the window; int32 keeps it at 4 bytes per sample.
    winner = np.full(window_columns * window_rows, -1, dtype=np.int32)
    found_sample, found_triangle, found_weights = [], [], []
    first_row, row_count = _rows_of(q_all, m0, m0 + window_rows)
    for t0, t1 in _chunks(row_count, _ROW_BUDGET):
        q_tri = q_all[t0:t1]
        planes = _edge_planes(q_tri, orient_all[t0:t1])
        owner, rank = _expand(row_count[t0:t1])
        row = np.repeat(first_row[t0:t1], row_count[t0:t1]) + rank
        first_col, col_count = _row_spans(np.repeat(q_tri, row_count[t0:t1], axis=0), row.astype(np.float64),
                                          np.repeat(_span_slack(q_tri, rows), row_count[t0:t1]), c0,
                                          c0 + window_columns)
        offset, slope, tie = _row_coefficients(planes, row_count[t0:t1], row)
        for r0, r1 in _chunks(col_count, _CANDIDATE_BUDGET):
            counts = col_count[r0:r1]
            starts = np.cumsum(counts) - counts
            column = np.arange(int(counts.sum())) + np.repeat(first_col[r0:r1] - starts, counts)
            inside, weights = _cover_row_runs(offset[r0:r1], slope[r0:r1], tie[r0:r1], counts,
                                              column.astype(np.float64))
            # Samples by their index in the window's fine grid (the whole grid without a window).
            sample = (np.repeat((row[r0:r1] - m0) * window_columns, counts) + column - c0)[inside]
            tri = np.repeat(order[t0 + owner[r0:r1]], counts)[inside]
            # Chunks and the entries inside them ascend in triangle index; maximum makes the
            # highest index win within a chunk too, whatever the order of duplicate writes.
            np.maximum.at(winner, sample, tri.astype(np.int32))
            found_sample.append(sample)
            found_triangle.append(tri)
            found_weights.append(np.stack([w[inside] for w in weights], axis=1))

    if found_sample:
        sample = np.concatenate(found_sample)
        tri = np.concatenate(found_triangle)
        weights = np.concatenate(found_weights)
        last = np.take(winner, sample) == tri
        # Every sample position covered more than once has at least one losing entry.
        overlapping = int(np.unique(sample[~last]).size)
        if overlapping:
            sample, tri, weights = sample[last], tri[last], weights[last]
    else:
        sample = np.zeros(0, np.int64)
        tri = np.zeros(0, np.int64)
        weights = np.zeros((0, 3))
        overlapping = 0
    # The three oriented edge functions are 2 * area * barycentric; normalise by their sum.
    barycentric = weights / (weights[:, 0] + weights[:, 1] + weights[:, 2])[:, None]
    m, k = np.divmod(sample, window_columns)
    local = (m // n) * window_width + k // n
    pixel = (m // n + y0) * width + k // n + x0
    coverage = (np.bincount(local, minlength=window_width * window_height) / float(n * n)).astype(np.float32)
    return TexelSamples(width=width, height=height, samples_per_axis=n, pixel=pixel, triangle=tri,
                        barycentric=barycentric, coverage=coverage.reshape(window_height, window_width),
                        overlapping_samples=overlapping, window=window)


def _checked_window(window, width: int, height: int):
    """``window`` as (x0, y0, w, h) ints inside the image, or None for the whole image."""
    if window is None:
        return None
    x0, y0, w, h = (int(v) for v in window)
    if tuple(window) != (x0, y0, w, h) or w <= 0 or h <= 0 or x0 < 0 or y0 < 0 or x0 + w > width \
            or y0 + h > height:
        raise ValueError(f"window must be (x0, y0, w, h) inside the {width} x {height} image, got {window}")
    return None if (x0, y0, w, h) == (0, 0, width, height) else (x0, y0, w, h)


def cycles_jitter(barycentric: np.ndarray, gradient: np.ndarray, samples_per_axis: int):
    """Cycles' jitter box around sample points, as an n x n grid with Cycles' weights.

    ``barycentric`` (S, 3): each sample point on its triangle; ``gradient`` (S, 3, 2): how its
    barycentrics change per texel step in x and y.  The grid spans +-1/4 texel; grid points
    outside the triangle are dropped, as Cycles redraws such jitters, and the sample point keeps
    the weight (1 - f)^10 of Cycles' give-up, f the share of the grid on the triangle.  Returns
    (index into the S samples, (M, 3) barycentrics, (M,) weights summing to 1 per sample, (M,)
    grid slot of each point: a * n + b for the a-th row and b-th column of the grid, -1 for the
    sample point itself), in order of sample.
    """
    n = int(samples_per_axis)
    steps = ((np.arange(n) + 0.5) / n - 0.5) * (2.0 * CYCLES_JITTER_HALF_WIDTH)
    offsets = np.stack(np.meshgrid(steps, steps, indexing="ij"), axis=-1).reshape(-1, 2)[:, ::-1]  # (x, y), x fastest
    found_index, found_barycentric, found_weight, found_slot = [], [], [], []
    step = max(1, _CANDIDATE_BUDGET // len(offsets))
    for start in range(0, len(barycentric), step):
        part = slice(start, start + step)
        # (s, n*n, 3) barycentrics of every grid point; keep those strictly inside the owner.
        weights = barycentric[part, None, :] + np.einsum("skd,od->sok", gradient[part], offsets)
        inside = np.all(weights > 0.0, axis=2)
        count = inside.sum(axis=1)
        fallback = (1.0 - count / len(offsets)) ** _CYCLES_JITTER_TRIES
        index, slot = np.nonzero(inside)
        found_index.append(index + start)
        found_barycentric.append(weights[index, slot])
        found_weight.append(((1.0 - fallback) / np.maximum(count, 1))[index])
        found_slot.append(slot)
        # The sample point itself, with the weight of Cycles' give-up (all of it where no grid
        # point is on the owner; nothing where the box lies inside it).
        clipped = np.flatnonzero(fallback > 0.0)
        found_index.append(clipped + start)
        found_barycentric.append(barycentric[part][clipped])
        found_weight.append(fallback[clipped])
        found_slot.append(np.full(len(clipped), -1, np.int64))
    index = np.concatenate(found_index) if found_index else np.zeros(0, np.int64)
    out_barycentric = np.concatenate(found_barycentric) if found_barycentric else np.zeros((0, 3))
    weight = np.concatenate(found_weight) if found_weight else np.zeros(0)
    order = np.argsort(index, kind="stable")
    out_barycentric = out_barycentric[order]
    out_barycentric /= out_barycentric.sum(axis=1, keepdims=True)
    slot = np.concatenate(found_slot) if found_slot else np.zeros(0, np.int64)
    return index[order], out_barycentric, weight[order], slot[order]


def cycles_footprint(centre: TexelSamples, triangle_uvs, samples_per_axis: int, uv_origin=(0.0, 0.0)) -> TexelSamples:
    """Spread each one-sample texel of ``centre`` over Cycles' jitter box (see rasterize_uv): an
    n x n grid per texel, in the order of ``centre``'s texels."""
    n = int(samples_per_axis)
    if int(samples_per_axis) != samples_per_axis or n < 1:
        raise ValueError(f"samples_per_axis must be a positive integer, got {samples_per_axis}")
    # Corners of each sample's triangle in texel units; barycentrics are affine in that space.
    q = (np.asarray(triangle_uvs, dtype=np.float64)[centre.triangle] - np.asarray(uv_origin, dtype=np.float64)) \
        * (centre.width, centre.height)
    e1, e2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]  # nonzero: zero-area triangles cover nothing
    # d(b1, b2)/d(x, y) from b1 e1 + b2 e2 = p - q0.
    grad = np.empty((len(q), 3, 2))
    grad[:, 1, 0], grad[:, 1, 1] = e2[:, 1] / det, -e2[:, 0] / det
    grad[:, 2, 0], grad[:, 2, 1] = -e1[:, 1] / det, e1[:, 0] / det
    grad[:, 0] = -(grad[:, 1] + grad[:, 2])
    index, barycentric, weight, slot = cycles_jitter(centre.barycentric, grad, n)  # texel by texel
    return TexelSamples(width=centre.width, height=centre.height, samples_per_axis=n,
                        pixel=centre.pixel[index], triangle=centre.triangle[index], barycentric=barycentric,
                        coverage=centre.coverage, overlapping_samples=centre.overlapping_samples, weight=weight,
                        slot=slot, window=centre.window)


def texel_shade_points(mesh: SurfaceMesh, width: int, height: int, *, triangles=None,
                       samples_per_axis: int = 1, sample_position=CYCLES_SAMPLE_POSITION,
                       uv_origin=(0.0, 0.0), footprint: str = "TEXEL", window=None,
                       builder=None) -> tuple[ShadePoints, TexelSamples]:
    """Shade points for baking ``mesh`` into a ``width`` x ``height`` image through its UV map.

    Returns (points, samples): one shade point per covered sample, ``points.target`` is the flat
    pixel index; pass the core's per-point results and ``samples`` to :func:`texel_image`.
    Arguments as for :func:`rasterize_uv` (triangles the mesh cannot use are left out);
    ``builder``: the mesh's ``ShadePointBuilder``, made once for the many windows of a tiled bake.
    """
    uvs = mesh.triangle_uvs() if builder is None else builder.triangle_uvs
    samples = rasterize_uv(uvs, width, height, triangles=mesh.usable_subset(triangles),
                           samples_per_axis=samples_per_axis, sample_position=sample_position,
                           uv_origin=uv_origin, footprint=footprint, window=window)
    if builder is None:
        builder = ShadePointBuilder(mesh)
    return builder.points(samples.triangle, samples.barycentric, samples.pixel), samples


def joined_samples(parts, width: int, height: int) -> TexelSamples:
    """The samples of windows of one ``width`` x ``height`` image (TexelSamples, disjoint) as one
    TexelSamples of the whole image, in the order given (a tiled bake's one-pass view)."""
    parts = list(parts)
    coverage = np.zeros((height, width), np.float32)
    for part in parts:
        x0, y0, w, h = part.block
        coverage[y0:y0 + h, x0:x0 + w] = part.coverage
    weighted = [p.weight for p in parts if p.weight is not None]

    def joined(name, shape):
        arrays = [getattr(p, name) for p in parts]
        return np.concatenate(arrays) if arrays else np.zeros(shape)

    return TexelSamples(width=width, height=height, samples_per_axis=parts[0].samples_per_axis if parts else 1,
                        pixel=joined("pixel", (0,)).astype(np.int64),
                        triangle=joined("triangle", (0,)).astype(np.int64),
                        barycentric=joined("barycentric", (0, 3)), coverage=coverage,
                        overlapping_samples=sum(p.overlapping_samples for p in parts),
                        weight=np.concatenate(weighted) if weighted and len(weighted) == len(parts) else None)


def select_samples(samples: TexelSamples, index) -> TexelSamples:
    """The samples at ``index`` (an int array into ``samples``), coverage and counts unchanged."""
    index = np.asarray(index, dtype=np.int64)
    return TexelSamples(width=samples.width, height=samples.height, samples_per_axis=samples.samples_per_axis,
                        pixel=samples.pixel[index], triangle=samples.triangle[index],
                        barycentric=samples.barycentric[index], coverage=samples.coverage,
                        overlapping_samples=samples.overlapping_samples,
                        weight=None if samples.weight is None else samples.weight[index],
                        slot=None if samples.slot is None else samples.slot[index])


def keep_samples(samples: TexelSamples, keep) -> TexelSamples:
    """The samples where ``keep`` (S,) bool is True, as if the others had not been covered: their
    texels' coverage drops accordingly (a texel with none left is uncovered, so the margin fills
    it).  Selected-to-active bakes drop the samples whose ray found no source this way."""
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != (len(samples),):
        raise ValueError(f"keep must have shape ({len(samples)},), got {keep.shape}")
    pixel = samples.pixel[keep]
    # The CYCLES footprint (weighted samples): a texel is covered as a whole (coverage 1) while any
    # sample is left.
    per_texel = float(samples.samples_per_axis ** 2) if samples.weight is None else None
    return TexelSamples(width=samples.width, height=samples.height, samples_per_axis=samples.samples_per_axis,
                        pixel=pixel, triangle=samples.triangle[keep], barycentric=samples.barycentric[keep],
                        coverage=samples.coverage_of(pixel, per_texel), overlapping_samples=samples.overlapping_samples,
                        weight=None if samples.weight is None else samples.weight[keep],
                        slot=None if samples.slot is None else samples.slot[keep], window=samples.window)


#: UDIM tiles: number 1001 + u + 10 v for the unit UV square [u, u + 1) x [v, v + 1), 0 <= u < 10.
UDIM_FIRST = 1001
UDIM_COLUMNS = 10
UDIM_ROWS = 100


def udim_tile_origin(tile: int) -> tuple[int, int]:
    """UV of the lower-left corner of UDIM tile ``tile`` (1001 -> (0, 0), 1012 -> (1, 1))."""
    index = int(tile) - UDIM_FIRST
    if not 0 <= index < UDIM_COLUMNS * UDIM_ROWS:
        raise ValueError(f"{tile} is not a UDIM tile number (1001 to {UDIM_FIRST + UDIM_COLUMNS * UDIM_ROWS - 1})")
    return index % UDIM_COLUMNS, index // UDIM_COLUMNS


def udim_tiles(triangle_uvs, triangles=None) -> tuple[dict[int, np.ndarray], int]:
    """({tile number: indices of the triangles whose UV bounds reach into it}, triangles outside
    every UDIM tile).  A triangle across a tile border belongs to each tile it reaches, as Cycles
    bakes every tile with all triangles; one that only touches a border (UVs exactly on it) does
    not reach the tile beyond.  Tiles in ascending order."""
    uvs = np.asarray(triangle_uvs, dtype=np.float64)
    order = np.arange(len(uvs)) if triangles is None else np.asarray(triangles, dtype=np.int64)
    if not len(order):
        return {}, 0
    lo, hi = uvs[order].min(axis=1), uvs[order].max(axis=1)
    first = np.floor(lo)
    last = np.where(hi > lo, np.ceil(hi) - 1.0, first)
    inside = (first[:, 0] >= 0) & (last[:, 0] < UDIM_COLUMNS) & (first[:, 1] >= 0) & (last[:, 1] < UDIM_ROWS)
    inside &= np.all(np.isfinite(uvs[order]), axis=(1, 2))
    # Each triangle's tiles row by row (v, then u), then grouped by tile in triangle order.
    (u0, v0), (u1, v1) = first[inside].astype(np.int64).T, last[inside].astype(np.int64).T
    columns = u1 - u0 + 1
    count = columns * (v1 - v0 + 1)
    owner = np.repeat(np.arange(len(count)), count)
    step = np.arange(len(owner)) - np.repeat(np.cumsum(count) - count, count)
    tile = UDIM_FIRST + u0[owner] + step % columns[owner] + UDIM_COLUMNS * (v0[owner] + step // columns[owner])
    ordered = np.argsort(tile, kind="stable")
    tile, reached = tile[ordered], order[inside][owner[ordered]]
    if not len(tile):
        return {}, int(np.count_nonzero(~inside))
    starts = np.flatnonzero(np.concatenate(([True], tile[1:] != tile[:-1])))
    return ({int(tile[a]): reached[a:b] for a, b in zip(starts, np.append(starts[1:], len(tile)))},
            int(np.count_nonzero(~inside)))


def extend_margin(image: np.ndarray, mask: np.ndarray, margin: int) -> tuple[np.ndarray, np.ndarray]:
    """Fill ``margin`` texels around the islands like Blender's bake margin of type 'EXTEND'.

    ``image`` (H, W, C), ``mask`` (H, W) bool of texels that hold values.  Each pass fills every
    empty texel that has a filled 4-neighbour with the weighted mean of its filled 8-neighbours
    (weight 2 for edge neighbours, 1 for diagonal ones), all from the previous pass's state: the
    rule of Blender's IMB_filter_extend, so margins match Cycles' texel for texel.  Dilation by
    averaging (rather than copying the nearest texel) keeps the margin smooth along an island's
    edge, so mipmaps and bilinear lookups near seams do not pick up stair-steps.  Returns
    (image, filled mask) as new arrays.  Only the frontier is visited, so a pass costs what the
    island outline costs, not the whole image.
    """
    image = np.asarray(image)
    if image.ndim != 3:
        raise ValueError(f"image must have shape (H, W, C), got {image.shape}")
    height, width, channels = image.shape
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (height, width):
        raise ValueError(f"mask must have shape {(height, width)}, got {mask.shape}")
    if int(margin) != margin or margin < 0:
        raise ValueError(f"margin must be a non-negative integer, got {margin}")
    # Padded by one texel that is never filled, so neighbour offsets need no bounds checks.
    stride = width + 2
    filled = np.zeros((height + 2, stride), dtype=bool)
    filled[1:-1, 1:-1] = mask
    filled = filled.ravel()
    values = np.zeros(((height + 2) * stride, channels), dtype=np.float64)
    values.reshape(height + 2, stride, channels)[1:-1, 1:-1] = image
    for candidates, mean in margin_passes(filled, width, height, np.flatnonzero(filled), int(margin),
                                          lambda neighbours: values[neighbours]):
        values[candidates] = mean
    out = values.reshape(height + 2, stride, channels)[1:-1, 1:-1]
    return (out.astype(np.result_type(image.dtype, np.float32)),
            filled.reshape(height + 2, stride)[1:-1, 1:-1].copy())


def margin_passes(filled: np.ndarray, width: int, height: int, newest: np.ndarray, margin: int, read):
    """The passes of :func:`extend_margin` over a padded image (one never-filled texel around it,
    rows of ``width + 2``): yields (the texels each pass fills, their (Q, C) float64 values).

    ``filled`` (flat, padded) is updated as the passes go; ``newest`` are filled texels whose
    4-neighbours may be empty (all filled texels, or only those on an island's outline: the
    passes are the same); ``read(neighbours)`` returns the (Q, 8, C) values of the texels
    ``neighbours`` (Q, 8), 0 where empty, including what earlier passes filled (the caller
    stores each pass's values before asking for the next).  ``extend_margin`` reads a dense
    image; ``output_buffers.py`` a sparse store of the texels near the outline.  Both give the
    einsum below identical arrays, so their margins are identical bit for bit."""
    stride = width + 2
    edge_offsets = np.array([-1, 1, -stride, stride])
    all_offsets = np.array([-1, 1, -stride, stride, -stride - 1, -stride + 1, stride - 1, stride + 1])
    all_weights = np.array([2.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0])
    for _ in range(margin):
        candidates = np.unique((newest[:, None] + edge_offsets).ravel())
        row, column = np.divmod(candidates, stride)
        inner = (row >= 1) & (row <= height) & (column >= 1) & (column <= width)
        candidates = candidates[inner & ~filled[candidates]]
        if candidates.size == 0:
            return
        neighbours = candidates[:, None] + all_offsets
        weight = filled[neighbours] * all_weights
        total = weight.sum(axis=1)
        mean = np.einsum("qk,qkc->qc", weight, read(neighbours)) / total[:, None]
        yield candidates, mean
        filled[candidates] = True
        newest = candidates


def texel_image(values, samples: TexelSamples, *, margin: int = 0, fill=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Write per-sample results into an image in Blender's pixel order (row 0 at the bottom).

    ``values`` (S,) or (S, C), one row per entry of ``samples`` (i.e. per shade point).  Texels
    average their covered samples (weighted by ``samples.weight`` where given); then ``margin``
    texels around the islands are filled by :func:`extend_margin`; texels still empty get
    ``fill``.  Returns ``(image, coverage)``:
    (H, W, C) float32 and the (H, W) float32 fraction of covered samples (0 in the margin).
    """
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or len(values) != len(samples):
        raise ValueError(f"values must have shape ({len(samples)},) or ({len(samples)}, C), got {values.shape}")
    size = samples.width * samples.height
    share = np.ones(len(samples)) if samples.weight is None else samples.weight
    count = np.bincount(samples.pixel, weights=share, minlength=size)
    sums = np.stack([np.bincount(samples.pixel, weights=values[:, c] * share, minlength=size)
                     for c in range(values.shape[1])], axis=1)
    covered = count > 0
    image = np.zeros((size, values.shape[1]))
    image[covered] = sums[covered] / count[covered, None]
    image = image.reshape(samples.height, samples.width, -1)
    mask = covered.reshape(samples.height, samples.width)
    if margin:
        image, mask = extend_margin(image, mask, margin)
    image = np.where(mask[..., None], image, np.broadcast_to(np.asarray(fill, dtype=np.float64), image.shape))
    return image.astype(np.float32), samples.coverage.copy()


def to_rgba(image: np.ndarray, alpha=None) -> np.ndarray:
    """(H, W, 4) float32 from (H, W, C), as Blender fills RGBA from a bake of C channels:
    one channel goes to R, G and B; three channels to RGB; alpha is 1 unless given ((H, W))."""
    image = np.asarray(image, dtype=np.float32)
    if image.ndim == 2:
        image = image[..., None]
    channels = image.shape[-1]
    if channels == 4 and alpha is None:
        return image.copy()
    if channels not in (1, 3, 4):
        raise ValueError(f"image must have 1, 3 or 4 channels, got {channels}")
    rgba = np.empty(image.shape[:-1] + (4,), dtype=np.float32)
    rgba[..., :3] = image[..., :3] if channels >= 3 else image[..., :1]
    rgba[..., 3] = 1.0 if alpha is None else alpha
    return rgba


def to_top_down(image: np.ndarray) -> np.ndarray:
    """Blender's bottom-up pixel buffer (H, W, C) -> file scanline order (row 0 at the top), as
    OpenImageIO writes it and ``Image.save_render`` stores it.  Its own inverse."""
    return np.ascontiguousarray(np.asarray(image)[::-1])
