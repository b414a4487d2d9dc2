"""addon/mesh_checks.py and what the bpy-free layers do with what it finds (no bpy): which triangles
a bake cannot use and why, the scene's precision, and the fallbacks for zero normals and zero scale.
The expected values are closed forms (distances, counts, normals) written out here."""
import math

import numpy as np
import pytest

from addon import mesh_checks as mc
from addon import selected_to_active as s2a
from addon.core import Scene
from addon.shade_points import SurfaceMesh, build_shade_points, normal_matrix
from addon.vertex_samples import corner_shade_points
from tests import reference as ref


def cube_and_ground():
    """A ground quad [-2, 2]^2 at z = 0 and a unit cube over it: vertices and triangles."""
    return ref.merge(ref.quad([-2, -2, 0], [4, 0, 0], [0, 4, 0]), ref.box([-0.5, -0.5, 0.5], [0.5, 0.5, 1.5]))


def test_precision_limit_keeps_the_body_and_drops_a_stray_corner():
    vertices, _ = cube_and_ground()
    for stray in (1e10, 1e30, -3e20):
        limit = mc.precision_limit([np.vstack([vertices, [[stray, 0.0, 0.0]]])])
        # The median vertex of the 12 is at (0, 0, 0.5)-ish; the farthest body vertex is a ground corner.
        centre = np.median(np.vstack([vertices, [[stray, 0, 0]]]), axis=0)
        body = np.abs(vertices - centre).max()
        assert limit.body == pytest.approx(body) and limit.reach == pytest.approx(2.0 ** 24 * body)
        assert limit.beyond(np.array([[stray, 0.0, 0.0]])).tolist() == [True]
        assert not limit.beyond(vertices).any()


@pytest.mark.parametrize("ratio", [1e3, 1e6])
def test_a_huge_ground_under_a_small_model_is_within_precision(ratio):
    """A ground 10^6 times the model's size is part of the scene, not a stray corner."""
    model, _ = ref.box([-0.5, -0.5, 0.0], [0.5, 0.5, 1.0])
    ground = np.array([[-ratio, -ratio, 0], [ratio, -ratio, 0], [ratio, ratio, 0], [-ratio, ratio, 0]], float)
    limit = mc.precision_limit([model, ground])
    assert not limit.beyond(np.vstack([model, ground])).any()


def test_a_compact_scene_far_from_the_origin_is_within_precision():
    vertices, _ = cube_and_ground()
    limit = mc.precision_limit([vertices + 1e7])
    assert not limit.beyond(vertices + 1e7).any()
    assert limit.centre == pytest.approx(tuple(np.median(vertices + 1e7, axis=0)))


def test_precision_limit_ignores_non_finite_vertices_and_handles_degenerate_sets():
    vertices, _ = cube_and_ground()
    with_bad = np.vstack([vertices, [[math.nan, 0, 0], [mc.FLOAT32_MAX, 0, 0], [math.inf, 1, 1]]])
    assert mc.precision_limit([with_bad]) == mc.precision_limit([vertices])
    assert mc.precision_limit([]).reach == math.inf
    assert mc.precision_limit([np.ones((5, 3))]).reach == math.inf   # every vertex at one point


def test_check_triangles_names_each_reason_once_per_triangle():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [math.nan, 0, 0], [mc.FLOAT32_MAX, 0, 0],
                         [1e30, 1e30, 1e30], [2, 2, 0], [3, 3, 0]], float)
    triangles = np.array([[0, 1, 2], [0, 1, 3], [3, 4, 5], [0, 1, 4], [0, 1, 5], [1, 6, 7], [0, 6, 7]])
    limit = mc.precision_limit([vertices])
    check = mc.check_triangles(vertices, triangles, limit)
    assert check.usable.tolist() == [True, False, False, False, False, True, True]
    assert check.reasons[mc.NAN] == 2 and check.reasons[mc.INFINITE] == 1
    far = [reason for reason in check.reasons if "beyond float precision" in reason]
    assert len(far) == 1 and check.reasons[far[0]] == 1 and "1e+30" in far[0]
    # Triangle [1, 6, 7] has corners (1,0,0), (2,2,0), (3,3,0): area; [0, 6, 7] is collinear.
    with_area = mc.check_triangles(vertices, triangles, limit, need_area=True)
    assert with_area.usable.tolist() == [True, False, False, False, False, True, False]
    assert with_area.reasons[mc.NO_AREA] == 1 and with_area.left_out == 5


