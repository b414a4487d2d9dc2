"""Hard cases, grazing geometry: occluders in or within 1e-9 of the tangent plane, edges whose
line passes through the shade point, points on the horizon plane of neighbouring faces, long
thin walls seen edge-on, and normals within 1e-4 degrees of a floor.

References: stratified ray casting (tests/reference.py for triangles, the slab test of
tests/hard_reference.py for boxes; 128^2 rays, AO error ~1e-3: tolerance 4e-3 at K = 256),
Lambert's polygon formula where the geometry is one polygon per direction (tolerance 1e-3), and
closed forms.
"""
import math

import numpy as np
import pytest

from addon.core import Scene
from tests import hard_reference as hr
from tests import reference as ref

K = 256
RAY_TOLERANCE = 4e-3
EXACT_TOLERANCE = 1e-3


@pytest.mark.parametrize("offset", [0.0, 1e-9, -1e-9, 1e-6, -1e-6])
def test_quad_in_or_near_the_tangent_plane(offset):
    """A 4 x 4 quad (both windings) whose plane is the tangent plane of the point (offset 0) or
    1e-9 / 1e-6 above or below it, 1 unit away: it covers (almost) nothing of the hemisphere, so AO
    = Lambert (~1, exactly 1 at offset <= 0), for the normal and tilts of 30 degrees about the
    quad's direction and across it."""
    normals = np.array([[0, 0, 1.0], [math.sin(0.5), 0, math.cos(0.5)], [-math.sin(0.5), 0, math.cos(0.5)],
                        [0, math.sin(0.5), math.cos(0.5)]])
    for flip in (False, True):
        vertices, faces = ref.quad([1.0, -2, offset], [4, 0, 0], [0, 4, 0])
        if flip:
            faces = faces[:, ::-1].copy()
        points = np.zeros((len(normals), 3))
        res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
        expected = [1 - hr.polygon_cosine_fraction(p, n, vertices) for p, n in zip(points, normals)]
        hr.assert_close(points, normals, res["raw_ao"], expected, EXACT_TOLERANCE)


def test_edges_whose_line_passes_through_the_point():
    """Triangles with an edge on a line through the point (the edge projects to a single
    direction): a fan of 8 triangles around the normal line with apex on it (their common edges
    radiate from a point above), and triangles with one edge pointing at the point. AO = ray
    casting."""
    point, normal = np.array([0.0, 0, 0]), np.array([0.0, 0, 1])
    apex = np.array([0.0, 0, 2.0])
    ring = [np.array([math.cos(a), math.sin(a), 1.5]) for a in np.linspace(0, 2 * math.pi, 9)[:-1]]
    fan = [(np.array([apex, ring[i], ring[(i + 1) % 8]]), np.array([[0, 1, 2]])) for i in range(0, 8, 2)]
    # Edges on lines through the origin: from 1 * d to 3 * d.
    pointing = []
    for d in ([1.0, 0.5, 0.8], [-0.7, 0.2, 0.4], [0.1, -1.0, 0.3]):
        d = np.array(d)
        pointing.append((np.array([d, 3 * d, 2 * d + [0.2, 0.3, 0.4]]), np.array([[0, 1, 2]])))
    vertices, faces = ref.merge(*fan, *pointing)
    normals = np.array([normal, [0.3, 0.1, 0.9], [-0.5, 0.4, 0.6], [0.9, 0.4, 0.2]])
    points = np.tile(point, (len(normals), 1))
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [ref.reference_ao(vertices, faces, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_points_on_the_horizon_plane_of_neighbouring_faces():
    """A staircase of boxes: points just above each tread (1e-6), so they are exactly level with
    nothing but 1e-6 below the plane of no other tread, and points exactly in the plane of the next
    tread (beside its riser, outside it). Normals up and tilted toward and away from the stairs. AO
    = slab ray casting."""
    boxes = [(np.array([i * 1.0, 0, -1]), np.array([10.0, 4, i * 0.5])) for i in range(6)]
    vertices, faces = hr.boxes_mesh(boxes)
    points, normals = [], []
    for i in range(5):
        for z, n in ((i * 0.5 + 1e-6, [0, 0, 1]), (i * 0.5 + 1e-6, [0.5, 0, 1]), ((i + 1) * 0.5, [-0.5, 0.2, 1]),
                     ((i + 1) * 0.5, [0, 0, 1])):
            x = i + 0.5 if z < (i + 1) * 0.5 else i + 0.25
            points.append([x, 2.0, z])
            normals.append(n)
    points, normals = np.array(points), np.array(normals, float)
    # Points exactly in a tread's plane but in front of its riser are outside every box.
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [hr.boxes_reference_ao(boxes, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


@pytest.mark.parametrize("thickness", [0.0, 1e-3])
def test_long_thin_wall_seen_edge_on(thickness):
    """A wall 1000 long, 3 high and 0 (one quad) or 1e-3 thick (a box), seen edge-on from points
    in its mid-plane 1 to 10 units beyond its end, normals along the wall, up and across: it
    covers a sliver of solid angle. AO = ray casting of the same geometry."""
    if thickness == 0.0:
        vertices, faces = ref.quad([0.0, 1.0, 0], [0, 1000, 0], [0, 0, 3])
    else:
        vertices, faces = ref.box([-thickness / 2, 1.0, 0], [thickness / 2, 1001.0, 3])
    points = np.array([[0.0, -d, h] for d in (0.0, 1.0, 10.0) for h in (0.5, 1.5, 3.0)])
    normals = np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0], [0.3, 1.0, 0.2]])
    points, normals = np.repeat(points, len(normals), axis=0), np.tile(normals, (len(points), 1))
    keep = ~((points[:, 1] == 0.0) & (normals[:, 1] == 0.0) & (points[:, 2] < 3.0))  # beside the wall's end
    points, normals = points[keep], normals[keep]
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [ref.reference_ao(vertices, faces, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


@pytest.mark.parametrize("tilt_degrees", [89.0, 89.9, 89.9999, 90.0])
def test_normal_grazing_a_floor(tilt_degrees):
    """A point 1e-6 above an 'infinite' floor with the normal tilted almost (or exactly) into the
    floor's plane: AO = (1 + cos t) / 2 -> 1/2, in 8 azimuths, within 2e-4 at K = 512."""
    scene = Scene(*ref.quad([-1e4, -1e4, 0], [2e4, 0, 0], [0, 2e4, 0]))
    t = math.radians(tilt_degrees)
    azimuth = np.radians(np.arange(0, 360, 45) + 7.0)
    normals = np.stack([math.sin(t) * np.cos(azimuth), math.sin(t) * np.sin(azimuth), np.full(8, math.cos(t))], 1)
    points = np.tile([0.3, 0.4, 1e-6], (8, 1))
    res = hr.integrate_checked(scene, points, normals, resolution=512)
    hr.assert_close(points, normals, res["raw_ao"], np.full(8, (1 + math.cos(t)) / 2), 2e-4)
