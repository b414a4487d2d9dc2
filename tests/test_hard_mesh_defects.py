"""Hard cases, mesh defects: non-manifold fins (3+ faces on an edge), inconsistent winding (a
random subset of faces flipped must give the same AO as the consistent mesh), open single-sided
surfaces, zero-area and needle triangles, unreferenced and duplicate vertices (split seams must
weld).

Where a defect must not change the answer (flipped faces, dropped degenerate faces, welded seams,
unused vertices) the reference is the same scene without the defect and the tolerance is 1e-12
(the same contours, summed in another order). Otherwise: stratified ray casting (128^2 rays,
tolerance 4e-3 at K = 256).
"""
import numpy as np
import pytest

from addon.core import Scene
from tests import hard_reference as hr
from tests import reference as ref

K = 256
RAY_TOLERANCE = 4e-3
SAME = 1e-12


def base_scene(seed):
    """A closed sphere, a closed box, a triangle soup and a ground quad (with shared edges)."""
    rng = np.random.default_rng(seed)
    return ref.merge(ref.uv_sphere(0.7, [0.5, 0.2, 1.2], 24, 12), ref.box([-2, -1, 0], [-1, 1, 1.5]),
                     ref.random_soup(rng, 20, [0, 0, 2.5], 1.5, 0.4), ref.quad([-4, -4, -0.5], [8, 0, 0], [0, 8, 0]))


def queries(seed, count=40):
    rng = np.random.default_rng(seed + 50)
    points = rng.uniform([-3, -3, -0.4], [3, 3, 3], (count, 3))
    return points, hr.random_unit(rng, count)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 1.0])
@pytest.mark.parametrize("environment", [None, "map"])
def test_flipped_faces_give_the_same_result(fraction, environment):
    """10 %, 50 % and 100 % of the faces flipped at random: AO (and textured irradiance) equal the
    consistently wound scene's within 1e-12 (winding must not matter: the per-edge orientation and
    the geometric depth change make the contour set independent of it)."""
    vertices, faces = base_scene(1)
    rng = np.random.default_rng(2)
    flipped = faces.copy()
    chosen = rng.random(len(faces)) < fraction
    flipped[chosen] = flipped[chosen, ::-1]
    points, normals = queries(1)
    env = ref.disc_environment(32, 64, [0.2, 0.3, 1.0], 0.4, [8.0, 6.0, 4.0], [0.4, 0.5, 0.6]) if environment else None
    outputs = ("ao", "irradiance", "vector_irradiance")
    want = hr.integrate_checked(Scene(vertices, faces), points, normals, outputs=outputs, resolution=K, environment=env)
    got = hr.integrate_checked(Scene(vertices, flipped), points, normals, outputs=outputs, resolution=K,
                               environment=env)
    assert Scene(vertices, flipped).info["miswound_edges"] > 0 or fraction == 1.0
    hr.assert_close(points, normals, got["ao"], want["ao"], SAME)
    np.testing.assert_allclose(got["vector_irradiance"], want["vector_irradiance"], rtol=0, atol=SAME)


