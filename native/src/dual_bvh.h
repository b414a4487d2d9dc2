#pragma once
/// \file dual_bvh.h
/// The 4D dual-space BVH of Section 3.1: every manifold edge is the segment between its two
/// (edge-oriented) face planes, and the edge is a contour edge for p exactly when the segment
/// crosses the hyperplane {f : f . (p, 1) = 0}. Each node also keeps the primal 3D bounds of its
/// edges, so whole nodes below the tangent plane of p are skipped (the visible half-space filter).

#include <cstdint>
#include <vector>

#include "mesh.h"

namespace sb {

/// A contour edge seen from a point, with the change of depth complexity across it (see
/// depth_change in mesh.h).
struct ContourEdge {
    uint32_t edge;
    int32_t depth_change;
};

/// Work counters of contour searches (summed over points).
struct ContourSearchStats {
    int64_t nodes_visited = 0;
    int64_t edges_tested = 0;
};

/// Finds the contour edges of a mesh seen from a point.
class DualBvh {
public:
    /// Builds the tree over mesh.dual_edges. The mesh must outlive this object.
    explicit DualBvh(const Mesh& mesh);

    /// Appends every contour edge of p (normalised coordinates): the manifold ones from the tree and
    /// the always-tested ones. With `half_space_normal`, edges whose endpoints both lie strictly
    /// below the plane through p with that normal may be left out (they cannot be seen above it).
    void find_contours(Vec3 p, const Vec3* half_space_normal, std::vector<ContourEdge>& out,
                       ContourSearchStats& stats) const;

    /// The same result by testing every edge: the reference for tests and benchmarks.
    void find_contours_brute_force(Vec3 p, const Vec3* half_space_normal, std::vector<ContourEdge>& out,
                                   ContourSearchStats& stats) const;

    /// Number of tree nodes.
    size_t node_count() const { return nodes_.size(); }

private:
    struct Node {
        double center[4], half_extent[4];  // dual (plane-space) bounds
        double lo[3], hi[3];               // primal bounds of the edges' endpoints
        uint32_t index, count;             // as BvhNode: children at index, index+1, or leaf range
    };

    bool below_half_space(const double lo[3], const double hi[3], Vec3 p, Vec3 n) const;
    void test_special_edges(Vec3 p, const Vec3* half_space_normal, std::vector<ContourEdge>& out,
                            ContourSearchStats& stats) const;
    bool edge_below(uint32_t edge, Vec3 p, Vec3 n) const;

    const Mesh& mesh_;
    std::vector<Node> nodes_;
    std::vector<DualEdge> leaf_edges_;  // dual edges in leaf order
};

}  // namespace sb
