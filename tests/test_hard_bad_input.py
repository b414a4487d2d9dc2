"""Hard cases, bad input: NaN and Inf anywhere, zero and extreme normals, extreme coordinates,
empty scenes and point sets, odd array types. The property: a ValueError whose message names the
argument, or a defined, finite result; never a crash, never a silent NaN or Inf.
"""
import math
import warnings

import numpy as np
import pytest

from addon.core import OUTPUTS, Scene
from tests import hard_reference as hr
from tests import reference as ref


@pytest.fixture(scope="module")
def scene():
    return Scene(*ref.merge(ref.box([-1, -1, -1], [1, 1, 1]), ref.quad([-5, -5, -2], [10, 0, 0], [0, 10, 0])))


def points_and_normals(count=40, seed=0):
    rng = np.random.default_rng(seed)
    points = rng.uniform([-3, -3, 1.2], [3, 3, 3], (count, 3))
    return points, hr.random_unit(rng, count)


@pytest.mark.parametrize("argument", ["points", "normals"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("row,column", [(0, 0), (17, 1), (39, 2)])
def test_nan_and_inf_anywhere_in_the_queries(scene, argument, value, row, column):
    """A single NaN, +Inf or -Inf at any row and column of points or normals (40 rows, so it lands
    in a later block of the thread pool too): ValueError naming the argument and the row."""
    points, normals = points_and_normals()
    target = points if argument == "points" else normals
    target[row, column] = value
    with pytest.raises(ValueError, match=rf"{argument}.*row {row}"):
        scene.integrate(points, normals, outputs=OUTPUTS, resolution=16)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [0, 7, 23])
def test_nan_and_inf_anywhere_in_the_vertices(value, where):
    """NaN or Inf in any vertex, referenced or not: ValueError naming the vertices."""
    vertices, faces = ref.box([-1, -1, -1], [1, 1, 1])
    vertices = np.vstack([vertices, np.zeros((20, 3))])
    vertices[where, where % 3] = value
    with pytest.raises(ValueError, match="vertices"):
        Scene(vertices, faces)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_nan_and_inf_in_one_environment_pixel(scene, value):
    """One bad pixel in an otherwise valid map: ValueError naming the environment."""
    env = np.ones((8, 16, 3), np.float32)
    env[5, 11, 2] = value
    points, normals = points_and_normals(4)
    with pytest.raises(ValueError, match="environment"):
        scene.integrate(points, normals, outputs=("irradiance",), environment=env)


def test_zero_normals_anywhere(scene):
    """A zero normal (+0 or -0 components) at any row: ValueError naming the normals and the row."""
    points, normals = points_and_normals()
    for row in (0, 21, 39):
        bad = normals.copy()
        bad[row] = [-0.0, 0.0, -0.0]
        with pytest.raises(ValueError, match=rf"normals.*row {row}"):
            scene.integrate(points, bad, resolution=16)




@pytest.mark.parametrize("scale", [1e-300, 1e-160, 1e-100, 1e-10, 1e10, 1e100, 1e160, 1e300])
def test_normal_length_does_not_matter(scene, scale):
    """'Normals need not be unit length': any finite non-zero length gives the unit normal's
    results within 1e-12 (AO, bent normal, irradiance). Reproduction:
    tests/hard_cases_repro/normal_length_extremes.py."""
    points, normals = points_and_normals(24, seed=3)
    want = scene.integrate(points, normals, outputs=("ao", "bent_normal", "irradiance"), resolution=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        got = scene.integrate(points, normals * scale, outputs=("ao", "bent_normal", "irradiance"), resolution=64)
    for name in ("ao", "bent_normal", "irradiance"):
        np.testing.assert_allclose(got[name], want[name], rtol=0, atol=1e-12, err_msg=name)


def test_huge_uniform_colour_stays_finite(scene):
    """A uniform colour of 1e308 (finite, accepted by the validation): irradiance = colour * AO,
    finite (E / pi <= colour). Reproduction: tests/hard_cases_repro/huge_uniform_colour.py."""
    points, normals = points_and_normals(4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = scene.integrate(points, normals, outputs=("ao", "irradiance"), environment=(1e308, 1.0, 1.0))
    assert np.all(np.isfinite(res["irradiance"]))
    np.testing.assert_allclose(res["irradiance"][:, 0] / 1e308, res["ao"], rtol=1e-12)


@pytest.mark.parametrize("scale", [1e-300, 1e-150, 1e150, 1e300])
def test_extreme_coordinate_scales(scale):
    """A box over a ground quad scaled by 1e-300 .. 1e300 (with points outside and inside): the
    same AO as at unit scale within 1e-12 (the core normalises before any product)."""
    vertices, faces = ref.merge(ref.box([-1, -1, 0], [1, 1, 2]), ref.quad([-5, -5, -0.5], [10, 0, 0], [0, 10, 0]))
    rng = np.random.default_rng(4)
    points = np.vstack([rng.uniform([-3, -3, -0.4], [3, 3, 3], (30, 3)), [[0, 0, 1], [0.5, -0.5, 0.5]]])
    normals = hr.random_unit(rng, len(points))
    want = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=64)["raw_ao"]
    got = hr.integrate_checked(Scene(vertices * scale, faces), points * scale, normals, resolution=64)["raw_ao"]
    hr.assert_close(points, normals, got, want, 1e-12)
    assert np.all(got[-2:] == 0.0)  # the last two points are inside the box


def test_points_extremely_far_from_the_scene(scene):
    """Points 1e150 .. 1e300 away from a unit scene (the scene is a speck): AO = 1 for normals
    away from it, finite for any normal."""
    points = np.array([[1e300, 0, 0], [0, -1e200, 1e200], [1e150, 1e150, 3], [-1e250, 0, 0]])
    normals = np.array([[1.0, 0, 0], [0, -1, 1], [0.3, 0.2, 1], [1.0, 0, 0]])
    res = hr.integrate_checked(scene, points, normals, resolution=64)
    np.testing.assert_allclose(res["raw_ao"][:3], 1.0, atol=1e-12)
    assert 0.999 <= res["raw_ao"][3] <= 1.0 + 1e-12


def test_empty_inputs_have_defined_results(scene):
    """No points: empty results of the documented shapes for every output and environment kind;
    no triangles, or only degenerate ones: ValueError or open sky (AO 1)."""
    env = np.ones((4, 8, 3), np.float32)
    for environment in (None, (1, 2, 3), env):
        res = scene.integrate(np.zeros((0, 3)), np.zeros((0, 3)), outputs=OUTPUTS, environment=environment,
                              roughness=0.5)  # the glossy output's
        assert res["ao"].shape == (0,) and res["vector_irradiance"].shape == (0, 3, 3) and res["sh1"].shape == (0, 3, 4)
    with pytest.raises(ValueError, match="triangles"):
        Scene(np.zeros((3, 3)), np.zeros((0, 3), np.int64))
    with pytest.raises(ValueError, match="vertices"):
        Scene(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    degenerate = Scene(np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]), np.array([[0, 1, 2], [1, 1, 2]]))
    res = hr.integrate_checked(degenerate, [[0, 0, 1]], [[0.2, 0.1, 1]], resolution=16, environment=None)
    assert res["raw_ao"][0] == pytest.approx(1.0, abs=1e-12)


def test_array_layouts_and_dtypes_do_not_matter(scene):
    """float32 input, Fortran order, strided views and Python lists give the float64 C-order
    results (float32 inputs are the float64 values they represent)."""
    points, normals = points_and_normals(30, seed=5)
    points32, normals32 = points.astype(np.float32), normals.astype(np.float32)
    want = scene.integrate(points32.astype(np.float64), normals32.astype(np.float64), outputs=OUTPUTS, resolution=32,
                           roughness=0.5)
    wide_p, wide_n = np.zeros((30, 6)), np.zeros((30, 6))
    wide_p[:, ::2], wide_n[:, ::2] = points32, normals32
    for p, n in ((points32, normals32), (np.asfortranarray(points32), np.asfortranarray(normals32)),
                 (wide_p[:, ::2], wide_n[:, ::2]), (points32.tolist(), normals32.tolist())):
        got = scene.integrate(p, n, outputs=OUTPUTS, resolution=32, roughness=0.5)
        for name in OUTPUTS:
            assert np.array_equal(got[name], want[name]), name


@pytest.mark.parametrize("triangles,word", [
    (np.array([[0, 1, 2**63 + 5]], dtype=np.uint64), "triangles"),
    (np.array([[0, 1, 2**40]]), "triangles"),
    (np.array([[0, 1, np.nan]]), "triangles"),
    (np.array([[True, False, True]]), "triangles"),
    (np.array([[0, 1, 2, 3]]), "triangles"),
])
def test_bad_triangle_arrays_name_the_argument(triangles, word):
    """Out-of-range (including unsigned indices beyond int64), non-integer and mis-shaped triangle
    arrays: ValueError naming the triangles."""
    with pytest.raises(ValueError, match=word):
        Scene(np.eye(3), triangles)


def test_environment_extremes(scene):
    """A 1 x 1 map, an all-black map, and a map at float32's largest value: finite, non-negative,
    and proportional to the map (irradiance / radiance equal for the three constant maps to 1e-6
    relative)."""
    points, normals = points_and_normals(6, seed=6)
    results = []
    for value, shape in ((2.0, (1, 1, 3)), (0.0, (4, 8, 3)), (3e38, (4, 8, 3)), (1.0, (4, 8, 3))):
        env = np.full(shape, value, np.float32)
        res = hr.integrate_checked(scene, points, normals, outputs=("irradiance",), resolution=32, environment=env)
        results.append(res["irradiance"][:, 0] / (value if value else 1.0))
        if value == 0.0:
            assert np.all(res["irradiance"] == 0.0)
    np.testing.assert_allclose(results[0], results[3], rtol=1e-6)
    np.testing.assert_allclose(results[2], results[3], rtol=1e-6)
    assert math.isfinite(float(results[2].sum()))
