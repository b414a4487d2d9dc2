"""The dual-space BVH returns exactly the contour set of a brute-force scan of every edge."""
import numpy as np
import pytest

from addon.core import Scene
from tests import reference as ref


def core_contours(scene, point, normal=None, brute_force=False):
    pairs, changes = scene.contour_edges(point, normal, brute_force=brute_force)
    return {(int(a), int(b)): int(c) for (a, b), c in zip(pairs, changes)}


def meshes(models_dir=None):
    rng = np.random.default_rng(3)
    yield "sphere", ref.uv_sphere(1.0, [0, 0, 0], 48, 24)
    yield "soup", ref.random_soup(rng, 200, [0, 0, 0], 1.0, 0.3)
    yield "boxes", ref.merge(ref.box([-1, -1, -1], [0, 0, 0]), ref.box([0.2, -0.5, 0], [1, 1, 0.5], inward=True),
                             ref.quad([-1, 0.5, -1], [2, 0, 0], [0, 0, 2]))


@pytest.mark.parametrize("name,mesh", list(meshes()), ids=lambda x: x if isinstance(x, str) else "")
def test_bvh_contours_equal_brute_force(name, mesh):
    vertices, faces = mesh
    scene = Scene(vertices, faces)
    brute_force = ref.BruteForceContours(vertices, faces)
    rng = np.random.default_rng(11)
    for _ in range(100):
        p = rng.uniform(-2, 2, 3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        expected_all = brute_force(p)
        assert core_contours(scene, p) == expected_all
        assert core_contours(scene, p, brute_force=True) == expected_all
        expected_half = brute_force(p, n)
        assert core_contours(scene, p, n) == expected_half


def test_bvh_contours_on_a_real_mesh(models_dir):
    vertices, faces = ref.load_obj(models_dir / "teapot.obj")
    scene = Scene(vertices, faces)
    assert scene.info["welded_vertices"] < len(vertices)  # the file repeats vertices along its seams
    brute_force = ref.BruteForceContours(vertices, faces)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    rng = np.random.default_rng(12)
    for _ in range(100):
        p = rng.uniform(lo - 1, hi + 1)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        assert core_contours(scene, p) == brute_force(p)
        assert core_contours(scene, p, n) == brute_force(p, n)


def test_ray_crossings_count_every_layer():
    # Three nested boxes: a ray from the centre crosses each once.
    scene = Scene(*ref.merge(ref.box([-1, -1, -1], [1, 1, 1]), ref.box([-2, -2, -2], [2, 2, 2], inward=True),
                             ref.box([-3, -3, -3], [3, 3, 3])))
    count, ambiguous = scene.count_ray_crossings([0.1, 0.2, 0.3], [0.3, 0.5, 0.8])
    assert (count, ambiguous) == (3, False)
    # Straight through a shared edge of two faces: flagged, so the integrator tries another anchor.
    count, ambiguous = scene.count_ray_crossings([0, 0, 0], [1, 1, 0.3])
    assert ambiguous