def test_zero_area_is_to_float32_rounding_and_survives_rotation():
    angle = 0.7
    turn = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]])
    collinear = np.array([[[0, 0, 0], [1, 1, 1], [3, 3, 3]]], float) @ turn.T * 1e5 + 1e3
    # Corners put on a line and stored in float32, as Blender does: off the line by a rounding unit.
    on_line = np.array([[0.1, 0.2, 0.3], [0.9, -0.7, 0.4]])
    stored = np.vstack([on_line, [0.7 * on_line[0] + 0.3 * on_line[1]]]).astype(np.float32).astype(float)
    sliver = np.array([[[0, 0, 0], [1, 0, 0], [0.5, 1e-5, 0]]], float)     # height 1e-5: 168 rounding units
    tiny = np.array([[[0, 0, 0], [1e-6, 0, 0], [0.5e-6, 1e-13, 0]]], float)  # height below one unit
    assert mc.zero_area(collinear).tolist() == [True]
    assert mc.zero_area(stored[None]).tolist() == [True]
    assert mc.zero_area(sliver).tolist() == [False]
    assert mc.zero_area(tiny).tolist() == [True]


def test_defect_lines_and_instances():
    defects = {}
    usable = np.array([True, False, False, True])
    check = mc.TriangleCheck(usable, {mc.NAN: 2})
    mc.merge_defect(defects, "Cube", "occluder", check)
    mc.merge_defect(defects, "Cube", "occluder", check)
    mc.merge_defect(defects, "Clean", "occluder", mc.TriangleCheck(np.ones(4, bool)))
    assert list(defects) == [("Cube", "occluder")]
    defect = defects[("Cube", "occluder")]
    assert (defect.left_out, defect.triangles, defect.instances) == (4, 8, 2)
    assert defect.line() == ("'Cube': 4 of 8 triangles left out of the occluders (in 2 instances): 4 with NaN "
                             "coordinates")
    assert defect.as_dict()["reasons"] == {mc.NAN: 4}


def test_finite_positions_and_normals():
    positions = np.array([[1.0, 2, 3], [math.nan, 0, 0], [4, 5, 6]])
    fixed = mc.finite_positions(positions, mc.finite_vertices(positions))
    assert fixed.tolist() == [[1, 2, 3], [1, 2, 3], [4, 5, 6]]
    normals = np.array([[0, 0, 1.0], [math.nan, 1, 0], [math.inf, 0, 0]])
    assert mc.finite_normals(normals).tolist() == [[0, 0, 1], [0, 0, 0], [0, 0, 0]]


# --------------------------------------------------------------------------- what the layers do with it

