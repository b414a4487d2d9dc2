"""Alpha cutouts (addon/alpha_cutout.py): the alpha = 0.5 region of an image, and triangles cut to it.

Checked against computations that share none of its code: the bilinear interpolation of the image
evaluated directly at random points (the region must agree wherever the contour is more than the
simplification tolerance away), exact areas of what the cut triangles cover (no overlaps, no gaps,
windings kept, shared edges welded), and the AO under a cut card from the core against rays cast
at the uncut card with the alpha looked up at each hit.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from addon import alpha_cutout
from addon.core import Scene
from tests.reference import stratified_hemisphere


def bilinear(alpha: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Alpha at UV points: bilinear between texel centres, the edge texels extended to the border
    (what Cycles' Linear interpolation with Extend gives inside the UV square)."""
    height, width = alpha.shape
    x = np.clip(uv[:, 0] * width - 0.5, 0.0, width - 1.0)
    y = np.clip(uv[:, 1] * height - 0.5, 0.0, height - 1.0)
    i0, j0 = np.minimum(np.floor(x).astype(int), width - 2), np.minimum(np.floor(y).astype(int), height - 2)
    fx, fy = x - i0, y - j0
    a = alpha[j0, i0] * (1 - fx) + alpha[j0, i0 + 1] * fx
    b = alpha[j0 + 1, i0] * (1 - fx) + alpha[j0 + 1, i0 + 1] * fx
    return a * (1 - fy) + b * fy


def leaf(size: int = 96) -> np.ndarray:
    """A smooth blob with a hole and a thin stem (alpha in [0, 1], ramps of a few texels)."""
    y, x = (np.mgrid[0:size, 0:size] + 0.5) / size
    blob = 1.0 - ((x - 0.5) / 0.33) ** 2 - ((y - 0.56) / 0.27) ** 2
    hole = ((x - 0.57) / 0.09) ** 2 + ((y - 0.6) / 0.06) ** 2 - 1.0
    alpha = np.clip(0.5 + 4 * np.minimum(blob, hole), 0.0, 1.0)
    stem = (np.abs(x - 0.5) < 0.03) & (y > 0.06) & (y < 0.32)
    return np.maximum(alpha, stem.astype(float))


def covered(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """How many of the (2D, z = 0) triangles contain each point (strictly)."""
    count = np.zeros(len(points), int)
    for a, b, c in vertices[triangles][:, :, :2]:
        sides = [(q[0] - p[0]) * (points[:, 1] - p[1]) - (q[1] - p[1]) * (points[:, 0] - p[0])
                 for p, q in ((a, b), (b, c), (c, a))]
        ccw = np.all([s > 0 for s in sides], axis=0)
        cw = np.all([s < 0 for s in sides], axis=0)
        count += ccw | cw
    return count


def contour_distance(alpha: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """A lower bound (texels) on each point's distance from the 0.5 contour: |alpha - 0.5| over the
    largest gradient of the bilinear field."""
    gradient = max(np.abs(np.diff(alpha, axis=0)).max(), np.abs(np.diff(alpha, axis=1)).max())
    return np.abs(bilinear(alpha, uv) - 0.5) / gradient


SQUARE = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], float)


def test_the_region_is_the_bilinear_alpha_above_one_half():
    alpha = leaf()
    region = alpha_cutout.opaque_region(alpha)
    assert len(region.loops) == 2 and region.points < region.traced_points
    rng = np.random.default_rng(3)
    uv = rng.random((40000, 2))
    far = contour_distance(alpha, uv) > alpha_cutout.TOLERANCE + 0.05
    assert far.mean() > 0.9
    np.testing.assert_array_equal(region.contains(uv[far]), bilinear(alpha, uv[far]) >= 0.5)


def test_cut_triangles_cover_the_region_exactly_once_and_weld_along_the_diagonal():
    alpha = leaf()
    region = alpha_cutout.opaque_region(alpha)
    corners = np.concatenate([SQUARE, np.zeros((2, 3, 1))], axis=2)
    cut = alpha_cutout.cut_triangles(SQUARE, corners, region)
    rng = np.random.default_rng(4)
    uv = rng.random((40000, 2))
    count = covered(cut.vertices, cut.triangles, uv)
    assert count.max() == 1                                   # no overlaps
    np.testing.assert_array_equal(count == 1, region.contains(uv))
    v = cut.vertices[cut.triangles]
    signed = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2]
    assert np.all(signed > 0)                                 # the input winding (counter-clockwise)
    # Welded by position, every edge is used once (the outline) or twice (inside), none three times,
    # and the outline is the contour: an edge per contour point, one more per contour edge that the
    # diagonal splits (the diagonal itself is inside, shared by both triangles' pieces).
    keys = {tuple(p): i for i, p in enumerate(map(tuple, cut.vertices))}
    welded = np.array([keys[tuple(p)] for p in map(tuple, cut.vertices)])[cut.triangles]
    edges = np.sort(np.concatenate([welded[:, [0, 1]], welded[:, [1, 2]], welded[:, [2, 0]]]), axis=1)
    _, uses = np.unique(edges, axis=0, return_counts=True)
    assert set(uses) <= {1, 2}
    splits = sum(int(np.sum(np.sign(loop[:, 1] - loop[:, 0]) != np.sign(np.roll(loop, -1, axis=0)[:, 1]
                                                                       - np.roll(loop, -1, axis=0)[:, 0])))
                 for loop in region.loops)
    assert splits >= 4 and (uses == 1).sum() == region.points + splits


