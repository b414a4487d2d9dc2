"""Hard cases, the isoline sweep: vertices exactly on isolines and on the anchor line v = 0, edges
along isolines, small, odd and large resolutions.

Reference: tests/hard_reference.py isoline_reference_ao, an independent computation with the
core's own discretisation (the same u_i in the same tangent frame) but nothing else shared: along
each half-isoline the directions hitting a triangle form an interval from three linear
inequalities, and the visible stretches are integrated by Gauss-Legendre. It agrees with the core
to ~4e-12 on random scenes (test below), so the tolerance is 1e-9: any W bookkeeping error costs
a stretch of an isoline, i.e. >= 1e-6 for all but sub-micro stretches. Scenes get
isoline_floor() so that no strip is open (the core integrates open strips exactly in u).

At an exact degeneracy (a vertex exactly on u_i or on v = 0) the reference's answer is not
defined by the geometry alone; there the property is continuity: the core's result equals the
limit of the geometry moved by 1e-12..1e-10 in the direction its half-open rules imply (left of
the isoline: 'u_i in [umin, umax)'; below v = 0: '[vmin, vmax) contains 0'), and that limit
matches the reference.
"""
import math

import numpy as np
import pytest

from addon.core import SH_Y00, Scene
from tests import hard_reference as hr
from tests import reference as ref

TOLERANCE = 1e-9


def core_ao(vertices, faces, point, normal, resolution):
    res = hr.integrate_checked(Scene(vertices, faces), [point], [normal], outputs=("ao",), resolution=resolution,
                               threads=(1,))
    return float(res["raw_ao"][0])


def random_setting(seed, sphere=True):
    """A point and normal, a small closed sphere and a few random triangles above it, and the
    isoline floor. Returns (vertices, faces, point, normal, number of occluder vertices)."""
    rng = np.random.default_rng(seed)
    point = rng.uniform(-1, 1, 3)
    normal = hr.random_unit(rng, 1)[0]
    row1 = np.array(hr.core_tangent_frame(normal)[1])
    parts = []
    if sphere:
        parts.append(ref.uv_sphere(0.5, point + 1.4 * normal + 0.4 * row1, segments=10, rings=5))
    parts.append(ref.random_soup(rng, 6, point + 1.2 * normal, 0.8, 0.4))
    occluders = ref.merge(*parts)
    vertices, faces = ref.merge(occluders, hr.isoline_floor(point, normal))
    return vertices, faces, point, normal, len(occluders[0])


@pytest.mark.parametrize("resolution", [2, 3, 5, 8, 17, 64, 256])
def test_isoline_reference_agrees_on_random_scenes(resolution):
    """The reference itself, and the core at small, odd and even K: random soups, a closed sphere
    and the floor, 4 settings, within 1e-9 (measured: 4e-12)."""
    for seed in range(4):
        vertices, faces, point, normal, _ = random_setting(seed)
        expected = hr.isoline_reference_ao(vertices, faces, point, normal, resolution)
        assert core_ao(vertices, faces, point, normal, resolution) == pytest.approx(expected, abs=TOLERANCE), seed


@pytest.mark.parametrize("resolution", [1024, 2048])
def test_large_resolutions(resolution):
    """K = 1024 and 2048 (2048 strips of width 1e-3): same agreement."""
    vertices, faces, point, normal, _ = random_setting(7)
    expected = hr.isoline_reference_ao(vertices, faces, point, normal, resolution)
    assert core_ao(vertices, faces, point, normal, resolution) == pytest.approx(expected, abs=TOLERANCE)


def check_snapped(seed, resolution, targets, shift, against_reference=True):
    vertices, faces, point, normal, occluder_count = random_setting(seed)
    rng = np.random.default_rng(100 + seed)
    snapped, count = hr.snap_vertices(vertices, faces, range(occluder_count), point, normal, resolution, targets, rng)
    assert count >= 5, "the construction should put several vertices exactly on the lines"
    row0, row1, _ = (np.array(r) for r in hr.core_tangent_frame(normal))
    moved = snapped.copy()
    moved[:occluder_count] += shift[0] * row0 + shift[1] * row1
    exact = core_ao(snapped, faces, point, normal, resolution)
    limit = core_ao(moved, faces, point, normal, resolution)
    if against_reference:
        expected = hr.isoline_reference_ao(moved, faces, point, normal, resolution)
        assert limit == pytest.approx(expected, abs=TOLERANCE), "the moved scene against the reference"
    assert exact == pytest.approx(limit, abs=TOLERANCE), \
        f"{count} vertices exactly on the lines: got {exact!r}, limit {limit!r}"


