"""The Adjacent Faces margin (addon/margins.py: native walk, vectorised look-ups, sparse reads)
against tests/margin_reference.py's texel-by-texel statement of Blender's rule, bit for bit, on
small random UV layouts: seams inside and between islands, islands touching and overlapping,
mirrored islands, quads and triangles, non-square images (Blender's row bound) and a UDIM tile.
tests/test_margins.py holds the same rule to Cycles' own margin."""
from __future__ import annotations

import numpy as np
import pytest

from addon import margins
from addon.texels import rasterize_uv
from tests import margin_reference


def _layout(seed: int, cells: int, quads: bool, udim: bool):
    """A grid of ``cells`` x ``cells`` polygons cut into islands, each island's UVs the grid's under
    its own random similarity (some mirrored), the second island pushed against the first."""
    rng = np.random.default_rng(seed)
    vertex = lambda i, j: j * (cells + 1) + i  # noqa: E731
    polygons = []
    for j in range(cells):
        for i in range(cells):
            a, b, c, d = vertex(i, j), vertex(i + 1, j), vertex(i + 1, j + 1), vertex(i, j + 1)
            polygons += [[a, b, c, d]] if quads else [[a, b, c], [a, c, d]]
    edges: dict = {}
    loop_vertices, loop_edges, starts, sizes = [], [], [], []
    for polygon in polygons:
        starts.append(len(loop_vertices))
        sizes.append(len(polygon))
        for k, v in enumerate(polygon):
            w = polygon[(k + 1) % len(polygon)]
            loop_vertices.append(v)
            loop_edges.append(edges.setdefault((min(v, w), max(v, w)), len(edges)))
    grid = np.array([[v % (cells + 1), v // (cells + 1)] for v in loop_vertices], float) / cells
    centre = grid.reshape(-1, 2)
    polygon_of = np.repeat(np.arange(len(polygons)), sizes)
    column = np.array([centre[starts[p]:starts[p] + sizes[p]].mean(axis=0)[0] for p in range(len(polygons))])
    cuts = np.sort(rng.uniform(0.2, 0.8, size=2))
    island = np.searchsorted(cuts, column)[polygon_of]
    uvs = np.zeros_like(grid)
    offset = np.array([0.1, 0.1])
    for k in range(3):
        if not (island == k).any():
            continue
        angle, scale = rng.uniform(0, 2 * np.pi), rng.uniform(0.35, 0.55)
        rotate = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) * scale
        if rng.random() < 0.4:
            rotate[:, 0] *= -1.0                     # a mirrored island (its polygons wound the other way)
        placed = grid[island == k] @ rotate.T
        placed -= placed.min(axis=0)
        if k == 1:   # touching the first island's right side
            first = uvs[island == 0]
            offset = np.array([first[:, 0].max(), rng.uniform(0.05, 0.3)]) if len(first) else offset
        elif k == 2:
            offset = rng.uniform(0.05, 0.5, size=2)
        uvs[island == k] = placed + offset
    uvs = np.clip(uvs, 0.0, 0.999)
    origin = (1.0, 0.0) if udim else (0.0, 0.0)
    uvs = uvs + np.asarray(origin)
    topology = margins.UVTopology(np.array(starts), np.array(sizes), uvs, np.array(loop_edges))
    triangles, triangle_polygon = [], []
    for p, (start, size) in enumerate(zip(starts, sizes, strict=True)):
        for k in range(1, size - 1):
            triangles.append([start, start + k, start + k + 1])
            triangle_polygon.append(p)
    return topology, np.array(triangles), np.array(triangle_polygon), origin


@pytest.mark.parametrize("seed, cells, quads, width, height, margin, udim", [
    (1, 4, True, 40, 40, 4, False),
    (2, 5, False, 40, 40, 6, False),
    (3, 3, True, 32, 48, 5, False),     # taller than wide: Blender's seeds stop at row `width`
    (4, 4, False, 48, 32, 3, False),
    (5, 4, True, 40, 40, 5, True),      # a UDIM tile (1002)
    (6, 6, False, 36, 36, 8, False),
])
def test_adjacent_faces_margin_equals_the_texel_by_texel_rule(seed, cells, quads, width, height, margin, udim):
    topology, triangles, triangle_polygon, origin = _layout(seed, cells, quads, udim)
    samples = rasterize_uv(topology.loop_uvs[triangles], width, height, uv_origin=origin)
    owner = np.full(width * height, -1, np.int64)
    owner[samples.pixel] = triangle_polygon[samples.triangle]
    owner = owner.reshape(height, width)
    mask = samples.mask
    rng = np.random.default_rng(seed)
    image = np.where(mask[..., None], rng.random((height, width, 2)), 0.0).astype(np.float32)
    ours, filled = margins.fill(image, mask, margin, "ADJACENT_FACES", owner, topology, origin)
    theirs, reference_filled = margin_reference.adjacent_faces(image, mask, margin, owner, topology, origin)
    ring = filled & ~mask
    assert ring.sum() > 100
    np.testing.assert_array_equal(filled, reference_filled)
    assert np.array_equal(ours.view(np.uint32), theirs.view(np.uint32)), int((ours != theirs).any(axis=2).sum())
    # The margin reads across seams (the grid's outer edges have none): not EXTEND's smear.
    extended, _ = margins.fill(image, mask, margin, "EXTEND")
    assert (np.abs(ours - extended).max(axis=2)[ring] > 1e-3).mean() > 0.1
    # In place, into a channel of a larger buffer, it writes the same texels.
    buffer = np.full((height, width, 4), 7.0, np.float32)
    buffer[..., 1:3] = image
    margins.plan(mask, margin, "ADJACENT_FACES", owner, topology, origin).apply_in_place(buffer[..., 1:3])
    assert np.array_equal(buffer[..., 1:3], ours) and (buffer[..., 0] == 7.0).all()


def test_the_rule_tells_heaps_apart():
    """The layouts above are sensitive to the walk's ties: a plain priority queue (Python's heapq,
    first pushed first among equals) instead of libstdc++'s heap changes margin texels."""
    changed = 0
    for seed in (1, 2, 6):
        topology, triangles, triangle_polygon, origin = _layout(seed, 4 + seed % 3, seed % 2 == 1, False)
        samples = rasterize_uv(topology.loop_uvs[triangles], 40, 40)
        owner = np.full(40 * 40, -1, np.int64)
        owner[samples.pixel] = triangle_polygon[samples.triangle]
        exact = margin_reference.walk(samples.mask, owner.reshape(40, 40), 5)
        plain = margin_reference.walk(samples.mask, owner.reshape(40, 40), 5, margin_reference.PlainHeap)
        assert exact.keys() == plain.keys()
        changed += sum(exact[t] != plain[t] for t in exact)
    assert changed > 0