def fan():
    """Two triangles of a square in z = 0, each with its own corners; normals +z."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    triangles = np.array([[0, 1, 2], [0, 2, 3]])
    return positions, triangles, np.arange(6).reshape(2, 3), np.tile([0.0, 0.0, 1.0], (6, 1))


def test_unusable_triangles_hold_no_corner_sample():
    positions, triangles, loops, normals = fan()
    mesh = SurfaceMesh(positions, triangles, loops, normals, triangle_usable=np.array([True, False]))
    points = corner_shade_points(mesh)
    assert sorted(points.triangle.tolist()) == [0, 0, 0] and sorted(points.target.tolist()) == [0, 1, 2]
    assert mesh.usable_subset().tolist() == [0] and mesh.usable_subset(np.array([1])).tolist() == []
    assert SurfaceMesh(positions, triangles, loops, normals, triangle_usable=np.ones(2, bool)).triangle_usable is None


def test_zero_shading_normals_take_the_face_normal():
    """Cycles: a smooth normal that interpolates to zero is replaced by the geometric normal."""
    positions, triangles, loops, _ = fan()
    mesh = SurfaceMesh(positions, triangles, loops, np.zeros((6, 3)))
    points = build_shade_points(mesh, np.array([0, 1]), np.full((2, 3), 1 / 3), np.array([0, 1]))
    np.testing.assert_array_equal(points.normal, [[0, 0, 1], [0, 0, 1]])


def test_zero_scale_normals_turn_to_the_flattened_axis():
    """inverse(diag(1, 1, 0) + 1e-8 I)^T maps (a, b, c) to (a, b, 1e8 c): the limit of a flattening."""
    normals = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [1.0, 0.0, 0.0]])
    turned = normals @ normal_matrix(np.diag([1.0, 1.0, 0.0]))
    unit = turned / np.linalg.norm(turned, axis=1, keepdims=True)
    np.testing.assert_allclose(unit, [[0, 0, 1], [0.6 / math.hypot(0.6, 0.8e8), 0, 0.8e8 / math.hypot(0.6, 0.8e8)],
                                      [1, 0, 0]], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(normal_matrix(np.diag([2.0, 4.0, 0.5])), np.diag([0.5, 0.25, 2.0]))
    positions, triangles, loops, up = fan()
    flat = SurfaceMesh.from_object_space(positions, triangles, loops, up, np.diag([1.0, 0.0, 1.0, 1.0]))
    assert np.all(np.isfinite(flat.loop_normals))


def test_extrusion_rays_where_smooth_normals_cancel_follow_the_face():
    """A flap: vertex normals zero (two back-to-back faces), polygon normal +z or, where that is zero
    too, the triangle's winding normal."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    for polygon_normal in ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0]):
        cage = s2a.CageMesh(positions, np.zeros((3, 3)), np.array([[0, 1, 2]]), np.array([0]),
                            np.array([polygon_normal]), np.array([True]), np.eye(4))
        origins, directions = s2a.extrusion_rays(cage, np.array([0]), np.array([[0.2, 0.3, 0.5]]), 0.25)
        np.testing.assert_allclose(origins, [[0.3, 0.5, 0.25]])
        np.testing.assert_allclose(directions, [[0, 0, -1]])


def test_rays_without_direction_or_origin_miss():
    vertices, triangles = ref.quad([-1, -1, 0], [2, 0, 0], [0, 2, 0])
    with Scene(vertices, triangles) as scene:
        hits = s2a.cast(scene, np.array([0, 2]), np.array([[0, 0, 1.0], [0, 0, 1], [math.nan, 0, 1], [0, 0, 1]]),
                        np.array([[0, 0, -1.0], [0, 0, 0], [0, 0, -1], [math.inf, 0, -1]]))
    assert hits.source.tolist() == [0, -1, -1, -1] and hits.misses == 3
    assert hits.distance[0] == pytest.approx(1.0)


def test_coincident_and_wound_triangles():
    """Duplicates in any corner order and winding are coincident, a hair's difference is not; a
    smooth triangle whose corner normals point against its winding is wound against them."""
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    triangles = np.stack([base, base[[1, 2, 0]], base[::-1], base + [0, 0, 1e-12], base + [5, 0, 0]])
    assert mc.coincident_triangles(triangles).tolist() == [True, True, True, False, False]
    up = np.tile([0.0, 0.0, 1.0], (5, 3, 1))
    assert mc.wound_against_normals(triangles, up, np.ones(5, bool)).tolist() == [False, False, True, False, False]
    assert mc.wound_against_normals(triangles, up, np.zeros(5, bool)).tolist() == [False] * 5   # flat: own normal
    assert mc.wound_against_normals(triangles, up, np.ones(5, bool), mirrored=True).tolist() == [True, True, False,
                                                                                                 True, True]