@pytest.mark.parametrize("resolution", [5, 16, 64])
@pytest.mark.parametrize("seed", [0, 1])
def test_vertices_exactly_on_isolines(seed, resolution):
    """Every occluder vertex moved (by ulps) onto the nearest u_i, so chains of contour pieces meet
    on isolines, tips touch them and some edges lie along them (both ends on the same u_i): the
    half-open rule must count each crossing once. Result = its limit from the left (1e-12)."""
    check_snapped(seed, resolution, "u", (-1e-12, 0.0))


@pytest.mark.parametrize("resolution", [5, 16, 64])
@pytest.mark.parametrize("seed", [0, 1])
def test_vertices_exactly_on_the_anchor_line(seed, resolution):
    """Every occluder vertex moved onto v = 0, the line that carries the start depth of every
    isoline: pieces that start, end or turn on it. Result = its limit from below (1e-10)."""
    check_snapped(seed, resolution, "v", (-1e-13, -1e-10))




def test_vertices_exactly_on_isoline_and_anchor_line():
    """Occluder vertices moved onto the points (u_i, 0) where isolines start (random settings 1, 2
    and 5, K = 16). Result = its limit (1e-13 left, 1e-10 below) for every setting. (Snapping in
    two coordinates leaves some edges within ~1e-13 of parallel to an isoline, where the crossing
    is ill-conditioned for any float64 method, so the limit is not compared with the reference.)
    Measured: off by up to 0.12 (whole strips lost).
    Reproduction: tests/hard_cases_repro/vertex_on_isoline_and_anchor_line.py."""
    failures = []
    for seed in (1, 2, 5):
        for resolution in (16,):
            try:
                check_snapped(seed, resolution, "uv", (-1e-13, -1e-10), against_reference=False)
            except AssertionError as error:
                failures.append(f"seed {seed}, K = {resolution}: {str(error).splitlines()[0]}")
    assert not failures, "\n".join(failures)


def test_triangle_tip_exactly_at_an_isoline_start():
    """The minimal case: one triangle whose tip projects exactly onto (u_10, 0) for K = 16 (see
    tests/hard_cases_repro/vertex_on_isoline_and_anchor_line.py for how it was found), normal +z at
    the origin. Result = its limit."""
    vertices = np.array([[0.8553824567755745, 0.9478221398069577, 1.5160323928724206],
                         [0.5237408049251229, 0.34105801450249557, 1.3750000000000002],
                         [1.2993783892552373, 0.2494810644847929, 1.375], [-8, -8, -8], [8, 8, 8]])
    faces = np.array([[0, 1, 2], [3, 3, 4]])
    point, normal = np.zeros(3), np.array([0.0, 0, 1])
    row0, row1, _ = (np.array(r) for r in hr.core_tangent_frame(normal))
    frame_u = hr.octahedral(hr.core_frame_coordinates(hr.core_tangent_frame(normal), [0, 0, 0], 8.0, point,
                                                      vertices[1]))
    assert frame_u == (hr.isoline_u(16)[10], 0.0)
    moved = vertices.copy()
    moved[:3] += -1e-13 * row0 - 1e-10 * row1
    assert core_ao(vertices, faces, point, normal, 16) == pytest.approx(core_ao(moved, faces, point, normal, 16),
                                                                         abs=TOLERANCE)


