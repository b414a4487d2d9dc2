#pragma once
/// \file lone_search.h
/// The contour search of shade points that have no neighbours to share one with (scattered points:
/// a low-poly prop's vertices in a dense scene, the texels of a small target far apart).
///
/// Seen from one point, a dense mesh has thousands of contour edges, but only a few per cent of
/// them cross one of its u-isolines or the anchor's line v = 0 (Section 3.3): the others lie inside
/// one strip between two isolines and on one side of v = 0 (or wholly below the horizon), put no
/// crossing in any bucket and change no start depth. So the walk of the dual BVH leaves out, besides
/// the nodes that hold no contour edge of the point, every node whose bounding sphere lies strictly
/// inside one strip and off v = 0 as the point sees it, and at the leaves every contour edge that
/// does. What it keeps is a superset of what the exact projection needs: where rounding could
/// decide, an edge is kept, so results are bit-identical to a search that keeps every contour edge.
///
/// At a leaf, most edges are shown quiet from a copy of their end points packed beside the tree
/// (6 bytes each, in leaf order, eight edges at a time), before their faces and exact end points
/// are loaded; only the rest take the exact contour and quiet tests, in a second pass that asks
/// for their records ahead of their turn.
///
/// Up to kLonePacket points walk the tree together, breadth first: each node is read from memory
/// once for all the points that reach it (a lone point's walk otherwise waits on a cache miss at
/// nearly every node), and the children are asked for a few nodes ahead of their turn. Which points
/// walk together changes nothing but the time.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "vec.h"

namespace sb {

/// Most points that walk the dual BVH together (one bit each in a 64-bit mask).
constexpr size_t kLonePacket = 64;

/// A shade point searched on its own.
struct LonePoint {
    Vec3 p;                          ///< normalised coordinates (off its surface)
    Vec3 normal;                     ///< unit; with a tangent-frame search, nodes below its tangent plane go
    Frame frame;                     ///< the frame of its octahedral map
    double max_distance = INFINITY;  ///< geometry farther than this does not count (infinite: unbounded)
};

struct Mesh;

/// A run of consecutive special edges (Mesh::special_edges: boundary, non-manifold and mis-wound
/// edges, which every point tests) and a ball (single precision) about all their end points. A
/// lone point that sees the ball quiet (projected_edge_is_quiet of any edge within it) skips the
/// run's edges before their contour tests: on a sculpt's open boundary they are thousands, each
/// an exact plane test at every point, and nearly all quiet.
struct SpecialEdgeRun {
    float origin[3];
    float radius;  ///< every end point of the run lies within it of origin (rounded up)
    uint32_t first, count;
};

/// Special edges in one run (consecutive in Mesh::special_edges, which keeps the mesh's edge order).
constexpr uint32_t kSpecialRunEdges = 8;

/// The runs of the mesh's special edges, in their order.
std::vector<SpecialEdgeRun> special_edge_runs(const Mesh& mesh);

/// Work counters of one lone point's search.
struct LoneSearchStats {
    int32_t nodes_visited = 0;  ///< dual BVH child nodes tested for this point (four per node read)
    int32_t edges_tested = 0;   ///< leaf edges that reached this point (most left out as quiet by their
                                ///< packed end points, before their contour test), and every special
                                ///< edge (most left out with their run)
};

/// Memory a lone search reuses from call to call.
struct LoneSearchScratch {
    struct NodeVisit {
        uint32_t node;
        uint64_t points;  ///< bit i: points[i] reached it
    };
    struct LeafVisit {
        uint32_t first, count;
        uint64_t points;
        float origin[3], radius;  ///< the leaf's bounding sphere (its end points' packing frame)
    };
    struct Survivor {
        uint32_t edge;   ///< leaf edge
        uint32_t point;  ///< the point it is not quiet at
    };
    /// Up to eight edges of a leaf, to test at one point from their packed end points.
    struct LaneGroup {
        float frame[12];  ///< the leaf's origin in the point's frame, one packed step along each axis
        float ball;       ///< how far an end point may lie from where it decodes to
        uint32_t first;   ///< its first leaf edge
        uint32_t lanes;   ///< edges in it
        uint32_t point;
    };
    std::vector<NodeVisit> queue;
    std::vector<LeafVisit> leaves;
    std::vector<LaneGroup> groups;
    std::vector<uint32_t> group_masks;
    std::vector<Survivor> survivors;  ///< leaf edges left for the exact tests
};

/// Whether the projected edge from a to b (frame coordinates of its end points relative to the
/// shade point, computed as the exact projection computes them) adds nothing to the sweep at K =
/// 2 half_k: both ends strictly inside one strip between isolines and on one side of the line
/// v = 0 (and, in the tangent frame, above the horizon), or, in the tangent frame, both strictly
/// below the horizon. Margins far above double rounding keep it conservative: false where
/// rounding could decide.
bool projected_edge_is_quiet(Vec3 a, Vec3 b, bool tangent, double half_k);

}  // namespace sb
