"""Hard cases, enclosures and coincident geometry: AO exactly 0 inside closed boxes for many
normals (axis-aligned, toward corners and edges, random), also with textured environments;
nested and coincident enclosures (two identical boxes, welded or not, one flipped), duplicate
faces, and z-fighting floors (a copy at the same height, or 1e-9 above).

Inside a closed surface every direction is blocked: the results must be exactly 0 (no
tolerance). Elsewhere: slab ray casting (tests/hard_reference.py, 128^2 rays, tolerance 4e-3 at
K = 256), or the closed form of an 'infinite' floor, (1 + cos t) / 2, within 2e-4 at K = 512
(see test_hard_closed_forms.py).
"""
import numpy as np
import pytest

from addon.core import Scene
from tests import hard_reference as hr
from tests import reference as ref

RAY_TOLERANCE = 4e-3
RADIANCE = ("irradiance", "vector_irradiance", "sh1")


def environments():
    return {"white": None, "colour": (0.5, 1.0, 2.0),
            "map": ref.disc_environment(32, 64, [0.2, 0.1, 1.0], 0.5, [5.0, 4.0, 3.0], [0.5, 0.6, 0.7])}


def interior_queries(lo, hi, rng, count=64):
    """Points strictly inside the box, with axis normals, normals toward its 8 corners and 12 edge
    midpoints, and random normals."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    points = rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), (count, 3))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    centre = (lo + hi) / 2
    edges = [(corners[i] + corners[j]) / 2 for i in range(8) for j in range(i + 1, 8)
             if np.sum(corners[i] != corners[j]) == 1]
    normals = np.vstack([np.eye(3), -np.eye(3), corners - centre, np.array(edges) - centre, hr.random_unit(rng, count)])
    normals = normals[:count]
    # Point the corner/edge normals from each point toward the target itself (hits it exactly).
    targets = np.vstack([corners, edges])
    k = min(len(targets), count - 6)
    normals[6:6 + k] = targets[:k] - points[6:6 + k]
    return points, normals


def assert_all_zero(res):
    for name in ("ao", "irradiance", "vector_irradiance", "sh1"):
        if name in res:
            assert np.all(res[name] == 0.0), f"{name}: max {np.abs(res[name]).max()!r}"


@pytest.mark.parametrize("environment", ["white", "colour", "map"])
@pytest.mark.parametrize("inward", [False, True])
def test_inside_closed_box_sees_nothing(environment, inward):
    """64 points inside a closed box (either winding), normals along axes, toward its corners and
    edge midpoints (so the normal ray hits a vertex or an edge), random: every output exactly 0."""
    lo, hi = [-1.0, -2, -1], [3.0, 1, 2]
    scene = Scene(*ref.box(lo, hi, inward=inward))
    points, normals = interior_queries(lo, hi, np.random.default_rng(1))
    res = hr.integrate_checked(scene, points, normals, resolution=64, environment=environments()[environment])
    assert_all_zero(res)


@pytest.mark.parametrize("environment", ["white", "map"])
def test_nested_enclosures(environment):
    """A box inside an inward-wound box inside a third box: points inside the innermost box and in
    both gaps see nothing (W = 1, 2 or 3 where the anchor ray starts, never 0)."""
    inner, middle, outer = ([-1, -1, -1], [1, 1, 1]), ([-2, -2, -2], [2, 2, 2]), ([-3, -3, -3], [3, 3, 3])
    vertices, faces = ref.merge(ref.box(*inner), ref.box(*middle, inward=True), ref.box(*outer))
    scene = Scene(vertices, faces)
    rng = np.random.default_rng(2)
    points = np.vstack([rng.uniform(-0.9, 0.9, (20, 3)),
                        rng.uniform(1.1, 1.9, (20, 3)) * rng.choice([-1, 1], (20, 3)),
                        rng.uniform(2.1, 2.9, (20, 3)) * rng.choice([-1, 1], (20, 3))])
    normals = hr.random_unit(rng, len(points))
    res = hr.integrate_checked(scene, points, normals, outputs=("ao",) + RADIANCE, resolution=64,
                               environment=environments()[environment])
    assert_all_zero(res)


@pytest.mark.parametrize("variant", ["welded copy", "separate copy", "flipped copy", "duplicate faces",
                                     "reversed duplicate faces"])
def test_coincident_enclosures(variant):
    """Two identical boxes (sharing vertices, with separate but equal vertices, or one wound the
    other way), and a box with some faces listed twice (same or reversed winding): still a closed
    room from inside (exactly 0), and from outside the same AO as the single box (the copy adds
    nothing visible), thread-invariant."""
    single = ref.box([-1, -1, -1], [1, 1, 1])
    v, f = single
    if variant == "welded copy":
        mesh = (v, np.vstack([f, f]))
    elif variant == "separate copy":
        mesh = ref.merge(single, single)
    elif variant == "flipped copy":
        mesh = ref.merge(single, ref.box([-1, -1, -1], [1, 1, 1], inward=True))
    elif variant == "duplicate faces":
        mesh = (v, np.vstack([f, f[:5]]))
    else:
        mesh = (v, np.vstack([f, f[:5, ::-1]]))
    scene, reference_scene = Scene(*mesh), Scene(*single)
    rng = np.random.default_rng(3)
    points, normals = interior_queries([-1, -1, -1], [1, 1, 1], rng, 40)
    for environment in (None, environments()["map"]):
        res = hr.integrate_checked(scene, points, normals, outputs=("ao",) + RADIANCE, resolution=64,
                                   environment=environment)
        assert_all_zero(res)
    outside = rng.uniform(1.2, 3, (40, 3)) * rng.choice([-1, 1], (40, 3))
    out_normals = hr.random_unit(rng, 40)
    got = hr.integrate_checked(scene, outside, out_normals, resolution=128)["raw_ao"]
    want = hr.integrate_checked(reference_scene, outside, out_normals, resolution=128)["raw_ao"]
    hr.assert_close(outside, out_normals, got, want, 1e-12)


def test_furnished_closed_room_is_dark():
    """A closed room (inward box) holding 12 boxes: 60 points in the free space with axis and random
    normals see nothing, in the uniform and textured paths (many contours, W never 0)."""
    rng = np.random.default_rng(4)
    boxes = []
    for _ in range(12):
        lo = rng.integers(0, 8, 3).astype(float)
        boxes.append((lo, lo + rng.integers(1, 3, 3)))
    vertices, faces = ref.merge(ref.box([-1, -1, -1], [11, 11, 11], inward=True), hr.boxes_mesh(boxes))
    points = rng.uniform(-0.9, 10.9, (200, 3))
    for lo, hi in boxes:
        points = points[~np.all((points >= lo - 0.01) & (points <= hi + 0.01), axis=1)]
    points = points[:60]
    normals = np.vstack([np.eye(3), -np.eye(3)])[rng.integers(0, 6, len(points))]
    normals[::3] = hr.random_unit(rng, len(normals[::3]))
    for environment in (None, environments()["map"]):
        res = hr.integrate_checked(Scene(vertices, faces), points, normals, outputs=("ao",) + RADIANCE,
                                   resolution=64, environment=environment)
        assert_all_zero(res)


FLOOR = ref.quad([-1e4, -1e4, 0], [2e4, 0, 0], [0, 2e4, 0])


def tilted_normals(count, rng, max_tilt=85):
    tilt = np.radians(rng.uniform(0, max_tilt, count))
    azimuth = rng.uniform(0, 2 * np.pi, count)
    return np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], 1), tilt


@pytest.mark.parametrize("copy", ["same height", "same height reversed", "1e-9 above", "1e-9 above reversed"])
def test_z_fighting_floors_from_above(copy):
    """A huge floor and a copy of it (same height or 1e-9 above; same or reversed winding). Points
    above both (1e-6 .. 1e-3 above the upper one), normals tilted up to 85 degrees: AO =
    (1 + cos t) / 2 as for one floor."""
    v, f = FLOOR
    lift = 1e-9 if "above" in copy else 0.0
    second = (v + [0, 0, lift], f[:, ::-1].copy() if "reversed" in copy else f)
    scene = Scene(*ref.merge(FLOOR, second))
    rng = np.random.default_rng(5)
    normals, tilt = tilted_normals(32, rng)
    heights = lift + np.array([1e-6, 1e-5, 1e-4, 1e-3])[np.arange(32) % 4]
    points = np.column_stack([rng.uniform(-5, 5, 32), rng.uniform(-5, 5, 32), heights])
    res = hr.integrate_checked(scene, points, normals, resolution=512)
    hr.assert_close(points, normals, res["raw_ao"], (1 + np.cos(tilt)) / 2, 2e-4)


@pytest.mark.parametrize("winding", ["same", "reversed"])
def test_point_between_z_fighting_floors(winding):
    """Points 5e-10 above a floor and 5e-10 below its copy 1e-9 higher (a sandwich; 20 x 20 floors
    so the gap's far edges are visible): AO = slab-free ray casting of the two quads, which sees
    only the ring of sky between the layers' edges (almost nothing): within 4e-3."""
    small = ref.quad([-10, -10, 0], [20, 0, 0], [0, 20, 0])
    v, f = small
    upper = (v + [0, 0, 1e-9], f[:, ::-1].copy() if winding == "reversed" else f)
    vertices, faces = ref.merge(small, upper)
    rng = np.random.default_rng(6)
    normals, _ = tilted_normals(12, rng, 89)
    normals[::2] *= [1, 1, -1]  # half of them face down
    points = np.column_stack([rng.uniform(-5, 5, 12), rng.uniform(-5, 5, 12), np.full(12, 5e-10)])
    res = hr.integrate_checked(Scene(vertices, faces), points, normals, resolution=256)
    expected = [ref.reference_ao(vertices, faces, p, n, 128) for p, n in zip(points, normals)]
    hr.assert_close(points, normals, res["raw_ao"], expected, RAY_TOLERANCE)
