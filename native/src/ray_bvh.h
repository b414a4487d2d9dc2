#pragma once
/// \file ray_bvh.h
/// A 3D BVH over the mesh's faces for the one anchoring ray per shade point: it counts how many
/// faces a ray crosses (the absolute depth complexity in one direction), with a watertight test.
/// It also finds the closest face a ray hits, which maps one surface onto another (selected to
/// active bakes).

#include <cmath>
#include <cstdint>
#include <vector>

#include "mesh.h"
#include "thread_pool.h"

namespace sb {

/// Result of counting ray crossings.
struct RayCount {
    int crossings = 0;       ///< faces hit at t > 0
    bool ambiguous = false;  ///< the ray passes within rounding of an edge, a vertex, its origin or a face's plane
};

/// The closest face a ray hits.
struct RayHit {
    int64_t face = -1;                 ///< kept face index (Mesh::faces), -1: no hit
    double t = 0.0;                    ///< ray parameter of the hit
    double barycentric[3] = {0, 0, 0}; ///< weights of the face's corners 0, 1, 2 at the hit
};

/// Counts ray-face crossings.
class RayBvh {
public:
    /// Builds the tree over mesh.faces on the threads of `pool` (the tree does not depend on their
    /// number). The mesh must outlive this object.
    RayBvh(const Mesh& mesh, ThreadPool& pool);

    /// Counts the faces crossed by the ray origin + t * direction, 0 < t <= t_max (normalised
    /// coordinates); a crossing within rounding of t_max makes the count ambiguous.
    RayCount count_crossings(Vec3 origin, Vec3 direction, double t_max = INFINITY) const;

    /// Appends the faces whose bounding boxes meet the sphere of `radius` about `centre` and are
    /// not wholly below the plane through it with normal `normal` (a conservative superset).
    void faces_crossing_sphere(Vec3 centre, double radius, Vec3 normal, std::vector<uint32_t>& out) const;

    /// The closest face hit by origin + t * direction with 0 <= t <= t_max, from either side
    /// (normalised coordinates). Watertight: a ray through a shared edge or vertex hits one of
    /// the faces there; equal t goes to the face first in the input, so the answer does not depend on
    /// the traversal. A ray in a face's plane does not hit it.
    RayHit closest_hit(Vec3 origin, Vec3 direction, double t_max) const;

    /// Appends the faces whose bounds meet the box [lo, hi] to `out`.
    void faces_in_box(Vec3 lo, Vec3 hi, std::vector<uint32_t>& out) const;

    /// Appends the faces that pass within `tolerance` of p (their plane, inside their bounding
    /// box) to `out`; returns whether there were any.
    bool faces_near(Vec3 p, double tolerance, std::vector<uint32_t>& out) const;

    /// Number of tree nodes.
    size_t node_count() const { return nodes_.size(); }

private:
    struct Node;
    // Depth-first walk: visits the faces of every leaf whose ancestors all pass node_test.
    template <class NodeTest, class FaceVisit>
    void walk(NodeTest&& node_test, FaceVisit&& visit_face) const;

    // Bounds in single precision, rounded outwards (32 bytes a node).
    struct Node {
        float lo[3], hi[3];
        uint32_t index, count;
    };
    const Mesh& mesh_;
    std::vector<Node> nodes_;
    std::vector<uint32_t> leaf_faces_;
};

}  // namespace sb
