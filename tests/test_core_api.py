"""The API contract: thread-count invariance, progress and cancellation, and bad input."""
import numpy as np
import pytest

from addon.core import Cancelled, Scene
from tests import reference as ref

ALL = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(9)
    return Scene(*ref.merge(ref.random_soup(rng, 300, [0, 0, 0], 1.5, 0.3), ref.uv_sphere(0.5, [0, 0, 0], 32, 16)))


def queries(count, seed=10):
    rng = np.random.default_rng(seed)
    return rng.uniform(-2, 2, (count, 3)), rng.normal(size=(count, 3))


@pytest.mark.parametrize("environment", [None, "map"])
def test_identical_results_for_any_thread_count(scene, environment):
    points, normals = queries(700)
    env = ref.disc_environment(32, 64, [0, 0, 1], 0.4, [5, 4, 3], [0.1, 0.2, 0.3]) if environment else None
    runs = [scene.integrate(points, normals, outputs=ALL, resolution=64, environment=env, threads=t)
            for t in (1, 2, 5)]
    for other in runs[1:]:
        for name in ALL:
            assert np.array_equal(runs[0][name], other[name]), name  # bit for bit


def bumpy_scene_soup(seed=11):
    """About 95,000 triangles: a wrinkled sphere (above the builder's one-thread subtree size of 2^16
    edges and faces, so both trees split their upper levels side by side) and a random soup."""
    rng = np.random.default_rng(seed)
    vertices, faces = ref.uv_sphere(1.0, [0, 0, 0], 320, 150)
    vertices = vertices * (1.0 + 0.05 * np.sin(7 * vertices[:, :1]) * np.cos(5 * vertices[:, 2:]))
    return ref.merge((vertices, faces), ref.random_soup(rng, 800, [0, 0, 0], 1.4, 0.2))


def test_scene_built_on_any_thread_count_gives_identical_results():
    """The build is deterministic and independent of its thread count: the trees' own orders show in
    the contour edges (listed as the dual tree's leaves hold them, unsorted) and the closest hits."""
    vertices, triangles = bumpy_scene_soup()
    assert len(triangles) > 2**16
    rng = np.random.default_rng(12)
    points = rng.uniform(-1.6, 1.6, (150, 3))
    normals = rng.normal(size=(150, 3))
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    runs = []
    for threads in (1, 2, 3):
        with Scene(vertices, triangles, threads=threads) as built:
            run = built.integrate(points, normals, outputs=ALL, resolution=32, threads=2)
            run["info"] = built.info
            for i, point in enumerate(points[:12]):
                run[f"edges{i}"], run[f"changes{i}"] = built.contour_edges(point, normals[i])
            run.update(built.closest_hits(np.repeat(points[:100], 3, axis=0), directions, threads=2))
            runs.append(run)
    assert runs[0]["edges0"].size > 0 and np.isfinite(runs[0]["distance"]).any()
    for other in runs[1:]:
        assert other["info"] == runs[0]["info"]
        for name, value in runs[0].items():
            if name != "info":
                assert np.array_equal(value, other[name]), name  # bit for bit, in the same order


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_scene_refuses_a_bad_thread_count(threads):
    with pytest.raises(ValueError, match="threads"):
        Scene(*ref.uv_sphere(1.0, [0, 0, 0], 8, 4), threads=threads)


def test_progress_reports_and_reaches_the_total(scene):
    points, normals = queries(3000)
    calls = []
    scene.integrate(points, normals, resolution=64, progress=lambda done, total: calls.append((done, total)) or True)
    assert calls[0] == (0, 3000) and calls[-1] == (3000, 3000)
    assert all(b[0] >= a[0] for a, b in zip(calls, calls[1:]))


def test_progress_returning_false_cancels(scene):
    points, normals = queries(20000)
    calls = []

    def stop_after_first_chunk(done, total):
        calls.append(done)
        return done == 0

    with pytest.raises(Cancelled):
        scene.integrate(points, normals, resolution=64, progress=stop_after_first_chunk)
    assert len(calls) == 2 and 0 < calls[1] < 20000


def test_progress_returning_none_continues(scene):
    points, normals = queries(100)
    res = scene.integrate(points, normals, resolution=16, progress=lambda done, total: None)
    assert res["ao"].shape == (100,)