def test_edge_exactly_along_an_isoline():
    """A quad occluder whose left edge has both ends exactly on u_i (the edge's projection is the
    isoline itself, a piece with du = 0), and whose right edge lies on u_{i+2}: result = the limit
    from the left, and both match the reference."""
    resolution = 16
    rng = np.random.default_rng(4)
    point, normal = np.array([0.3, -0.2, 0.1]), hr.random_unit(rng, 1)[0]
    rows = np.array(hr.core_tangent_frame(normal))
    us = hr.isoline_u(resolution)

    def at(u, v, depth):
        return point + depth * (rows.T @ np.array([u, v, 1 - abs(u) - abs(v)]))

    quad = np.array([at(us[9], 0.05, 1.0), at(us[11], 0.05, 1.0), at(us[11], 0.3, 1.0), at(us[9], 0.3, 1.0)])
    vertices, faces = ref.merge((quad, np.array([[0, 1, 2], [0, 2, 3]])), hr.isoline_floor(point, normal))
    snapped, count = hr.snap_vertices(vertices, faces, range(4), point, normal, resolution, "u", rng)
    assert count == 4
    moved = snapped.copy()
    moved[:4] -= 1e-12 * rows[0]
    exact, limit = (core_ao(v, faces, point, normal, resolution) for v in (snapped, moved))
    assert limit == pytest.approx(hr.isoline_reference_ao(moved, faces, point, normal, resolution), abs=TOLERANCE)
    assert exact == pytest.approx(limit, abs=TOLERANCE)


@pytest.mark.parametrize("resolution", [3, 5, 17, 255, 257])
def test_box_corner_on_the_normal_line_odd_resolution(resolution):
    """Axis-aligned boxes with a corner exactly above the point (normal +z): that vertex projects
    onto the pole (0, 0), which is the start of the middle isoline u = 0 for odd K (u_mid is
    exactly 0.0 for these K). Within 1e-9 of the reference, 20 boxes."""
    rng = np.random.default_rng(resolution)
    normal = np.array([0.0, 0, 1])
    for _ in range(20):
        point = np.round(rng.uniform(-2, 2, 3), 1)
        lo = point + [0, 0, round(rng.uniform(0.3, 2), 2)]
        size = np.round(rng.uniform(0.2, 2, 3), 2) * np.append(rng.choice([-1, 1], 2), 1)
        box = ref.box(np.minimum(lo, lo + size), np.maximum(lo, lo + size))
        vertices, faces = ref.merge(box, hr.isoline_floor(point, normal))
        assert hr.isoline_u(resolution)[resolution // 2] == 0.0
        expected = hr.isoline_reference_ao(vertices, faces, point, normal, resolution)
        assert core_ao(vertices, faces, point, normal, resolution) == pytest.approx(expected, abs=TOLERANCE)




@pytest.mark.parametrize("resolution", [2, 3, 4, 5, 6, 7, 8, 16])
def test_open_sky_is_exact_at_small_resolutions(resolution):
    """Open sky at any K: AO = 1 and solid angle 2 pi to 1e-12 (the strips are integrated exactly,
    DESIGN.md: 'open sky is exact'). Reproduction: tests/hard_cases_repro/open_sky_small_resolution.py."""
    sky = Scene(*ref.quad([-1, -1, -50], [2, 0, 0], [0, 2, 0]))
    points, normals = [[0, 0, 0], [1, 2, 3]], [[0, 0, 1], [0.3, -0.5, 0.8]]
    res = sky.integrate(points, normals, outputs=("vector_irradiance", "sh1"), resolution=resolution)
    np.testing.assert_allclose(hr.raw_ao(res, normals), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["sh1"][:, 0, 0] / SH_Y00, 2 * math.pi, rtol=0, atol=1e-12)


def test_resolution_two_against_the_reference():
    """K = 2 (two strips) under a B-3 rectangle: within 1e-9 of the reference with the same two
    isolines (K = 2 is coarse, not wrong)."""
    point, normal = np.zeros(3), np.array([0.2, 0.1, 1.0]) / math.sqrt(1.05)
    vertices, faces = ref.merge(ref.quad([0, 0, 1], [1, 0, 0], [0, 1, 0]), hr.isoline_floor(point, normal))
    assert core_ao(vertices, faces, point, normal, 2) == pytest.approx(
        hr.isoline_reference_ao(vertices, faces, point, normal, 2), abs=TOLERANCE)