def test_non_manifold_fins():
    """A closed box with a fin (a quad along one of its edges, so that edge has 3 faces), a 'book'
    of five quads sharing one spine (5 faces per edge) and a T-junction of two boxes sharing a face
    region: AO = ray casting, thread-invariant."""
    box_v, box_f = ref.box([0, 0, 0], [1, 1, 1])
    fin = (np.array([[1, 0, 1], [1, 1, 1], [2, 1, 2], [2, 0, 2]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    spine = np.array([[-2, -1, 0.5], [-2, -1, 2.5]])
    pages = []
    for a in np.linspace(0, np.pi, 5):
        d = np.array([np.cos(a), np.sin(a), 0]) * 0.8
        pages.append((np.array([spine[0], spine[1], spine[1] + d, spine[0] + d]), np.array([[0, 1, 2], [0, 2, 3]])))
    vertices, faces = ref.merge((box_v, box_f), fin, *pages, ref.box([1, 0.25, 0.25], [1.5, 0.75, 0.75]))
    scene = Scene(vertices, faces)
    assert scene.info["nonmanifold_edges"] >= 2
    rng = np.random.default_rng(3)
    points = rng.uniform([-3, -2, 0.1], [3, 3, 3], (40, 3))
    inside = np.all((points > [0, 0, 0]) & (points < [1.5, 1, 1]), axis=1)
    points, normals = points[~inside], hr.random_unit(rng, int((~inside).sum()))
    res = hr.integrate_checked(scene, points, normals, resolution=K)
    expected = [ref.reference_ao(vertices, faces, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_open_single_sided_surfaces():
    """An open box (no lid), a single-sided disc (triangle fan) and an open cylinder, seen from
    both sides, inside and outside: single-sided faces occlude from behind too. AO = ray casting."""
    open_box_v, open_box_f = ref.box([0, 0, 0], [2, 2, 2])
    open_box_f = open_box_f[~np.all(open_box_v[open_box_f][:, :, 2] == 2, axis=1)]
    angles = np.linspace(0, 2 * np.pi, 25)[:-1]
    disc_v = np.vstack([[[-3, 0, 1.5]], np.stack([np.full(24, -3.0), np.cos(angles), 1.5 + np.sin(angles)], 1)])
    disc_f = np.array([[0, 1 + i, 1 + (i + 1) % 24] for i in range(24)])
    cyl_v = np.vstack([np.stack([3 + 0.7 * np.cos(angles), 0.7 * np.sin(angles), np.zeros(24)], 1),
                       np.stack([3 + 0.7 * np.cos(angles), 0.7 * np.sin(angles), np.full(24, 2.0)], 1)])
    cyl_f = np.array([[i, (i + 1) % 24, 24 + i] for i in range(24)] + [[(i + 1) % 24, 24 + (i + 1) % 24, 24 + i]
                                                                      for i in range(24)])
    vertices, faces = ref.merge((open_box_v, open_box_f), (disc_v, disc_f), (cyl_v, cyl_f))
    points = np.array([[1, 1, 0.5], [1, 1, 1.9], [-2.5, 0, 1.5], [-3.5, 0.2, 1.4], [3, 0, 1], [3.2, 0.1, 0.1],
                       [4.5, 0, 1], [1, 3, 1], [-1, 1, 2.5], [3, 0, 2.5]])
    normals = np.array([[0, 0, 1], [0.5, 0, 1], [-1, 0, 0], [1, 0, 0], [0, 0, 1], [0.3, 0.3, 1], [-1, 0, 0.2],
                        [0, -1, 0.3], [0.2, 0.1, -1], [0, 0, -1]], float)
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)
    expected = [ref.reference_ao(vertices, faces, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)


def test_zero_area_triangles_change_nothing():
    """The base scene plus exactly collinear triangles in mid-air, triangles with a repeated index
    and triangles through duplicate vertices (all dropped and counted), and triangles through an
    edge's rounded midpoint (slivers of area ~1e-17, dropped or kept): the results equal the clean
    scene's within 1e-12."""
    vertices, faces = base_scene(4)
    rng = np.random.default_rng(5)
    extra_v, extra_f = [], []
    n = len(vertices)
    exact = 0
    for a, b, _ in faces[rng.choice(len(faces), 10, replace=False)]:
        extra_f.append([a, b, a])                                  # repeated index
        extra_v.append(vertices[a].copy())                         # a duplicate of vertex a
        extra_f.append([a, n + len(extra_v) - 1, b])               # zero area after welding
        extra_v.append((vertices[a] + vertices[b]) / 2)            # the edge's midpoint: collinear up to
        extra_f.append([a, n + len(extra_v) - 1, b])               # rounding (may be kept as a sliver)
        exact += 2
    for _ in range(5):
        p, d = rng.integers(-16, 16, 3) / 8.0, rng.integers(-8, 8, 3) / 8.0 + [0, 0, 2]
        extra_v += [p, p + d, p + 2 * d]                           # exactly collinear, in mid-air
        m = n + len(extra_v)
        extra_f.append([m - 3, m - 2, m - 1])
        exact += 1
    dirty_v = np.vstack([vertices, extra_v])
    dirty_f = np.vstack([faces, extra_f])
    dirty = Scene(dirty_v, dirty_f)
    assert exact <= dirty.info["degenerate_faces"] <= len(extra_f)
    points, normals = queries(4)
    got = hr.integrate_checked(dirty, points, normals, resolution=K)["raw_ao"]
    want = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=K)["raw_ao"]
    hr.assert_close(points, normals, got, want, SAME)


def test_needle_triangles():
    """Needles (aspect ratio up to 1e9: 2 long, 2e-9 wide) forming a comb of 20 teeth in front of
    a point, and a roof quad tiled with a needle (a vertex 1e-9 off its bottom edge) and three
    fans to it: kept (not degenerate), finite; the tiled roof gives the plain quad's AO (Lambert,
    1e-3) and the comb matches ray casting."""
    teeth = []
    for i in range(20):
        x = -1 + 0.1 * i
        teeth.append((np.array([[x, 1.0, 0], [x + 2e-9 * (i + 1), 1.0, 0], [x, 1.0, 2.0]]), np.array([[0, 1, 2]])))
    vertices, faces = ref.merge(*teeth)
    scene = Scene(vertices, faces)
    assert scene.info["degenerate_faces"] == 0
    points = np.array([[0, 0, 0.5], [0, 0.5, 1], [0.3, -0.5, 1], [0, 0, 1.0]])
    normals = np.array([[0, 1, 0.2], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    res = hr.integrate_checked(scene, points, normals, resolution=K)
    expected = [ref.reference_ao(vertices, faces, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)

    roof = np.array([[-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1], [0, -1 + 1e-9, 1]], float)
    tiles = np.array([[0, 1, 4], [0, 4, 3], [4, 1, 2], [4, 2, 3]])
    tiled = Scene(roof, tiles)
    assert tiled.info["degenerate_faces"] == 0 and tiled.info["boundary_edges"] == 4
    points = np.array([[0, 0, 0], [0.3, -1.2, 0.5], [0, -1.0, 0.2], [0.5, 0.5, -1]])
    normals = np.array([[0, 0, 1], [0, 1, 1], [0.2, -0.1, 1], [0.3, 0.2, 1]], float)
    res = hr.integrate_checked(tiled, points, normals, resolution=K)
    expected = [1 - hr.polygon_cosine_fraction(p, n, roof[:4]) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, 1e-3)


def split_seams(vertices, faces, rng, fraction=0.5):
    """Duplicates vertices as a UV seam would: a random half of the faces at each chosen vertex
    get their own copy (same position)."""
    vertices, faces = vertices.copy(), faces.copy()
    chosen = rng.random(len(vertices)) < fraction
    new = []
    for v in np.nonzero(chosen)[0]:
        users = np.nonzero((faces == v).any(axis=1))[0]
        split = users[rng.random(len(users)) < 0.5]
        if len(split) == 0:
            continue
        new.append(vertices[v])
        index = len(vertices) + len(new) - 1
        for f in split:
            faces[f][faces[f] == v] = index
    return np.vstack([vertices] + ([np.array(new)] if new else [])), faces


def test_split_seams_weld_and_unreferenced_vertices_are_ignored():
    """The base scene with half of its vertices split (seam copies at identical positions), shuffled
    vertex order, and 1,000 unreferenced vertices up to 1e6 away: the welded scene has the clean
    scene's topology and gives the same AO within 1e-12 (the unused vertices must not enter the
    normalisation)."""
    vertices, faces = base_scene(6)
    rng = np.random.default_rng(7)
    seamed_v, seamed_f = split_seams(vertices, faces, rng)
    permutation = rng.permutation(len(seamed_v))
    inverse = np.argsort(permutation)
    seamed_v, seamed_f = seamed_v[permutation], inverse[seamed_f]
    stray = rng.uniform(-1e6, 1e6, (1000, 3))
    dirty = Scene(np.vstack([seamed_v, stray]), seamed_f)
    clean = Scene(vertices, faces)
    for key in ("welded_vertices", "faces", "edges", "boundary_edges", "nonmanifold_edges", "miswound_edges"):
        assert dirty.info[key] == clean.info[key], key
    assert dirty.info["scale"] == pytest.approx(clean.info["scale"])
    points, normals = queries(6)
    got = hr.integrate_checked(dirty, points, normals, resolution=K)["raw_ao"]
    want = hr.integrate_checked(clean, points, normals, resolution=K)["raw_ao"]
    hr.assert_close(points, normals, got, want, SAME)


def test_unwelded_seam_one_ulp_apart_does_not_leak():
    """A closed box whose two -z faces use their own vertex copies, each 1 ulp away from the
    shared ones (a seam that does not weld: 8 boundary edges): from inside, the crack has width
    ~1e-16, so AO and textured irradiance stay below 1e-12 (no strip-wide leak)."""
    vertices, faces = ref.box([-1, -1, -1], [1, 1, 1])
    copies = np.nextafter(vertices, np.inf)
    cracked_faces = faces.copy()
    cracked_faces[:2] += len(vertices)
    scene = Scene(np.vstack([vertices, copies]), cracked_faces)
    assert scene.info["boundary_edges"] == 8
    rng = np.random.default_rng(8)
    points, normals = rng.uniform(-0.9, 0.9, (60, 3)), hr.random_unit(rng, 60)
    for environment in (None, np.ones((8, 16, 3), np.float32)):
        res = hr.integrate_checked(scene, points, normals, outputs=("ao", "irradiance"), resolution=64,
                                   environment=environment)
        assert res["ao"].max() < 1e-12 and res["irradiance"].max() < 1e-12
