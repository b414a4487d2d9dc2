"""Hard cases, contact: faces resting on open and closed surfaces, faces flush against walls and
boxes, coplanar faces of either orientation, gaps down to rounding and slight interpenetration,
and points exactly on faces and edges far from the origin.

The rule (native/src/surface_point.h): a point in the interior of one face that another face also
touches (within the rounding of the inputs), or one whose touching faces share no vertex, lies
where two surfaces meet; a ray from it meets the other surface at t = 0, as Cycles' rays do, so
it is fully occluded and every output is 0 (bent normal: the normal). A point on one face, or on
the edges and vertices its faces share, is taken at the limit from the side its normal points to.

What Cycles does (bpy 5.0.1, CPU; baked live by the tests at the end of this file, AO of the
texels of the face in question):
- exact contact, every face that rests on another surface, at 256 spp: 0.0000 (a cube on an open
  floor, on a closed slab, on another cube; a cube face flush against a wall; a quad lying face
  down on a floor, and face up on it, i.e. coplanar faces of either orientation; the floor under
  the cube and the wall behind it too; the corners of a vertex bake on those faces);
- a cube 1e-7 above the floor: 0.0000; 1e-7 sunk into the open floor: 1.0000 (its bottom is
  below the floor and sees the open space under it);
- the cube on the floor turned by 0.37 rad, so that the contact is no longer exact in float32:
  noise, 0.14 in the mean over its bottom, 0.02 to 0.27 per texel at 64 spp (each ray's t = 0 hit
  is decided by rounding). Cycles has no answer there; such cases are checked for invariance
  under translation and scale instead.

References: the rule itself for points where surfaces meet (every output exactly 0, which is what
Cycles bakes), ray casting (tests/reference.py, 128^2 stratified rays: tolerance 4e-3 at K = 256)
for points off every other surface, closed forms for open planes, the scene at the origin for
the same scene far from it, and live Cycles bakes.
"""
import math

import numpy as np
import pytest

from addon.core import Scene
from addon.lights import PointLight
from tests import hard_reference as hr
from tests import reference as ref

K = 256
RAY_TOLERANCE = 4e-3
STRATA = 128
OUTPUTS = ("ao", "irradiance", "vector_irradiance", "sh1")


def floor():
    return ref.quad([-5, -5, 0], [10, 0, 0], [0, 10, 0])


# name -> (scene, [(region lo, region hi, normal)] of contact points, [(lo, hi, normal)] of points
# on the same faces off every other surface). Regions are axis-aligned rectangles (lo == hi on
# the face's axis) sampled uniformly.
CONFIGURATIONS = {
    "cube on an open floor": (
        ref.merge(floor(), ref.box([-1, -1, 0], [1, 1, 2])),
        [([-1, -1, 0], [1, 1, 0], [0, 0, -1]), ([-1, -1, 0], [1, 1, 0], [0, 0, 1])],
        [([1, -1, 1e-3], [1, 1, 2], [1, 0, 0]), ([1.001, -3, 0], [4, 3, 0], [0, 0, 1])]),
    "cube on a closed slab": (
        ref.merge(ref.box([-5, -5, -1], [5, 5, 0]), ref.box([-1, -1, 0], [1, 1, 2])),
        [([-1, -1, 0], [1, 1, 0], [0, 0, -1]), ([-1, -1, 0], [1, 1, 0], [0, 0, 1])],
        [([-1, -1, 1e-3], [-1, 1, 2], [-1, 0, 0]), ([-4, -4, 0], [-1.001, 4, 0], [0, 0, 1])]),
    "cube on a cube, overhanging": (
        ref.merge(ref.box([-2, -2, 0], [1, 1, 2]), ref.box([0, 0, 2], [2, 2, 3])),
        [([0, 0, 2], [1, 1, 2], [0, 0, -1]), ([0, 0, 2], [1, 1, 2], [0, 0, 1])],
        [([1.001, 0, 2], [2, 2, 2], [0, 0, -1]), ([-2, -2, 2], [-0.001, 1, 2], [0, 0, 1])]),
    "cube flush against a wall": (
        ref.merge(ref.quad([-1, -5, 0], [0, 10, 0], [0, 0, 6]), ref.box([-1, -1, 1], [1, 1, 3])),
        [([-1, -1, 1], [-1, 1, 3], [-1, 0, 0]), ([-1, -1, 1], [-1, 1, 3], [1, 0, 0])],
        [([-1, -4, 0.5], [-1, -1.001, 5], [1, 0, 0]), ([-1, -1, 3], [1, 1, 3], [0, 0, 1])]),
    "box flush against a box": (
        ref.merge(ref.box([-2, -1, 0], [0, 1, 1]), ref.box([0, -0.5, 0.5], [1, 0.5, 2])),
        [([0, -0.5, 0.5], [0, 0.5, 1], [1, 0, 0]), ([0, -0.5, 0.5], [0, 0.5, 1], [-1, 0, 0])],
        [([0, -1, 0], [0, 1, 0.499], [1, 0, 0]), ([0, -0.5, 1.001], [0, 0.5, 2], [-1, 0, 0])]),
    "quad face down on a floor": (
        ref.merge(floor(), ref.quad([-1, -1, 0], [0, 2, 0], [2, 0, 0])),
        [([-1, -1, 0], [1, 1, 0], [0, 0, -1]), ([-1, -1, 0], [1, 1, 0], [0, 0, 1])],
        [([1.001, -3, 0], [4, 3, 0], [0, 0, 1])]),
    "quad face up on a floor": (
        ref.merge(floor(), ref.quad([-1, -1, 0], [2, 0, 0], [0, 2, 0])),
        [([-1, -1, 0], [1, 1, 0], [0, 0, 1])],
        [([-4, -4, 0], [-1.001, 4, 0], [0, 0, 1])]),
}