def test_mirrored_uvs_keep_the_triangles_winding_and_space_positions_follow_the_corners():
    region = alpha_cutout.opaque_region(leaf())
    flipped = SQUARE[:, [0, 2, 1]]
    rng = np.random.default_rng(5)
    matrix = rng.normal(size=(3, 3))
    corners = np.concatenate([flipped, np.zeros((2, 3, 1))], axis=2) @ matrix.T + [2.0, -1.0, 0.5]
    cut = alpha_cutout.cut_triangles(flipped, corners, region)
    plain = alpha_cutout.cut_triangles(flipped, np.concatenate([flipped, np.zeros((2, 3, 1))], axis=2), region)
    v = plain.vertices[plain.triangles]
    assert np.all(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2] < 0)   # clockwise, as the input
    np.testing.assert_allclose(cut.vertices, plain.vertices @ matrix.T + [2.0, -1.0, 0.5], atol=1e-12)


@pytest.mark.parametrize("value, expected", [(1.0, 1.0), (0.0, 0.0), (0.7, 1.0), (0.3, 0.0)])
def test_constant_alpha_keeps_or_drops_whole_triangles(value, expected):
    region = alpha_cutout.opaque_region(np.full((8, 8), value))
    corners = np.concatenate([SQUARE * 0.5 + 0.2, np.zeros((2, 3, 1))], axis=2)
    cut = alpha_cutout.cut_triangles(SQUARE * 0.5 + 0.2, corners, region)
    v = cut.vertices[cut.triangles]
    area = 0.5 * np.abs(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2]).sum()
    assert area == pytest.approx(0.25 * expected, abs=1e-12)


def test_a_triangle_inside_a_hole_or_around_one():
    alpha = np.ones((32, 32))
    alpha[12:20, 12:20] = 0.0                      # a transparent square hole in the middle
    region = alpha_cutout.opaque_region(alpha, tolerance=0.0)
    inside_hole = np.array([[[0.45, 0.45], [0.55, 0.45], [0.5, 0.55]]])
    cut = alpha_cutout.cut_triangles(inside_hole, np.concatenate([inside_hole, np.zeros((1, 3, 1))], axis=2), region)
    assert len(cut.triangles) == 0
    around = np.array([[[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]]])
    cut = alpha_cutout.cut_triangles(around, np.concatenate([around, np.zeros((1, 3, 1))], axis=2), region)
    v = cut.vertices[cut.triangles]
    area = 0.5 * np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])[:, 2].sum()
    rng = np.random.default_rng(6)
    uv = rng.random((20000, 2))
    in_triangle = covered(np.concatenate([around[0], np.zeros((3, 1))], axis=1), np.array([[0, 1, 2]]), uv) > 0
    expected = (in_triangle & region.contains(uv)).mean()
    assert area == pytest.approx(expected, abs=0.01)
    assert covered(cut.vertices, cut.triangles, uv).max() == 1


def _alpha_ray_ao(point, normal, card_corner, edge_u, edge_v, alpha, strata=160):
    """Reference AO under one alpha-tested card: rays cast at the card's plane, the hit's UV looked
    up in the bilinear alpha (opaque where >= 0.5)."""
    dirs, weight = stratified_hemisphere(normal, strata)
    m = np.cross(edge_u, edge_v)
    t = ((card_corner - point) @ m) / (dirs @ m)
    hit = point + t[:, None] * dirs
    rel = hit - card_corner
    gram = np.array([[edge_u @ edge_u, edge_u @ edge_v], [edge_u @ edge_v, edge_v @ edge_v]])
    uv = np.linalg.solve(gram, np.stack([rel @ edge_u, rel @ edge_v])).T
    on_card = (t > 0) & np.all((uv >= 0) & (uv <= 1), axis=1)
    blocked = np.zeros(len(dirs), bool)
    blocked[on_card] = bilinear(alpha, uv[on_card]) >= 0.5
    return float(weight * (dirs[~blocked] @ normal).sum() / math.pi)


def test_ao_under_a_cut_card_matches_rays_through_the_alpha():
    alpha = leaf(64)
    region = alpha_cutout.opaque_region(alpha)
    corner, eu, ev = np.array([-0.5, -0.5, 0.4]), np.array([1.0, 0.1, 0.0]), np.array([0.0, 1.0, 0.3])
    quad = np.array([corner, corner + eu, corner + eu + ev, corner + ev])
    corners = quad[[[0, 1, 2], [0, 2, 3]]]
    cut = alpha_cutout.cut_triangles(SQUARE, corners, region)
    points = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, 0.0], [-0.2, 0.15, 0.0], [0.3, -0.3, 0.0]])
    normal = np.array([0.0, 0.0, 1.0])
    with Scene(cut.vertices, cut.triangles) as scene:
        ours = scene.integrate(points, np.tile(normal, (len(points), 1)), outputs=("ao",), resolution=512)["ao"]
    reference = [_alpha_ray_ao(p, normal, corner, eu, ev, alpha) for p in points]
    assert 0.2 < min(reference) and max(reference) < 0.95   # the card shades them, not wholly
    np.testing.assert_allclose(ours, reference, atol=0.004)