def test_empty_point_set_gives_empty_results(scene):
    res = scene.integrate(np.zeros((0, 3)), np.zeros((0, 3)), outputs=ALL)
    assert res["ao"].shape == (0,) and res["bent_normal"].shape == (0, 3)
    assert res["irradiance"].shape == (0, 3) and res["vector_irradiance"].shape == (0, 3, 3)
    assert res["sh1"].shape == (0, 3, 4)


def test_output_shapes(scene):
    points, normals = queries(5)
    res = scene.integrate(points, normals, outputs=ALL, resolution=16)
    assert set(res) == set(ALL)
    assert res["ao"].shape == (5,) and res["sh1"].shape == (5, 3, 4)
    assert np.all((res["ao"] >= 0) & (res["ao"] <= 1))
    np.testing.assert_allclose(np.linalg.norm(res["bent_normal"], axis=1), 1.0, atol=1e-12)


GOOD_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
GOOD_T = np.array([[0, 1, 2]])


@pytest.mark.parametrize("vertices,triangles,word", [
    (np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), GOOD_T, "vertices"),
    (np.array([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]]), GOOD_T, "vertices"),
    (GOOD_V[:, :2], GOOD_T, "vertices"),
    (np.zeros((0, 3)), np.zeros((0, 3), int), "empty"),
    (GOOD_V, np.zeros((0, 3), int), "triangles is empty"),
    (GOOD_V, np.array([[0, 1, 3]]), "triangles"),
    (GOOD_V, np.array([[0, -1, 2]]), "triangles"),
    (GOOD_V, np.array([[0, 1]]), "triangles"),
    (GOOD_V, np.array([[0.5, 1, 2]]), "triangles"),
    ("not an array", GOOD_T, "vertices"),
])
def test_bad_scene_input_names_the_argument(vertices, triangles, word):
    with pytest.raises(ValueError, match=word):
        Scene(vertices, triangles)


@pytest.mark.parametrize("kwargs,word", [
    (dict(points=[[0, 0, np.nan]]), "points"),
    (dict(points=[[0, 0]]), "points"),
    (dict(normals=[[0, 0, 0]]), "normals"),
    (dict(normals=[[np.inf, 0, 1]]), "normals"),
    (dict(normals=[[0, 0, 1], [0, 0, 1]]), "normals"),
    (dict(outputs=("ao", "caustics")), "outputs"),
    (dict(outputs=()), "outputs"),
    (dict(resolution=1), "resolution"),
    (dict(resolution=100000), "resolution"),
    (dict(resolution=64.0), "resolution"),
    (dict(environment=(1, 2)), "environment"),
    (dict(environment=(1, -2, 3)), "environment"),
    (dict(environment=np.full((4, 8, 3), np.nan)), "environment"),
    (dict(environment=np.zeros((4, 8, 4))), "environment"),
    (dict(threads=0), "threads"),
    (dict(threads=2.5), "threads"),
    (dict(progress="yes"), "progress"),
])
def test_bad_integrate_input_names_the_argument(scene, kwargs, word):
    args = dict(points=[[0, 0, 3]], normals=[[0, 0, 1]], outputs=("ao",), resolution=16)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        scene.integrate(args.pop("points"), args.pop("normals"), **args)


def test_degenerate_faces_are_dropped_and_counted():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [0, 0, 0]], float)
    # a collinear triangle, a repeated index, a zero-area triangle through a duplicate vertex, a real one
    triangles = np.array([[0, 1, 2], [0, 0, 3], [0, 4, 1], [0, 1, 3]])
    scene = Scene(vertices, triangles)
    assert scene.info["faces"] == 1 and scene.info["degenerate_faces"] == 3
    assert scene.info["boundary_edges"] == 3


def test_all_degenerate_scene_is_open_sky():
    scene = Scene(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float), np.array([[0, 1, 2]]))
    assert scene.info["faces"] == 0
    res = scene.integrate([[0, 0, 1]], [[0, 0, 1]], outputs=("ao", "irradiance"))
    assert res["ao"][0] == pytest.approx(1.0) and res["irradiance"][0, 0] == pytest.approx(1.0)


def test_closed_scene_refuses_work(scene):
    closed = Scene(GOOD_V, GOOD_T)
    closed.close()
    with pytest.raises(ValueError, match="closed"):
        closed.integrate([[0, 0, 1]], [[0, 0, 1]])
