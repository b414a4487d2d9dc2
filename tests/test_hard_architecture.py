"""Hard cases, axis-aligned architecture: walls and edges exactly on world axes, normals exactly
along axes, points on a grid aligned with the walls (so many lie exactly in the plane of a wall,
beside it, or exactly below an edge, whose projection then passes through the normal
direction), rooms with many boxes, in the uniform and the textured (world-frame) paths.

Reference: stratified ray casting against the boxes themselves with a slab test
(tests/hard_reference.py rays_hit_boxes; no triangles involved), 128^2 rays per point (AO error
~1e-3): tolerance 4e-3 for AO at K = 256, and 2 % of the largest channel for irradiance under a
bright-disc map (the existing core suite's bound for that path).
"""
import itertools

import numpy as np
import pytest

from addon.core import Scene
from tests import hard_reference as hr
from tests import reference as ref

K = 256
RAY_TOLERANCE = 4e-3
STRATA = 128
AXES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)


def furnished_room(seed, count=15):
    """A floor slab and `count` boxes with integer coordinates (so faces share planes)."""
    rng = np.random.default_rng(seed)
    boxes = [(np.array([-2.0, -2, -1]), np.array([12.0, 12, 0]))]
    for _ in range(count):
        lo = rng.integers(0, 9, 3).astype(float)
        lo[2] = 0.0
        boxes.append((lo, lo + rng.integers(1, 4, 3)))
    return boxes


def grid_points(boxes, levels, rng, count):
    """Points of the integer grid (in many wall planes, below many edges) outside every box."""
    g = np.arange(0.0, 12.5, 1.0)
    points = np.array(list(itertools.product(g, g, levels)))
    outside = np.ones(len(points), bool)
    for lo, hi in boxes:
        outside &= ~np.all((points >= lo) & (points <= hi), axis=1)
    points = points[outside]
    return points[rng.choice(len(points), count, replace=False)]


@pytest.mark.parametrize("seed", [3, 4])
def test_grid_points_among_axis_aligned_boxes(seed):
    """15 integer boxes on a floor slab; 48 grid points outside the boxes (many exactly in the
    plane of a box face, beside it, or below an edge), normals exactly along axes (pointing down
    too) and some random ones: AO = slab ray casting, thread-invariant, in range."""
    boxes = furnished_room(seed)
    vertices, faces = hr.boxes_mesh(boxes)
    rng = np.random.default_rng(seed + 10)
    points = grid_points(boxes, [0.5, 1.0, 2.0, 3.0], rng, 48)
    normals = AXES[rng.integers(0, 6, len(points))]
    normals[::6] = hr.random_unit(rng, len(normals[::6]))
    res = hr.integrate_checked(Scene(vertices, faces), points, normals,
                               outputs=("ao", "bent_normal", "vector_irradiance"), resolution=K)
    expected = [hr.boxes_reference_ao(boxes, p, n, STRATA) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_points_in_the_plane_of_a_wall_beside_it():
    """A 1 x 5 x 3 wall slab; points exactly in the planes of its faces (x = 0, x = 1, y = 5,
    z = 3) but outside it, normals along the axes and diagonals: the face is seen edge-on. AO =
    slab ray casting."""
    boxes = [(np.array([0.0, 0, 0]), np.array([1.0, 5, 3]))]
    vertices, faces = hr.boxes_mesh(boxes)
    points, normals = [], []
    for p in ([0, 6, 1], [0, -1, 2], [1, 7, 0.5], [0.5, 5, 4], [-1, 5, 1], [2, 5, 3], [0, 2.5, 3.5], [1, 2.5, 5]):
        for n in ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [1, 1, 0], [-1, 0, 1], [1, -1, 1]):
            points.append(p)
            normals.append(n)
    points, normals = np.array(points, float), np.array(normals, float)
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [hr.boxes_reference_ao(boxes, p, n, STRATA) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_points_exactly_below_box_edges_and_corners():
    """Points on the floor grid exactly below a box's bottom edges and corners (lifted 0.5 above
    the slab, normal +z): every box edge above passes through the normal direction of some point."""
    boxes = [(np.array([-5.0, -5, -1]), np.array([5.0, 5, 0])), (np.array([0.0, 0, 2]), np.array([2.0, 3, 3])),
             (np.array([-3.0, 1, 1]), np.array([-1.0, 2, 4]))]
    vertices, faces = hr.boxes_mesh(boxes)
    xs = [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0]
    points = np.array([[x, y, 0.5] for x in xs for y in (0.0, 1.0, 2.0, 3.0)])
    normals = np.tile([0.0, 0, 1], (len(points), 1))
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [hr.boxes_reference_ao(boxes, p, n, STRATA) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_textured_environment_among_axis_aligned_boxes():
    """The world-frame path on the grid scene: a bright disc sky, grid points, axis normals.
    Irradiance per channel = slab ray casting with bilinear map look-ups, within 2 % of the largest
    channel (plus 2e-3 absolute for dark points)."""
    boxes = furnished_room(5, count=10)
    vertices, faces = hr.boxes_mesh(boxes)
    rng = np.random.default_rng(21)
    points = grid_points(boxes, [0.5, 1.0, 2.0], rng, 20)
    normals = AXES[rng.integers(0, 5, len(points))]
    image = ref.disc_environment(64, 128, [0.3, 0.2, 0.9], 0.3, inside=[20.0, 15.0, 10.0], outside=[0.3, 0.4, 0.6])
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, outputs=("irradiance", "vector_irradiance"),
                               resolution=K, environment=image)
    for i, (p, n) in enumerate(zip(points, normals)):
        expected = hr.boxes_reference_irradiance(boxes, p, n, image, STRATA)
        np.testing.assert_allclose(res["irradiance"][i], expected, atol=0.02 * expected.max() + 2e-3,
                                   err_msg=f"point {p} normal {n}")


def test_long_room_of_aligned_boxes_thread_invariant():
    """A row of 40 identical boxes along x (every face plane shared by 40 boxes), 200 points on a
    line at the height of their top faces (exactly in that plane), threads 1/2/3 bit-identical, and
    a sample against slab ray casting."""
    boxes = [(np.array([2.0 * i, 0, 0]), np.array([2.0 * i + 1, 1, 1])) for i in range(40)]
    vertices, faces = hr.boxes_mesh(boxes)
    x = np.linspace(-1, 81, 200)
    points = np.stack([x, np.full_like(x, 1.5), np.ones_like(x)], 1)
    normals = np.tile([0.0, -1, 0], (len(points), 1))
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=128)
    sample = np.arange(0, 200, 25)
    expected = [hr.boxes_reference_ao(boxes, points[i], normals[i], STRATA) for i in sample]
    hr.assert_close(points[sample], normals[sample], res["raw_ao"][sample], expected, RAY_TOLERANCE)
