"""Hard cases, the absolute anchor of the depth complexity W: one watertight ray per point along a
candidate direction on the line v = 0 (tangent frame; a fixed world frame for textured
environments), skipped when a contour crosses v = 0 within 1e-9 of it or when the ray is
ambiguous (through an edge or vertex).

Geometry is aimed at the candidates with the core's frame formulas (tests/hard_reference.py);
expected values come from stratified ray casting (256^2 rays, error ~3e-4; tolerance 3e-3 at
K = 128) or Lambert's formula.
"""

import numpy as np
import pytest

from addon.core import Scene
from tests import hard_reference as hr
from tests import reference as ref

K = 128
RAY_TOLERANCE = 3e-3
POINT = np.array([0.2, -0.1, 0.3])
NORMAL = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])


def frame_rows(normal=NORMAL):
    return np.array(hr.core_tangent_frame(normal))


def roof(rows, height=1.0, half=3.0, diagonal_in_anchor_plane=False):
    """A square roof above POINT; optionally triangulated so that its diagonal lies in the plane
    of the anchor line (spanned by the normal and the frame's x axis)."""
    c = POINT + height * rows[2]
    if diagonal_in_anchor_plane:
        vertices = np.array([c - half * rows[0], c - half * rows[1], c + half * rows[0], c + half * rows[1]])
        return vertices, np.array([[0, 1, 2], [0, 2, 3]])
    return ref.quad(c - half * rows[0] - half * rows[1], 2 * half * rows[0], 2 * half * rows[1])


def sliver_at_candidate(rows, candidate, distance=0.5, half=0.01):
    """A thin triangle with an edge crossing v = 0 at u = candidate (to rounding)."""
    m = rows.T @ np.array([candidate, 0.0, 1 - abs(candidate)])
    return (POINT + distance * np.array([m - half * rows[1], m + half * rows[1], m + half * rows[1] + 2e-3 * rows[0]]),
            np.array([[0, 1, 2]]))


@pytest.mark.parametrize("blocked", [1, 4, 7])
def test_some_candidates_blocked_falls_through_to_the_next(blocked):
    """A roof over the point and slivers whose edges cross the anchor line exactly at the first 1,
    4 or 7 candidates: the next clear candidate anchors W, AO = ray casting."""
    rows = frame_rows()
    vertices, faces = ref.merge(roof(rows), *[sliver_at_candidate(rows, c) for c in hr.ANCHOR_CANDIDATES[:blocked]])
    res = hr.integrate_checked(Scene(vertices, faces), [POINT], [NORMAL], resolution=K, return_stats=True)
    assert res["stats"]["inconsistent"][0] == 0
    assert res["raw_ao"][0] == pytest.approx(ref.reference_ao(vertices, faces, POINT, NORMAL, 256), abs=RAY_TOLERANCE)


def test_all_candidates_blocked():
    """Slivers at all eight candidates under a roof: W must still be anchored (AO = ray casting,
    0.083). Got 0.917. Reproduction: tests/hard_cases_repro/anchor_candidates_blocked.py."""
    rows = frame_rows()
    vertices, faces = ref.merge(roof(rows), *[sliver_at_candidate(rows, c) for c in hr.ANCHOR_CANDIDATES])
    res = hr.integrate_checked(Scene(vertices, faces), [POINT], [NORMAL], resolution=K)
    assert res["raw_ao"][0] == pytest.approx(ref.reference_ao(vertices, faces, POINT, NORMAL, 256), abs=RAY_TOLERANCE)


def test_all_anchor_rays_through_an_interior_edge():
    """A roof whose diagonal (an interior edge, no contour) lies in the anchor plane, so every
    candidate ray passes through it: AO = ray casting (0.153). Got 0.847.
    Reproduction: tests/hard_cases_repro/anchor_all_ambiguous.py."""
    rows = frame_rows()
    vertices, faces = roof(rows, diagonal_in_anchor_plane=True)
    res = hr.integrate_checked(Scene(vertices, faces), [POINT], [NORMAL], resolution=K)
    assert res["raw_ao"][0] == pytest.approx(ref.reference_ao(vertices, faces, POINT, NORMAL, 256), abs=RAY_TOLERANCE)


def test_textured_all_anchor_rays_through_an_interior_edge():
    """The same trap in the world frame (textured environment): a roof above the point whose
    diagonal lies in the plane of the world frame's anchor line through the point. Constant map
    of radiance 1: irradiance = AO of the roof = ray casting."""
    rows = np.array(hr.core_world_frame())
    # The world anchor directions lie in the plane spanned by rows[0] and rows[2]; put the roof
    # across rows[2] (above the point when rows[2] is near +z: it is (-0.55, 0.23, 0.81)).
    c = POINT + 1.0 * rows[2]
    vertices = np.array([c - 3 * rows[0], c - 3 * rows[1], c + 3 * rows[0], c + 3 * rows[1]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    normal = rows[2]
    env = np.ones((16, 32, 3), np.float32)
    res = hr.integrate_checked(Scene(vertices, faces), [POINT], [normal], outputs=("irradiance",), resolution=K,
                               environment=env)
    assert res["irradiance"][0, 0] == pytest.approx(ref.reference_ao(vertices, faces, POINT, normal, 256),
                                                    abs=RAY_TOLERANCE)


@pytest.mark.parametrize("where", ["vertex", "edge", "grid vertex", "grid edge"])
def test_normal_ray_exactly_through_a_vertex_or_edge(where):
    """Axis-aligned geometry directly above the point, normal +z, so the normal direction (the
    pole of the tangent frame, not an anchor candidate) passes exactly through a box vertex, a box
    edge, a vertex or an edge of a 4 x 4 triangulated roof. Also at odd K, where u = 0 is an
    isoline. AO = Lambert's sum (roof) or ray casting (box)."""
    point = np.array([1.0, 2.0, 0.0])
    normal = np.array([0.0, 0, 1])
    if where in ("vertex", "edge"):
        lo = point + ([0, 0, 1] if where == "vertex" else [-0.5, 0, 1])
        vertices, faces = ref.box(lo, lo + [1.0, 1.0, 0.5])
        expected = ref.reference_ao(vertices, faces, point, normal, 256)
        tolerance = RAY_TOLERANCE
    else:
        xs = np.arange(5) - 2.0 + (0.0 if where == "grid vertex" else 0.5)
        quads = [ref.quad(point + [x, y, 1.0], [1, 0, 0], [0, 1, 0]) for x in xs[:-1] for y in np.arange(4) - 2.0]
        vertices, faces = ref.merge(*quads)
        expected = 1 - hr.mesh_cosine_fraction(point, normal, vertices, faces)
        tolerance = 1e-3
    scene = Scene(vertices, faces)
    for resolution in (K, K + 1):
        res = hr.integrate_checked(scene, [point], [normal], resolution=resolution)
        assert res["raw_ao"][0] == pytest.approx(expected, abs=tolerance), resolution
