#pragma once
/// \file mesh.h
/// The occluder mesh as the visibility core needs it: welded, normalised, degenerate faces dropped,
/// unit face planes, and every edge with its incident faces and their orientation along the edge.
///
/// Consistency rule: whether a face is front- or back-facing from a point p is decided once, by the
/// sign of plane_value(face plane, p) (zero counts as front). Every edge's contour test and depth-
/// complexity change is derived from those per-face signs, so the contour set seen from p is always
/// the boundary of some assignment of facings, and the depth complexity swept along any path is
/// path-independent even when p lies (nearly) in the plane of a face.

#include <array>
#include <cfloat>
#include <cstdint>
#include <string>
#include <vector>

#include "thread_pool.h"
#include "vec.h"

namespace sb {

/// A face incident to an edge: sigma is +1 when the face's winding runs along the edge's
/// canonical direction (from its lower to its higher vertex index), -1 when it runs against it.
struct EdgeFace {
    uint32_t face;
    int32_t sigma;
};

/// An edge with exactly two incident faces: the edges the dual-space BVH holds.
struct DualEdge {
    uint32_t edge;      ///< index into Mesh::edges
    EdgeFace f1, f2;
};

/// Facing of face `face` seen from p: +1 front (or in the plane), -1 back.
inline int face_sign(const std::vector<Vec4>& planes, uint32_t face, Vec3 p) {
    return plane_value(planes[face], p) >= 0.0 ? 1 : -1;
}

/// Change of depth complexity when a direction crosses the edge's great-circle arc towards the
/// positive side of the plane through p with normal cross(a - p, b - p) (a, b in canonical order):
/// each incident face adds or removes itself. Zero means the edge is not a contour edge.
inline int depth_change(const std::vector<Vec4>& planes, const EdgeFace* faces, int count, Vec3 p) {
    int change = 0;
    for (int i = 0; i < count; ++i) change -= faces[i].sigma * face_sign(planes, faces[i].face, p);
    return change;
}

/// Bound on the rounding error of plane_value() at a point of the face (a, b, c) (in winding order,
/// as its plane was built): the unit normal from cross(b - a, c - a) is off by about
/// eps |b - a| |c - a| / |cross| in angle, which a point up to the longest edge away turns into a
/// distance. A few eps of the edge length for a well-shaped triangle; large for slivers.
inline double plane_error(Vec3 a, Vec3 b, Vec3 c) {
    const Vec3 e1 = b - a, e2 = c - a;
    const double longest = max_of(length(e1), max_of(length(e2), length(c - b)));
    return 4.0 * DBL_EPSILON * length(e1) * length(e2) * longest / length(cross(e1, e2));
}

/// Counts that describe what the mesh build kept and dropped.
struct MeshStats {
    int64_t input_vertices = 0, input_faces = 0;
    int64_t welded_vertices = 0;     ///< distinct positions among referenced vertices
    int64_t faces = 0;               ///< faces kept
    int64_t degenerate_faces = 0;    ///< zero-area or repeated-index faces dropped
    int64_t edges = 0;
    int64_t dual_edges = 0;          ///< two faces, consistent winding: searched through the BVH
    int64_t boundary_edges = 0, nonmanifold_edges = 0, miswound_edges = 0;  ///< always tested
};

/// The preprocessed occluder mesh, in normalised coordinates (world = centre + scale * local).
struct Mesh {
    Vec3 centre;
    double scale = 1.0;

    std::vector<Vec3> positions;                 ///< welded vertices, normalised coordinates (Scene
                                                 ///< renumbers them as its dual BVH reads them)
    std::vector<uint32_t> representative;        ///< welded vertex -> smallest input index at that position
    /// Kept faces, welded indices, input winding; Scene renumbers them in the order its dual BVH
    /// reads them (face_input_index gives a face's triangle in the input).
    std::vector<std::array<uint32_t, 3>> faces;
    std::vector<uint32_t> face_input_index;      ///< kept face -> input triangle index
    std::vector<Vec4> planes;                    ///< unit-normal plane of each kept face (its winding)
    double max_plane_error = 0.0;                ///< largest plane_error() of the kept faces
    /// Canonical end points of every edge (lower, higher welded index as build_mesh numbered them).
    /// Scene numbers the edges as its dual BVH's leaves hold them (renumber_edges): leaf edge i is
    /// edge i, and the special edges follow in their order, so the tree keeps no copy of them.
    std::vector<std::array<uint32_t, 2>> edges;

    std::vector<DualEdge> dual_edges;            ///< manifold, consistently wound edges (until the dual BVH takes them)
    std::vector<uint32_t> special_edges;         ///< boundary, non-manifold and mis-wound edges
    std::vector<uint32_t> special_offsets;       ///< CSR offsets into special_faces (size + 1)
    std::vector<EdgeFace> special_faces;

    MeshStats stats;

    /// Maps a world-space point into normalised coordinates.
    Vec3 to_local(Vec3 world) const { return (world - centre) / scale; }
};

/// The unit-normal plane of the face (a, b, c) in its winding: Mesh::planes holds these.
Vec4 face_plane(Vec3 a, Vec3 b, Vec3 c);

/// Renumbers the kept faces and the welded vertices: face f becomes new_face[f] and vertex v
/// new_vertex[v] (permutations), in every array that names them. An edge keeps the order of its end
/// points (so its orientation, and every sign derived from it, stays as build_mesh made it). Each
/// array is moved through a copy of itself in blocks on `pool`, one array at a time (the planes are
/// computed again instead, the same bit for bit), so the result does not depend on the threads.
void renumber_mesh(Mesh& mesh, const std::vector<uint32_t>& new_face, const std::vector<uint32_t>& new_vertex,
                   ThreadPool& pool);

/// Renumbers the edges: `leading_edges` (old indices) become edges 0, 1, ..., and the special edges
/// follow in their order, in Mesh::edges and Mesh::special_edges; together they must name every
/// edge once. Each edge keeps its end points in their order (so its orientation, and every sign
/// derived from it). Gathered into a copy in blocks on `pool`.
void renumber_edges(Mesh& mesh, const std::vector<uint32_t>& leading_edges, ThreadPool& pool);

/// Builds the mesh from world-space vertices (n x 3) and triangles (m x 3, indices into vertices).
/// Returns false with a message when the input is unusable (indices out of range, non-finite).
/// The faces' planes are computed in blocks on `pool` (the same mesh on any thread count).
bool build_mesh(const double* vertices, int64_t vertex_count, const int64_t* triangles,
                int64_t triangle_count, Mesh& mesh, std::string& error, ThreadPool& pool);

}  // namespace sb