def test_coincident_triangles_agree_with_comparing_every_pair():
    """The search finds exactly the triangles a brute-force comparison of every pair's corner
    sets finds: duplicates in any order and winding, -0 and +0 alike, NaN never equal, near misses not."""
    rng = np.random.default_rng(5)
    vertices = rng.integers(-2, 3, size=(9, 3)).astype(float)   # few distinct values: many equal corners
    triangles = vertices[rng.integers(0, len(vertices), size=(160, 3))]
    triangles[:12] = triangles[20:32][:, [2, 0, 1]]
    triangles[40, 0] = triangles[41, 0] = [0.0, 1.0, -1.0]
    triangles[40, 0, 0], triangles[41] = -0.0, triangles[40] * [[1.0], [1.0], [1.0]] + 0.0
    triangles[50:52] = triangles[60]
    triangles[50, 1, 2] = np.nan
    triangles[70] = triangles[71] + [0, 0, 1e-15]
    keys = [sorted(map(tuple, t)) for t in triangles.tolist()]
    expected = [any(j != i and keys[j] == keys[i] for j in range(len(keys))) for i in range(len(keys))]
    assert sum(expected) > 20
    assert mc.coincident_triangles(triangles).tolist() == expected
    # The same triangles as indices into shared vertices, some positions held by several vertices.
    positions, corners = np.unique(triangles.reshape(-1, 3), axis=0, return_inverse=True)
    positions = np.concatenate([positions, positions[:4]])
    corners = corners.reshape(-1, 3)
    corners[corners < 4] += rng.integers(0, 2, size=np.count_nonzero(corners < 4)) * (len(positions) - 4)
    assert mc.coincident_among(positions, corners).tolist() == expected


def test_leaning_normals_and_the_notes():
    """A smooth triangle in z = 0 with a corner normal turned 70 degrees leans, one turned 50 does not;
    a flat one never does; the notes count each kind once."""
    face = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float).repeat(3, axis=0)
    normals = np.tile([0.0, 0.0, 1.0], (3, 3, 1))
    normals[0, 1] = [math.sin(math.radians(70)), 0, math.cos(math.radians(70))]
    normals[1, 1] = [math.sin(math.radians(50)), 0, math.cos(math.radians(50))]
    normals[2, 1] = normals[0, 1]
    smooth = np.array([True, True, False])
    assert mc.leaning_normals(face, normals, smooth).tolist() == [True, False, False]
    notes = mc.shading_notes("Fin", face[0], np.array([[0, 1, 2]] * 3), normals.reshape(-1, 3),
                             np.arange(9).reshape(3, 3), smooth)
    assert len(notes) == 2 and "'Fin': 1 of 2 smooth triangles have corner normals leaning" in notes[0]
    assert "'Fin': 3 triangles lie exactly on another" in notes[1]


@pytest.mark.parametrize("mirrored", [False, True])
def test_shading_notes_of_shared_normals_count_as_per_corner(mirrored):
    """Normals per vertex (fewer rows than corners: made unit once, then gathered) give the notes
    the same normals copied to every corner give, and the counts the per-triangle checks give:
    with zero normals, normals of any length, triangles wound against them and leaning ones."""
    rng = np.random.default_rng(11)
    positions = rng.normal(size=(40, 3))
    triangles = np.stack([rng.choice(40, 3, replace=False) for _ in range(300)])
    normals = rng.normal(size=(40, 3)) * rng.uniform(1e-3, 1e3, size=(40, 1))
    normals[::7] = 0.0
    smooth = rng.random(300) < 0.8
    corner_normals = normals[triangles]
    wound = mc.wound_against_normals(positions[triangles], corner_normals, smooth, mirrored)
    leaning = mc.leaning_normals(positions[triangles], corner_normals, smooth, mirrored)
    assert 20 < wound.sum() < 280 and 20 < leaning.sum() < 280
    shared = mc.shading_notes("Shared", positions, triangles, normals, triangles, smooth, mirrored)
    per_corner = mc.shading_notes("Shared", positions, triangles, corner_normals.reshape(-1, 3),
                                  np.arange(900).reshape(300, 3), smooth, mirrored)
    assert shared == per_corner
    total = int(smooth.sum())
    assert shared[:2] == [mc.wound_note("Shared", int(wound.sum()), total),
                          mc.leaning_note("Shared", int(leaning.sum()), total)]


def testunit_normals_gathered_are_the_bits_of_gathered_normals_made_unit():
    """Each row made unit on its own: the same bits before or after gathering, zero rows zero."""
    rng = np.random.default_rng(12)
    normals = rng.normal(size=(50, 3)) * rng.uniform(1e-30, 1e30, size=(50, 1))
    normals[::9] = 0.0
    corners = rng.integers(0, 50, size=(200, 3))
    gathered = mc.unit_normals(normals)[corners]
    assert np.array_equal(gathered.view(np.uint64), mc.unit_normals(normals[corners]).view(np.uint64))
    assert not gathered[corners[:, 0] % 9 == 0, 0].any()
