"""The scene numbers its edges as the dual BVH's leaves hold them (special edges after them): every
query that names edges must still name the right input edges, each in its canonical orientation.

The mesh mixes every kind of edge, in an order where the special ones fall between manifold ones in
build_mesh's numbering and the tree's leaf order scrambles the rest: a sphere with holes (boundary
edges), a few faces flipped (mis-wound edges), fins on three of its edges (non-manifold), welded
duplicate vertices, a degenerate face and the triangles shuffled. The reference is the geometric
brute-force scan of tests/reference.py (numpy, no part of the core)."""
import numpy as np

from addon.core import Scene
from tests import reference as ref


def mixed_edge_mesh(rng):
    vertices, faces = ref.uv_sphere(1.0, [0, 0, 0], 32, 16)
    vertices, faces = np.asarray(vertices, float), np.asarray(faces, np.int64)
    keep = np.ones(len(faces), bool)
    keep[rng.choice(len(faces), 12, replace=False)] = False  # holes: boundary edges
    faces = faces[keep]
    flipped = rng.choice(len(faces), 6, replace=False)
    faces[flipped] = faces[flipped][:, ::-1]  # mis-wound edges around them
    # Fins: a third face on an edge of the sphere (non-manifold), pointing outwards.
    fins = []
    for face in faces[rng.choice(len(faces), 3, replace=False)]:
        a, b = vertices[face[0]], vertices[face[1]]
        tip = 0.5 * (a + b) * 1.6
        vertices = np.vstack([vertices, tip])
        fins.append([face[0], face[1], len(vertices) - 1])
    # Duplicates of some vertices (welded back by position), used by a few faces.
    duplicated = rng.choice(len(vertices), 20, replace=False)
    copies = len(vertices) + np.arange(len(duplicated))
    vertices = np.vstack([vertices, vertices[duplicated]])
    faces = np.vstack([faces, fins, [[faces[0][0], faces[0][1], faces[0][0]]]])  # and a degenerate face
    for original, copy in zip(duplicated, copies):
        users = np.flatnonzero((faces == original).any(axis=1))[:2]
        faces[users] = np.where(faces[users] == original, copy, faces[users])
    return vertices, faces[rng.permutation(len(faces))]


def contours(scene, point, normal=None, brute_force=False):
    pairs, changes = scene.contour_edges(point, normal, brute_force=brute_force)
    found = {(int(a), int(b)): int(c) for (a, b), c in zip(pairs, changes)}
    assert len(found) == len(pairs)  # no edge named twice
    return found


def test_contour_edges_name_the_input_edges_after_renumbering():
    rng = np.random.default_rng(22)
    vertices, faces = mixed_edge_mesh(rng)
    reference = ref.BruteForceContours(vertices, faces)
    # Edges with other than two faces (boundary and non-manifold), in the reference's naming.
    faces_per_edge = (reference.opposite >= 0).sum(axis=1)
    special = {(int(a), int(b)) for (a, b), count in zip(reference.edges, faces_per_edge) if count != 2}
    referenced = np.unique(vertices[np.unique(faces)], axis=0)
    with Scene(vertices, faces) as scene:
        info = scene.info
        assert info["boundary_edges"] > 0 and info["miswound_edges"] > 0 and info["nonmanifold_edges"] >= 3
        assert info["degenerate_faces"] == 1 and info["welded_vertices"] == len(referenced)
        assert info["dual_bvh_nodes"] > 20  # a tree of many levels: its leaf order is not the input's
        special_seen = 0
        for _ in range(60):
            p = rng.uniform(-1.8, 1.8, 3)
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            expected = reference(p)
            special_seen += len(special & set(expected))
            assert contours(scene, p) == expected
            assert contours(scene, p, brute_force=True) == expected
            assert contours(scene, p, n) == reference(p, n)
        assert special_seen > 0  # special edges were among the contour edges checked


def test_integration_over_mixed_edges_equals_the_brute_force_scan():
    rng = np.random.default_rng(23)
    vertices, faces = mixed_edge_mesh(rng)
    # Scattered points (searched alone) and a run of neighbours (a cluster), outside and inside.
    directions = rng.normal(size=(48, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = np.where(np.arange(48) % 2 == 0, 1.3, 0.7)
    points = np.vstack([directions * radii[:, None], 0.5 + 1e-3 * rng.uniform(size=(64, 3))])
    normals = np.vstack([directions, np.tile([0.0, 0.0, 1.0], (64, 1))])
    with Scene(vertices, faces) as scene:
        for resolution in (16, 64):
            fast = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution, threads=2)
            slow = scene.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=resolution, threads=1,
                                   contour_search="brute_force")
            assert np.array_equal(fast["ao"], slow["ao"]) and np.array_equal(fast["bent_normal"], slow["bent_normal"])


def test_ao_through_the_holes_matches_ray_casting():
    # Inside the sphere the sky is seen through its holes only, whose rims are boundary edges (the
    # special edges, which the core names after the tree's): wrong end points would show here, and
    # a brute-force search of the core itself would share them.
    rng = np.random.default_rng(24)
    vertices, faces = mixed_edge_mesh(rng)
    directions = rng.normal(size=(8, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points, normals = 0.6 * directions, directions
    with Scene(vertices, faces) as scene:
        ao = scene.integrate(points, normals, resolution=128, threads=1)["ao"]
    expected = [ref.reference_ao(vertices, faces, p, n, strata=96) for p, n in zip(points, normals)]
    assert max(expected) > 0.01  # some of them see the sky
    assert np.max(np.abs(ao - expected)) < 0.003  # 8e-4 measured: stratified rays, K = 128
