#include "lone_search.h"

#include <algorithm>
#include <cmath>

#include "dual_bvh.h"

namespace sb {
namespace {

// Relative slack of the single-precision node tests, as in DualBvh::find_contours: far above the
// rounding of p, of p - origin and of the frame rows to single precision (a few 1e-7 of the terms).
constexpr float kFloatSlack = 1e-5f;
// Margin of the strip test of a node, in strips: far above the rounding of u (a few 1e-7) times K / 2.
constexpr float kNodeStripMargin = 1e-3f;
// Margins of the edge test (double precision, relative): far above its rounding (a few 1e-16).
constexpr double kEdgeMargin = 1e-9;
constexpr double kEdgeStripMargin = 1e-6;  // in strips

// A hint to start loading the cache lines of [address, address + bytes) (no effect on results).
inline void prefetch_bytes(const void* address, size_t bytes) {
#if defined(__GNUC__) || defined(__clang__)
    const char* first = static_cast<const char*>(address);
    for (size_t offset = 0; offset < bytes; offset += 64) __builtin_prefetch(first + offset);
    __builtin_prefetch(first + bytes - 1);
#else
    (void)address;
    (void)bytes;
#endif
}

// Nodes asked for this many visits ahead of their turn in the breadth-first queue, and leaves' edges
// this many leaves ahead.
constexpr size_t kNodesAhead = 16;
constexpr size_t kLeavesAhead = 8;

}  // namespace

bool projected_edge_is_quiet(Vec3 a, Vec3 b, bool tangent, double half_k) {
    const double norm_a = std::fabs(a.x) + std::fabs(a.y) + std::fabs(a.z);
    const double norm_b = std::fabs(b.x) + std::fabs(b.y) + std::fabs(b.z);
    const double margin_a = kEdgeMargin * norm_a, margin_b = kEdgeMargin * norm_b;
    auto above = [&](double za, double zb) { return za > margin_a && zb > margin_b; };
    auto below = [&](double za, double zb) { return za < -margin_a && zb < -margin_b; };
    // Wholly below the horizon: the tangent frame's clip drops it.
    if (tangent && below(a.z, b.z)) return true;
    // One side of v = 0 (the plane y = 0) and, in the tangent frame, above the horizon (no clip);
    // in the world frame one diamond.
    if (!(above(a.y, b.y) || below(a.y, b.y))) return false;
    if (!(above(a.z, b.z) || (!tangent && below(a.z, b.z)))) return false;
    // One strip: with t = (u + 1) K / 2 + 1/2, isoline i sits at t = i + 1 (to rounding); t > 0, so
    // truncation floors it (std::floor is a library call without SSE4.1).
    const double ta = (a.x / norm_a + 1.0) * half_k + 0.5, tb = (b.x / norm_b + 1.0) * half_k + 0.5;
    return int64_t(min_of(ta, tb) - kEdgeStripMargin) == int64_t(max_of(ta, tb) + kEdgeStripMargin);
}

// A lone point's values for the single-precision node tests.
struct DualBvh::PacketPoint {
    float p[3];
    float n[3];      // zero without the half-space test
    float magnitude; // |p|_1 + 1, for the rounding bounds
    float ball;      // max_distance rounded up (infinite: no test)
    float rows[9];   // the frame's rows
    float half_k;
};

unsigned DualBvh::lone_children(const Node4& node, const PacketPoint& point) const {
    const float px = point.p[0], py = point.p[1], pz = point.p[2];
    const float nx = point.n[0], ny = point.n[1], nz = point.n[2];
    const float magnitude = point.magnitude, ball = point.ball, half_k = point.half_k;
    const float* r = point.rows;
    int open[4];
    // All four children at once (a branch-free loop the compiler vectorises).
    for (int c = 0; c < 4; ++c) {
        // The tests of find_contours: the dual box meets the point's hyperplane, the bounding sphere
        // reaches above its tangent plane and into its ball.
        const float qx = px - node.origin[0][c], qy = py - node.origin[1][c], qz = pz - node.origin[2][c];
        const float ax = std::fabs(qx), ay = std::fabs(qy), az = std::fabs(qz);
        const float at_center = node.center[3][c] + qx * node.center[0][c] + qy * node.center[1][c] + qz * node.center[2][c];
        const float support = node.half_extent[3][c] + ax * node.half_extent[0][c] + ay * node.half_extent[1][c] +
                              az * node.half_extent[2][c];
        const float slack = kFloatSlack * (ax + ay + az + magnitude) * node.scale[c];
        const float depth = nx * qx + ny * qy + nz * qz;
        const float sphere_slack = kFloatSlack * (ax + ay + az + magnitude + node.radius[c]);
        const float distance2 = qx * qx + qy * qy + qz * qz;
        const float reach = node.radius[c] + ball + sphere_slack;
        const bool contour = (std::fabs(at_center) <= support + slack) & (depth <= node.radius[c] + sphere_slack) &
                             (distance2 <= reach * reach);
        // The bounding sphere in the point's frame (centre origin - p = -q), widened by the slack:
        // quiet when it lies off the plane y = 0 and its octahedral u (octahedral_u_range of its
        // box) stays inside one strip.
        const float cx = -(r[0] * qx + r[1] * qy + r[2] * qz);
        const float cy = -(r[3] * qx + r[4] * qy + r[5] * qz);
        const float cz = -(r[6] * qx + r[7] * qy + r[8] * qz);
        const float radius = node.radius[c] + sphere_slack;
        const float acy = std::fabs(cy), acz = std::fabs(cz);
        const float side_least = std::max(acy - radius, 0.0f) + std::max(acz - radius, 0.0f);
        const float side_most = acy + acz + 2.0f * radius;
        const float hx = cx + radius, lx = cx - radius;
        // u is largest at x = hx with the least |y| + |z| when hx > 0, the most otherwise (and the
        // reverse for the smallest at lx); both denominators are positive, as radius is.
        const float top = std::fabs(hx) + (hx > 0.0f ? side_least : side_most);
        const float bottom = std::fabs(lx) + (lx < 0.0f ? side_least : side_most);
        const float t_lo = (lx / bottom + 1.0f) * half_k + (0.5f - kNodeStripMargin);  // > 0: truncation floors
        const float t_hi = (hx / top + 1.0f) * half_k + (0.5f + kNodeStripMargin);
        const bool quiet = (acy > radius) & (int(t_lo) == int(t_hi));
        open[c] = contour & !quiet & (node.count[c] != kEmpty);
    }
    return unsigned(open[0]) | unsigned(open[1]) << 1 | unsigned(open[2]) << 2 | unsigned(open[3]) << 3;
}

void DualBvh::find_lone_contours(const LonePoint* points, size_t count, bool tangent, const IsolineTable& isolines,
                                 LoneSearchScratch& scratch, std::vector<ContourEdge>* out,
                                 LoneSearchStats* stats) const {
    count = std::min(count, kLonePacket);
    const double half_k = isolines.half_k;
    PacketPoint packet[kLonePacket];
    for (size_t i = 0; i < count; ++i) {
        const LonePoint& lone = points[i];
        PacketPoint& point = packet[i];
        for (int k = 0; k < 3; ++k) {
            point.p[k] = float(lone.p[k]);
            point.n[k] = tangent ? float(lone.normal[k]) : 0.0f;
        }
        point.magnitude = std::fabs(point.p[0]) + std::fabs(point.p[1]) + std::fabs(point.p[2]) + 1.0f;
        point.ball = lone.max_distance < INFINITY ? round_up_to_float(lone.max_distance) : INFINITY;
        const Vec3 rows[3] = {lone.frame.row0, lone.frame.row1, lone.frame.row2};
        for (int k = 0; k < 3; ++k)
            for (int axis = 0; axis < 3; ++axis) point.rows[3 * k + axis] = float(rows[k][axis]);
        point.half_k = float(half_k);
        out[i].clear();
        stats[i] = LoneSearchStats{};
    }
    // Non-manifold, boundary and mis-wound edges: tested at every point.
    auto keep = [&](size_t i, const ContourEdge& edge) {
        const LonePoint& lone = points[i];
        const Vec3 a = lone.frame.to_local(edge.a - lone.p), b = lone.frame.to_local(edge.b - lone.p);
        if (!projected_edge_is_quiet(a, b, tangent, half_k)) out[i].push_back(edge);
    };
    for (size_t i = 0; i < count; ++i)
        for (size_t s = 0; s < mesh_.special_edges.size(); ++s) {
            ++stats[i].edges_tested;
            const int change = special_change(uint32_t(s), points[i].p);
            if (change != 0) keep(i, contour(mesh_.special_edges[s], change));
        }
    if (nodes_.empty() || count == 0) return;

    // Breadth first over (node, the points that reached it).
    std::vector<LoneSearchScratch::NodeVisit>& queue = scratch.queue;
    std::vector<LoneSearchScratch::LeafVisit>& leaves = scratch.leaves;
    queue.clear();
    leaves.clear();
    queue.push_back({0, count == 64 ? ~uint64_t(0) : (uint64_t(1) << count) - 1});
    for (size_t head = 0; head < queue.size(); ++head) {
        if (head + kNodesAhead < queue.size()) prefetch_bytes(&nodes_[queue[head + kNodesAhead].node], sizeof(Node4));
        const Node4& node = nodes_[queue[head].node];
        uint64_t reached[4] = {0, 0, 0, 0};
        for (uint64_t mask = queue[head].points; mask != 0; mask &= mask - 1) {
            const int i = __builtin_ctzll(mask);
            stats[i].nodes_visited += 4;
            const unsigned open = lone_children(node, packet[i]);
            for (int c = 0; c < 4; ++c) reached[c] |= uint64_t((open >> c) & 1u) << i;
        }
        for (int c = 0; c < 4; ++c) {
            if (reached[c] == 0) continue;
            if (node.count[c] == 0) queue.push_back({node.index[c], reached[c]});
            else leaves.push_back({node.index[c], node.count[c], reached[c]});
        }
    }
    // The leaves' edges, with those a few leaves ahead asked for while these are tested.
    auto prefetch_leaf = [&](const LoneSearchScratch::LeafVisit& leaf) {
        prefetch_bytes(&leaf_edges_[leaf.first], leaf.count * sizeof(LeafEdge));
        prefetch_bytes(&mesh_.edges[leaf.first], leaf.count * sizeof(mesh_.edges[0]));
    };
    for (size_t r = 0; r < leaves.size() && r < kLeavesAhead; ++r) prefetch_leaf(leaves[r]);
    for (size_t r = 0; r < leaves.size(); ++r) {
        if (r + kLeavesAhead < leaves.size()) prefetch_leaf(leaves[r + kLeavesAhead]);
        // Half as far ahead (their edges have arrived by now), the faces' planes and end points
        // (a leaf a lone point reaches holds mostly its contour edges, whose ends it projects).
        if (r + kLeavesAhead / 2 < leaves.size()) {
            const LoneSearchScratch::LeafVisit& ahead = leaves[r + kLeavesAhead / 2];
            for (uint32_t e = ahead.first; e < ahead.first + ahead.count; ++e) {
                prefetch_edge_data(leaf_edges_[e]);
                prefetch_bytes(&mesh_.positions[leaf_vertices(e)[0]], sizeof(Vec3));
                prefetch_bytes(&mesh_.positions[leaf_vertices(e)[1]], sizeof(Vec3));
            }
        }
        const LoneSearchScratch::LeafVisit leaf = leaves[r];
        for (uint64_t mask = leaf.points; mask != 0; mask &= mask - 1) {
            const int i = __builtin_ctzll(mask);
            const LonePoint& lone = points[i];
            stats[i].edges_tested += int32_t(leaf.count);
            for (uint32_t e = leaf.first; e < leaf.first + leaf.count; ++e) {
                const LeafEdge& edge = leaf_edges_[e];
                const int change = leaf_change(edge, lone.p);
                if (change == 0) continue;
                const Vec3 a = lone.frame.to_local(mesh_.positions[leaf_vertices(e)[0]] - lone.p);
                const Vec3 b = lone.frame.to_local(mesh_.positions[leaf_vertices(e)[1]] - lone.p);
                if (projected_edge_is_quiet(a, b, tangent, half_k)) continue;
                out[i].push_back(leaf_contour(e, change));
            }
        }
    }
}

}  // namespace sb