def sample(rng, region, count):
    lo, hi, normal = (np.asarray(x, float) for x in region)
    return lo + rng.random((count, 3)) * (hi - lo), np.tile(normal, (count, 1))


def tilted(rng, normals, amount=0.5):
    """Normals tilted at random, kept on the side of the given ones."""
    out = normals + amount * hr.random_unit(rng, len(normals))
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def assert_fully_occluded(res, normals, label):
    for name in OUTPUTS:
        assert not np.any(res[name]), f"{label}: {name} is not 0 where two surfaces meet"
    unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    np.testing.assert_allclose(res["bent_normal"], unit, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(res["stats"]["moved_off_face"], 2)


@pytest.mark.parametrize("name", list(CONFIGURATIONS))
def test_faces_where_two_surfaces_meet_are_fully_occluded(name):
    """Points on every face that rests on or against another surface (and on that surface under
    it), with the face's normal and with normals tilted at random: every output is exactly 0, in
    a uniform and in a textured world (as Cycles bakes such faces: 0.0000)."""
    (vertices, faces), contact, _ = CONFIGURATIONS[name]
    rng = np.random.default_rng(len(name))
    scene = Scene(vertices, faces)
    env = ref.disc_environment(16, 32, [0.2, 0.3, 1.0], 0.5, [6.0, 5.0, 4.0], [0.5, 0.6, 0.7])
    for region in contact:
        points, normals = sample(rng, region, 12)
        for n in (normals, tilted(rng, normals)):
            res = hr.integrate_checked(scene, points, n, resolution=64, return_stats=True)
            assert_fully_occluded(res, n, name)
            res = hr.integrate_checked(scene, points, n, outputs=("irradiance", "sh1", "bent_normal"),
                                       resolution=64, environment=env, threads=(1, 2), return_stats=True)
            for output in ("irradiance", "sh1"):
                assert not np.any(res[output]), f"{name}: textured {output} is not 0 where two surfaces meet"


@pytest.mark.parametrize("name", list(CONFIGURATIONS))
def test_the_same_faces_off_the_contact_match_ray_casting(name):
    """Points on the same faces (and on the supporting surface) away from the contact, down to
    1e-3 from it, normals tilted at random: AO = ray casting at the limit from the normal's side
    (the point moved 1e-9 off its face)."""
    (vertices, faces), _, free = CONFIGURATIONS[name]
    rng = np.random.default_rng(7 * len(name))
    scene = Scene(vertices, faces)
    for region in free:
        points, face_normals = sample(rng, region, 10)
        normals = tilted(rng, face_normals, 0.3)
        res = hr.integrate_checked(scene, points, normals, resolution=K, return_stats=True)
        np.testing.assert_array_equal(res["stats"]["moved_off_face"], 1)
        limit = points + 1e-9 * face_normals
        expected = [ref.reference_ao(vertices, faces, p, n, STRATA) for p, n in zip(limit, normals)]
        hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_edges_and_corners_of_a_resting_face_are_fully_occluded():
    """A cube resting on the open floor: points exactly on its bottom edges and corners (inside the
    floor), with the bottom's normal, a side's normal and the corner's diagonal: 0, like the
    bottom face (a ray from them meets the floor at t = 0). Its top edges and corners, exactly on
    them, with smooth normals: the limit from outside (ray casting at the point moved 1e-9 out)."""
    vertices, faces = ref.merge(floor(), ref.box([-1, -1, 0], [1, 1, 2]))
    scene = Scene(vertices, faces)
    rng = np.random.default_rng(3)
    t = rng.uniform(-1, 1, 6)
    bottom = np.array([[-1, t[0], 0], [1, t[1], 0], [t[2], -1, 0], [t[3], 1, 0], [-1, -1, 0], [1, 1, 0]], float)
    for normals in (np.tile([0, 0, -1.0], (6, 1)), np.sign(bottom) * [1, 1, 0] + [0, 0, 1e-3], bottom - [0, 0, 1]):
        res = hr.integrate_checked(scene, bottom, normals, resolution=64, return_stats=True)
        assert_fully_occluded(res, normals, "bottom edge")
    top = np.array([[-1, t[4], 2], [t[5], 1, 2], [1, 1, 2], [-1, -1, 2], [1, -1, 1.5]], float)
    normals = top - [0, 0, 1]
    res = hr.integrate_checked(scene, top, normals, resolution=K, return_stats=True)
    np.testing.assert_array_equal(res["stats"]["moved_off_face"], 1)
    outward = top + 1e-9 * (top - [0, 0, 1])
    expected = [ref.reference_ao(vertices, faces, p, n, STRATA) for p, n in zip(outward, normals)]
    hr.assert_close(top, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_contact_flags_alone_are_the_counters_moved_off_face():
    """``return_contact`` gives each point's contact flag without the work counters (which make the
    core count every contour edge): what the counters' moved_off_face says, and what the points
    are by construction (2 on the cube's bottom and the floor under it, 1 on a face off the
    contact, 0 off every face, inside the cube or above the floor), in any order; every output
    bit for bit what the counters' call and a plain call give, uniform or textured, bounded (two
    passes) or lit, on 1 and 2 threads, and through a session."""
    (vertices, faces), contact, free = CONFIGURATIONS["cube on an open floor"]
    rng = np.random.default_rng(11)
    groups = [sample(rng, region, 8) for region in contact + free]
    points = np.concatenate([p for p, _ in groups] + [rng.uniform([-4, -4, 0.05], [4, 4, 3], (12, 3))])
    normals = tilted(rng, np.concatenate([n for _, n in groups] + [np.tile([0, 0, 1.0], (12, 1))]), 0.4)
    expected = np.repeat([2, 2, 1, 1, 0], [8, 8, 8, 8, 12])
    order = rng.permutation(len(points))
    points, normals, expected = points[order], normals[order], expected[order]
    scene = Scene(vertices, faces)
    env = ref.disc_environment(16, 32, [0.2, 0.3, 1.0], 0.5, [6.0, 5.0, 4.0], [0.5, 0.6, 0.7])
    settings = [{"outputs": ("ao", "bent_normal", "irradiance"), "max_distance": 1.5},
                {"outputs": ("ao", "irradiance", "sh1"), "environment": env},
                {"outputs": ("irradiance", "vector_irradiance"), "lights": [PointLight((0.5, 2.0, 3.0), 200.0)]}]
    for kwargs in settings:
        for threads in (1, 2):
            counted = scene.integrate(points, normals, resolution=64, threads=threads, return_stats=True, **kwargs)
            flagged = scene.integrate(points, normals, resolution=64, threads=threads, return_contact=True, **kwargs)
            plain = scene.integrate(points, normals, resolution=64, threads=threads, **kwargs)
            assert "stats" not in flagged and "contact" not in counted and "contact" not in plain
            assert flagged["contact"].dtype == np.int32
            np.testing.assert_array_equal(flagged["contact"], expected)
            np.testing.assert_array_equal(counted["stats"]["moved_off_face"], expected)
            for name in kwargs["outputs"]:
                assert flagged[name].tobytes() == counted[name].tobytes() == plain[name].tobytes(), name
    box = (np.array([-5.0, -5.0, -1.0]), np.array([10.0, 5.0, 4.0]))
    with scene.session(outputs=("ao", "irradiance"), resolution=64, max_distance=1.5, points_within=box) as session:
        cut = len(points) // 3
        parts = [session.integrate(points[a:b], normals[a:b], return_contact=True)
                 for a, b in ((0, cut), (cut, len(points)))]
    np.testing.assert_array_equal(np.concatenate([p["contact"] for p in parts]), expected)



GAPS = [1e-2, 1e-5, 1e-8, -1e-8, -1e-5, -1e-2]


@pytest.mark.parametrize("support", ["open floor", "closed slab"])
@pytest.mark.parametrize("gap", GAPS)
def test_gaps_and_slight_interpenetration(support, gap):
    """A cube lifted by `gap` above the support, or sunk into it (negative): its bottom face is
    not on the support, so AO = ray casting at the point: about 0 above the support (as Cycles
    bakes a gap of 1e-7), 1 below an open floor (as Cycles bakes -1e-7: the bottom sees the open
    space under the floor), 0 inside a closed slab. With tilted normals; for the deeper sinks also
    side-face points below the support's top. (Raw points closer than about 100 of the core's
    shortest moves, 1e-11 of the scene, to another face are perturbed by move / distance: the
    side faces are sampled only where their bottom edge is farther.)"""
    ground = floor() if support == "open floor" else ref.box([-5, -5, -1], [5, 5, 0])
    vertices, faces = ref.merge(ground, ref.box([-1, -1, gap], [1, 1, 2 + gap]))
    scene = Scene(vertices, faces)
    rng = np.random.default_rng(11)
    points, normals = sample(rng, ([-1, -1, gap], [1, 1, gap], [0, 0, -1]), 8)
    res = hr.integrate_checked(scene, points, normals, resolution=K, return_stats=True)
    inside = gap > 0 or support == "closed slab"
    np.testing.assert_allclose(res["raw_ao"], 0.0 if inside else 1.0, rtol=0, atol=2e-3)
    if gap <= -1e-5:
        points = np.vstack([points, sample(rng, ([1, -1, gap / 2], [1, 1, gap / 4], [1, 0, 0]), 4)[0]])
        normals = np.vstack([normals, np.tile([1.0, 0, 0], (4, 1))])
    normals = tilted(rng, normals, 0.3)
    res = hr.integrate_checked(scene, points, normals, resolution=K, return_stats=True)
    expected = [ref.reference_ao(vertices, faces, p, n, STRATA) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


@pytest.mark.parametrize("gap", [1e-14, 0.0, -1e-14])
def test_gaps_below_rounding_are_contact(gap):
    """A cube 1e-14 above, on, or 1e-14 into the open floor (below the inputs' rounding of this
    scene, 32 units of 2^-52 relative to its size 5, i.e. about 1e-13): its bottom touches the
    floor, every output 0."""
    vertices, faces = ref.merge(floor(), ref.box([-1, -1, gap], [1, 1, 2 + gap]))
    rng = np.random.default_rng(12)
    points, normals = sample(rng, ([-1, -1, gap], [1, 1, gap], [0, 0, -1]), 8)
    normals = tilted(rng, normals)
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=64, return_stats=True)
    assert_fully_occluded(res, normals, f"gap {gap}")


@pytest.mark.parametrize("nudge", ["cycles", "relative"])
def test_a_ball_standing_on_the_floor_is_dark_at_its_contact_vertex(nudge):
    """A smooth UV sphere standing on its pole on the open floor: the vertex-bake samples of the
    corners at the contact vertex (both nudges into the pole triangles) lie a hair above the
    floor, so AO = ray casting there, about 0 (issue 15: 0.98 where Cycles bakes 0; with the
    previous offset the 'relative' nudge's samples were pushed below the floor and came out 1)."""
    from addon.shade_points import SurfaceMesh, face_normals
    from addon.vertex_samples import corner_shade_points

    sphere_vertices, sphere_faces = ref.uv_sphere(1.0, [0.3, 0.2, 1.0], 32, 16)
    vertices, faces = ref.merge(floor(), (sphere_vertices, sphere_faces))
    smooth = np.zeros_like(sphere_vertices)
    np.add.at(smooth, sphere_faces.ravel(), np.repeat(face_normals(sphere_vertices[sphere_faces]), 3, axis=0))
    mesh = SurfaceMesh(sphere_vertices, sphere_faces, np.arange(3 * len(sphere_faces)).reshape(-1, 3),
                       smooth[sphere_faces.ravel()])
    points = corner_shade_points(mesh, nudge=nudge)
    pole = points.surface_position[:, 2] < 1e-3
    assert pole.sum() == 32
    res = hr.integrate_checked(Scene(vertices, faces), points.position[pole], points.normal[pole], resolution=K)
    assert res["raw_ao"].max() < 1e-3
    some = np.nonzero(pole)[0][::4]  # ray casting at a quarter of them (64^2 rays each)
    expected = [ref.reference_ao(vertices, faces, p, n, 64) for p, n in
                zip(hr.limit_points(points)[some], points.normal[some])]
    hr.assert_close(points.position[some], points.normal[some], res["raw_ao"][::4], expected, RAY_TOLERANCE)


# --------------------------------------------------------------------------- far from the origin


TURN = hr.rotation(np.random.default_rng(2024))
DIRECTION = np.array([0.6, -0.48, 0.64])
OFFSETS = [1.0, 1e2, 1e4, 1e7]
SCALES = [1e-3, 1.0, 1e4]


def contact_points_scene():
    """A floor with a cube resting on it, a wall, and a box resting on the floor flush against the
    wall, as exact local vertices; and points as (weights, vertex indices, exact local normal):
    on the floor, the wall, the cube's bottom, top and +x side, the box's bottom, -x and top
    faces, and on three of the cube's edges off the floor (with their smooth normals)."""
    vertices, faces = ref.merge(floor(), ref.box([-1, -1, 0], [1, 1, 2]), ref.quad([-4, -5, 0], [0, 10, 0], [0, 0, 4]),
                                ref.box([-4, 1, 0], [-3, 3, 1.5]))
    corners = vertices[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    rng = np.random.default_rng(5)
    cube, box = slice(2, 14), slice(16, 28)
    wanted = [0, 1, 14, 15]  # the floor and the wall
    for part, faces_of in ((cube, ([0, 0, -1], [0, 0, 1], [1, 0, 0])), (box, ([0, 0, -1], [-1, 0, 0], [0, 0, 1]))):
        for t in range(part.start, part.stop):
            if any(np.allclose(normal[t], n) for n in faces_of):
                wanted.append(t)
    points = []
    for t in wanted:
        for weights in rng.dirichlet([1, 1, 1], 4 if t > 1 else 8):
            points.append((weights, faces[t], normal[t]))
    # Edges of the cube off the floor (its vertices are 4..11, index x + 2 y + 4 z): two of its
    # top edges and a vertical one, with the smooth normals of the edges.
    for a, b, n in ((8, 9, [0, -1, 1]), (9, 11, [1, 0, 1]), (5, 9, [1, -1, 0])):
        for s_ in rng.uniform(0.05, 0.95, 2):
            points.append((np.array([1 - s_, s_, 0.0]), np.array([a, b, a]), np.array(n) / np.linalg.norm(n)))
    return vertices, faces, points


def where_surfaces_meet(local):
    """Whether an exact local point lies where two surfaces of contact_points_scene() meet: on the
    floor under the cube or the box, or on the wall behind the box (to rounding of the weights)."""
    x, y, z = local
    on_floor = abs(z) <= 1e-12 and ((abs(x) <= 1 and abs(y) <= 1) or (-4 <= x <= -3 and 1 <= y <= 3))
    on_wall = abs(x + 4) <= 1e-12 and 1 <= y <= 3 and 0 <= z <= 1.5
    return on_floor or on_wall


def place(vertices, faces, points, scale, offset):
    """World vertices (turned, scaled, moved), points as barycentric combinations of the moved
    corners (rounded as any caller's would be), their normals, and whether they lie where two
    surfaces meet."""
    world = (vertices @ TURN.T) * scale + offset * DIRECTION
    positions = np.array([weights @ world[corners] for weights, corners, _ in points])
    normals = np.array([TURN @ n for _, _, n in points])
    contact = np.array([where_surfaces_meet(weights @ vertices[corners]) for weights, corners, _ in points])
    return world, positions, normals, contact


@pytest.fixture(scope="module")
def at_the_origin():
    vertices, faces, points = contact_points_scene()
    world, positions, normals, contact = place(vertices, faces, points, 1.0, 0.0)
    res = hr.integrate_checked(Scene(world, faces), positions, normals, resolution=K, return_stats=True)
    return vertices, faces, points, world, positions, normals, contact, res


def test_contact_scene_at_the_origin_matches_ray_casting(at_the_origin):
    """The turned scene at the origin: points where surfaces meet are 0; points on faces and
    edges off the contact match ray casting at the point moved 1e-9 to its normal's side."""
    _, faces, _, world, positions, normals, contact, res = at_the_origin
    assert contact.sum() >= 12 and (~contact).sum() >= 20
    assert not np.any(res["ao"][contact])
    free = np.nonzero(~contact)[0]
    expected = [ref.reference_ao(world, faces, positions[i] + 1e-9 * normals[i], normals[i], STRATA) for i in free]
    hr.assert_close(positions[free], normals[free], res["raw_ao"][free], expected, RAY_TOLERANCE)


def invariance_tolerance(scale, offset):
    """How far AO may move when the scene is scaled and moved: its inputs are rounded to 2^-53 of
    their magnitude, i.e. about offset / scale rounding units of the scene, and the point is
    moved a few dozen units off its face: 1e-12 plus 100 units of 2^-52 (1 + offset / scale)
    (measured: at most 14.8 units, at every offset from 1e2 to 1e7 and every scale)."""
    return 1e-12 + 100 * 2.0**-52 * (1.0 + offset / scale)


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("offset", OFFSETS)
def test_points_on_faces_and_edges_far_from_the_origin(at_the_origin, scale, offset):
    """The same points, exactly on their faces and edges up to rounding, with the scene scaled by
    1e-3 .. 1e4 and moved 1e0 .. 1e7 along a generic direction (issue 15: a point on its face
    at 1e4 got AO 0 instead of 0.41): where surfaces meet every output stays exactly 0, elsewhere
    AO stays within invariance_tolerance() of the scene at the origin."""
    vertices, faces, points, _, _, _, contact, baseline = at_the_origin
    world, positions, normals, _ = place(vertices, faces, points, scale, offset)
    res = hr.integrate_checked(Scene(world, faces), positions, normals, resolution=K, threads=(1, 2),
                               return_stats=True)
    np.testing.assert_array_equal(res["stats"]["moved_off_face"][contact], 2)
    assert not np.any(res["ao"][contact]) and not np.any(res["irradiance"][contact])
    hr.assert_close(positions[~contact], normals[~contact], res["raw_ao"][~contact], baseline["raw_ao"][~contact],
                    invariance_tolerance(scale, offset))


@pytest.mark.parametrize("scale", SCALES)
@pytest.mark.parametrize("offset", OFFSETS)
def test_points_on_a_tilted_open_quad_far_from_the_origin(scale, offset):
    """Points exactly on a tilted single-sided quad (barycentric combinations of its moved
    corners): AO = 1 with the quad's normal and (1 + cos t) / 2 with normals tilted by t (closed
    form: the quad hides what lies behind its plane). Reproduction:
    tests/hard_cases_repro/on_face_far_from_origin.py."""
    corners = (np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float) * 50 @ TURN.T) * scale
    corners = corners + offset * DIRECTION
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    rng = np.random.default_rng(int(math.log10(offset)) + 10)
    weights = rng.dirichlet([1, 1, 1], 16)
    points = np.vstack([weights[:8] @ corners[faces[0]], weights[8:] @ corners[faces[1]]])
    up = TURN @ [0, 0, 1.0]
    angle = np.radians(np.linspace(0, 80, 16))
    side = np.cross(up, TURN @ [1.0, 0, 0])
    normals = np.cos(angle)[:, None] * up + np.sin(angle)[:, None] * side
    res = hr.integrate_checked(Scene(corners, faces), points, normals, resolution=K)
    hr.assert_close(points, normals, res["raw_ao"], (1 + np.cos(angle)) / 2, 2e-3)


def test_points_on_tilted_slivers():
    """Points on tilted sliver triangles (aspect ratio 1e6: a 10 x 1e-5 strip), whose planes'
    own rounding exceeds the coordinates' (the touch tolerance adds it, surface_point.cpp): AO =
    1 with the strip's normal, 0 on the bottom of a second strip lying on the first."""
    strip = np.array([[0, 0, 0], [10, 0, 0], [10, 1e-5, 0], [0, 1e-5, 0]], float) @ TURN.T + [0.3, 0.2, 0.1]
    lower = np.array([[0, 1, 2], [0, 2, 3]])
    up = TURN @ [0, 0, 1.0]
    rng = np.random.default_rng(8)
    weights = rng.dirichlet([1, 1, 1], 12)
    points = np.vstack([weights[:6] @ strip[lower[0]], weights[6:] @ strip[lower[1]]])
    res = hr.integrate_checked(Scene(strip, lower), points, np.tile(up, (12, 1)), resolution=64)
    hr.assert_close(points, np.tile(up, (12, 1)), res["raw_ao"], np.ones(12), 1e-9)
    both = np.vstack([strip, strip]), np.vstack([lower, lower[:, ::-1] + 4])  # the second one faces down
    res = hr.integrate_checked(Scene(*both), points, np.tile(-up, (12, 1)), resolution=64, return_stats=True)
    assert_fully_occluded(res, np.tile(-up, (12, 1)), "sliver on a sliver")


# --------------------------------------------------------------------------- against Cycles
# Small scenes built in bpy with exactly representable contact, baked live by Cycles (two
# independent halves, so its noise is measured) and by the add-on (texel shade points with Cycles'
# footprint, or corner samples): texels of the faces that rest on another surface are 0 in both,
# and ours matches Cycles elsewhere within each case's documented excess over Cycles' noise and
# its documented bias (tests/regression_support.py; Cycles' seeds are fixed, so its bakes repeat);
# the bake's write step run with deliberate errors in the core's output must fail those checks.

CYCLES_SIZE = 48
CYCLES_SAMPLES = 256


@pytest.fixture
def blender():
    bpy = pytest.importorskip("bpy")
    from tests.addon_support import ensure_registered

    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    world = bpy.data.worlds.new("World")
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    background.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    world.light_settings.distance = 1000.0
    bpy.context.scene.world = world
    yield bpy
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def _add(bpy, operator, name, **kwargs):
    operator(**kwargs)
    obj = bpy.context.active_object
    obj.name = name
    return obj


def _quad_object(bpy, name, corners):
    """A single-sided quad with exact corners (their order sets the winding) and unit-square UVs."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, c)) for c in corners], [], [(0, 1, 2, 3)])
    mesh.uv_layers.new(name="UVMap").data.foreach_set("uv", [0, 0, 1, 0, 1, 1, 0, 1])
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _floor(bpy, flip=False):
    corners = [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)]
    return _quad_object(bpy, "Floor", corners[::-1] if flip else corners)


def _cube(bpy, name, size, location):
    return _add(bpy, bpy.ops.mesh.primitive_cube_add, name, size=size, location=location)


def _scene_cube_on_floor(bpy, gap=0.0):
    _floor(bpy)
    _cube(bpy, "Cube", 2.0, (0.3, 0.2, 1.0 + gap))
    return "Cube", lambda p: np.abs(p[..., 2] - gap) < 1e-4


def _scene_cube_on_slab(bpy):
    _add(bpy, bpy.ops.mesh.primitive_cube_add, "Slab", size=1.0, location=(0, 0, -0.5), scale=(10, 10, 1))
    _cube(bpy, "Cube", 2.0, (0.3, 0.2, 1.0))
    return "Cube", lambda p: np.abs(p[..., 2]) < 1e-4


def _scene_cube_on_cube(bpy):
    _cube(bpy, "Base", 2.0, (0.0, 0.0, 1.0))
    _cube(bpy, "Cube", 1.0, (0.4, 0.3, 2.5))
    return "Cube", lambda p: np.abs(p[..., 2] - 2.0) < 1e-4


def _scene_cube_against_wall(bpy):
    _quad_object(bpy, "Wall", [(-1, -5, 0), (-1, 5, 0), (-1, 5, 6), (-1, -5, 6)])  # faces +x
    _cube(bpy, "Cube", 2.0, (0.0, 0.0, 2.0))
    return "Cube", lambda p: np.abs(p[..., 0] + 1.0) < 1e-4


def _scene_wall_behind_cube(bpy):
    _quad_object(bpy, "Wall", [(-1, -2, 0), (-1, 2, 0), (-1, 2, 4), (-1, -2, 4)])
    _cube(bpy, "Cube", 2.0, (0.0, 0.0, 2.0))
    return "Wall", lambda p: (np.abs(p[..., 1]) < 1 - 1e-3) & (np.abs(p[..., 2] - 2) < 1 - 1e-3)


def _scene_floor_under_cube(bpy):
    floor = _floor(bpy)
    _cube(bpy, "Cube", 2.0, (0.3, 0.2, 1.0))
    return floor.name, lambda p: (np.abs(p[..., 0] - 0.3) < 1 - 1e-3) & (np.abs(p[..., 1] - 0.2) < 1 - 1e-3)


def _scene_quad_on_floor(bpy, face_up):
    _floor(bpy)
    corners = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)]
    _quad_object(bpy, "Quad", corners if face_up else corners[::-1])
    return "Quad", lambda p: np.ones(p.shape[:-1], bool)


def _scene_ball_on_floor(bpy):
    _floor(bpy)
    ball = _add(bpy, bpy.ops.mesh.primitive_uv_sphere_add, "Ball", segments=32, ring_count=16, radius=1.0,
                location=(0.3, 0.2, 1.0))
    ball.data.shade_smooth()
    return "Ball", lambda p: p[..., 2] < 0.02


CYCLES_SCENES = {
    "cube on an open floor": _scene_cube_on_floor,
    "cube on a closed slab": _scene_cube_on_slab,
    "cube on a cube": _scene_cube_on_cube,
    "cube flush against a wall": _scene_cube_against_wall,
    "wall behind a flush cube": _scene_wall_behind_cube,
    "floor under a cube": _scene_floor_under_cube,
    "quad face down on a floor": lambda bpy: _scene_quad_on_floor(bpy, face_up=False),
    "quad face up on a floor": lambda bpy: _scene_quad_on_floor(bpy, face_up=True),
    "cube 1e-7 above a floor": lambda bpy: _scene_cube_on_floor(bpy, gap=1e-7),
    "cube sunk 1e-7 into a floor": lambda bpy: _scene_cube_on_floor(bpy, gap=-1e-7),
    "smooth ball standing on a floor": _scene_ball_on_floor,
}


def _cycles_halves(bpy, name, samples):
    from blend_scenes import cycles_bake

    halves = [cycles_bake.bake_image(name, "AO", size=CYCLES_SIZE, samples=samples // 2, seed=seed)[0]
              for seed in (1, 2)]
    position = cycles_bake.bake_image(name, "POSITION", size=CYCLES_SIZE, samples=1)[0]
    return halves, position


def _ours_images(bpy, name):
    """{perturbation name or None: (H, W, 4) image}: ours, and ours with each deliberate error."""
    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from tests import regression_support as judge

    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=128, width=CYCLES_SIZE,
                            height=CYCLES_SIZE, margin=0, samples_per_axis=2, texel_footprint="CYCLES",
                            antialiasing="EVERY_TEXEL", threads=2)
    prepared = engine.prepare(bpy.context.scene, settings, targets=[name])

    def read():
        pixels = np.empty(CYCLES_SIZE * CYCLES_SIZE * 4, np.float32)
        bpy.data.images[f"{name}_ao"].pixels.foreach_get(pixels)
        return pixels.reshape(CYCLES_SIZE, CYCLES_SIZE, 4)
    return judge.write_perturbed(prepared, prepared.compute_points(), read)[0]


def _judge_against_cycles(key, written, cycles, noise, covered):
    """The comparison of ours with Cycles (``written[None]``), after asserting that it keeps its
    documented figures and that every deliberate error in ``written`` fails them."""
    from tests import regression_support as judge

    def comparison(values):
        return judge.compare(key, "ao", values[covered], cycles[covered], noise)
    ours = comparison(written[None])
    judge.record(ours)
    for perturbation in judge.PERTURBATIONS:
        if perturbation.name in written:
            wrong = comparison(written[perturbation.name])
            judge.record_rejections(perturbation, [wrong])
            assert judge.rejections(wrong), f"'{perturbation.name}' passes {key}: {judge.line(wrong)}"
    assert not judge.excess_failure(ours), judge.excess_failure(ours)
    assert not judge.bias_failure(ours), judge.bias_failure(ours)
    return ours


@pytest.mark.parametrize("name", list(CYCLES_SCENES))
def test_texel_bakes_match_cycles(blender, report_figure, name):
    """Each scene's target baked by Cycles (48^2, 256 spp in two halves) and by the add-on (K = 128,
    Cycles' footprint, 2 x 2 samples): on the texels of the face that rests on the other surface
    (found with a POSITION bake) Cycles bakes exactly what the rule says (0 in contact, 1 under
    the open floor for the sunk cube) and so do we; over every texel, our excess over Cycles' noise
    and our bias stay at their documented figures, which the deliberate errors break."""
    target, on_contact = CYCLES_SCENES[name](blender)
    halves, position = _cycles_halves(blender, target, CYCLES_SAMPLES)
    written = _ours_images(blender, target)
    ours = written[None]
    covered = halves[0][..., 3] > 0.5
    np.testing.assert_array_equal(ours[..., 3] > 0, covered)
    cycles = (halves[0] + halves[1]) / 2
    noise = float(np.sqrt(np.mean(((halves[0][..., 0] - halves[1][..., 0])[covered] / 2) ** 2)))
    contact = covered & on_contact(position[..., :3])
    expected = 1.0 if "sunk" in name else 0.0
    worst = float(np.abs(cycles[..., 0][contact] - expected).max()) if contact.any() else float("nan")
    if "ball" in name:  # the contact is one vertex: texels near it are dark, not exactly 0
        worst_ours = float(ours[..., 0][contact].max())
        assert worst_ours <= cycles[..., 0][contact].max() + 0.02
        found = (f"{contact.sum()} texels below 2 cm, Cycles max {cycles[..., 0][contact].max():.4f}, "
                 f"ours max {worst_ours:.4f}")
    else:
        assert contact.sum() >= 40
        assert worst == 0.0, "Cycles no longer bakes this contact as the rule says"
        np.testing.assert_allclose(ours[..., 0][contact], expected, rtol=0, atol=1e-9)
        found = f"{contact.sum()} contact texels, Cycles {expected:.0f} to {worst:.1e}, ours {expected:.0f}"
    from tests import regression_support as judge

    comparison = _judge_against_cycles(f"hard_contact/{name} ao", written, cycles, noise, covered)
    report_figure(f"{judge.line(comparison)}; {found}")


def test_vertex_bakes_match_cycles(blender, report_figure):
    """A cube resting on the floor and flush against a wall, baked into a face-corner colour
    attribute by Cycles (2048 spp in two halves) and by the add-on: the corners of the bottom and
    of the face against the wall (sampled by both at the vertex, nudged 1e-4 into the face) are 0
    in both, and the others agree within the documented excess over Cycles' noise and bias."""
    bpy = blender
    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from blend_scenes import cycles_bake
    from tests import regression_support as judge
    from tests.addon_support import attribute_values

    _floor(bpy)
    _quad_object(bpy, "Wall", [(-1, -5, 0), (-1, 5, 0), (-1, 5, 6), (-1, -5, 6)])
    cube = _cube(bpy, "Cube", 2.0, (0.0, 0.3, 1.0))
    cube.data.color_attributes.new("AO", "FLOAT_COLOR", "CORNER")
    cube.data.color_attributes.active_color = cube.data.color_attributes["AO"]
    halves = [cycles_bake.bake_vertex_colors("Cube", "AO", attribute="AO", samples=1024, seed=seed)[0][:, 0]
              for seed in (1, 2)]
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=128, target="ATTRIBUTE",
                            attribute_domain="CORNER", threads=2)
    prepared = engine.prepare(bpy.context.scene, settings, targets=["Cube"])
    written, _ = judge.write_perturbed(prepared, prepared.compute_points(), lambda: attribute_values(cube, "sb_ao"))
    ours = written[None][:, 0]
    cycles = (halves[0] + halves[1]) / 2
    noise = float(np.sqrt(np.mean(((halves[0] - halves[1]) / 2) ** 2)))
    normal = np.array([cube.data.polygons[loop_polygon].normal[:] for loop_polygon in
                       [p.index for p in cube.data.polygons for _ in p.loop_indices]])
    contact = (normal[:, 2] < -0.99) | (normal[:, 0] < -0.99)
    assert contact.sum() == 8
    assert cycles[contact].max() == 0.0 and ours[contact].max() == 0.0
    comparison = _judge_against_cycles("hard_contact/vertex bake of a cube on the floor against a wall ao", written,
                                       cycles[:, None], noise, np.ones(len(cycles), bool))
    report_figure(f"{judge.line(comparison)}; {contact.sum()} contact corners, Cycles max {cycles[contact].max():.4f}, "
                  f"ours max {ours[contact].max():.4f}")


def test_cycles_has_no_answer_where_contact_is_inexact(blender, report_figure):
    """The cube on the open floor turned by 0.37 rad about a tilted axis, transforms applied, so
    that float32 leaves its bottom a rounding error off the floor, on either side: Cycles' bake of
    the bottom face is neither 0 nor 1 but noise that depends on every ray's rounding (which is
    why the far-from-origin cases above check invariance instead of a Cycles value)."""
    bpy = blender
    from mathutils import Matrix

    from blend_scenes import cycles_bake

    target, on_contact = _scene_cube_on_floor(bpy)
    position = cycles_bake.bake_image(target, "POSITION", size=CYCLES_SIZE, samples=1)[0]
    bottom = (position[..., 3] > 0.5) & on_contact(position[..., :3])
    turn = Matrix.Rotation(0.37, 4, "X") @ Matrix.Rotation(0.4, 4, "Z")
    for obj in bpy.data.objects:
        obj.matrix_world = turn @ obj.matrix_world
    bpy.ops.object.select_all(action="SELECT")
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    ao = cycles_bake.bake_image(target, "AO", size=CYCLES_SIZE, samples=64, seed=1)[0][..., 0][bottom]
    report_figure(f"contact/cube on a floor turned by 0.37 rad: Cycles AO of its bottom {ao.mean():.3f} in the mean, "
                  f"{ao.min():.3f} to {ao.max():.3f} (64 spp)")
    assert 0.05 < ao.mean() < 0.95 and ao.max() - ao.min() > 0.2
