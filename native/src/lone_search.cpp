#include "lone_search.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "box.h"
#include "dual_bvh.h"
#include "simd.h"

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

// Float rounding of t = (u + 1) K / 2 + 1/2 itself grows with K (t reaches K + 1/2): a few ulps of
// it, in strips, per unit of K / 2 (about 1e-3 strips at K = 8192).
constexpr float kStripRounding = 4e-6f;

// Whether a ball (centre c in the point's frame, radius > 0) lies off the plane y = 0, and the
// range [t_lo, t_hi] of t = (u + 1) K / 2 + 1/2 over it, widened by the margins; both are > 0, so
// truncation floors them.
struct BallStrips {
    bool off_anchor;
    float t_lo, t_hi;
};
inline BallStrips ball_strips(float cx, float cy, float cz, float radius, float half_k, float margin) {
    const float acy = std::fabs(cy), acz = std::fabs(cz);
    const float side_least = std::max(acy - radius, 0.0f) + std::max(acz - radius, 0.0f);
    const float side_most = acy + acz + 2.0f * radius;
    const float hx = cx + radius, lx = cx - radius;
    // u is largest at x = hx with the least |y| + |z| when hx > 0, the most otherwise (and the
    // reverse for the smallest at lx); both denominators are positive, as radius is.
    const float top = std::fabs(hx) + (hx > 0.0f ? side_least : side_most);
    const float bottom = std::fabs(lx) + (lx < 0.0f ? side_least : side_most);
    return {acy > radius, (lx / bottom + 1.0f) * half_k + (0.5f - margin), (hx / top + 1.0f) * half_k + (0.5f + margin)};
}

// Whether the leaf edge from a to b (its packed end points decoded into the point's frame, each
// within `ball` of the true end point) adds nothing to the sweep, shown with room for the
// double-precision test's margins: then projected_edge_is_quiet() holds for it too (the same
// conditions, each met with the margin of the node test). Branch free.
//
// Over a ball of radius r about x (|x|_1 = L > sqrt(3) r), u = x_1 / |x|_1 moves by at most
// (1 + sqrt(3)) r / (L - sqrt(3) r), as |delta|_1 <= sqrt(3) |delta|.
inline bool packed_edge_is_quiet(const float a[3], const float b[3], float ball, bool tangent, float half_k,
                                 float margin) {
    const bool below = tangent & (a[2] < -ball) & (b[2] < -ball);  // wholly below the horizon
    const bool one_side = ((a[1] > ball) & (b[1] > ball)) | ((a[1] < -ball) & (b[1] < -ball));
    const bool one_half = ((a[2] > ball) & (b[2] > ball)) | (!tangent & (a[2] < -ball) & (b[2] < -ball));
    const float spread = 1.7321f * ball;
    const float la = std::fabs(a[0]) + std::fabs(a[1]) + std::fabs(a[2]);
    const float lb = std::fabs(b[0]) + std::fabs(b[1]) + std::fabs(b[2]);
    // Positive denominators: where L - sqrt(3) r < r the width is clamped to 2.73, more than u's
    // whole range [-1, 1], so such an end shows nothing quiet (and la, lb > 0 wherever one_side
    // holds, as |y| > ball there).
    const float da = std::max(la - spread, ball), db = std::max(lb - spread, ball);
    const float ua = a[0] / la, ub = b[0] / lb;
    const float wa = 2.7321f * ball / da, wb = 2.7321f * ball / db;
    const float lo = (std::min(ua - wa, ub - wb) + 1.0f) * half_k + (0.5f - margin);
    const float hi = (std::max(ua + wa, ub + wb) + 1.0f) * half_k + (0.5f + margin);
    return below | (one_side & one_half & (int(std::max(lo, 0.0f)) == int(hi)));
}

// Lanes of the packed test (the builder's leaves hold at most 6 edges; larger ones take several groups).
constexpr int kLeafLanes = 8;

// kLeafLanes packed coordinates as floats (exact: they are integers in [-127, 127]). GCC 12 turns
// the plain loop into a load, a sign extension and a conversion per byte; the vector extension
// gives one of each for all eight lanes.
SB_INLINE void widen_plane(const int8_t* __restrict plane, float* __restrict out) {
#if defined(__GNUC__) || defined(__clang__)
    typedef int8_t Bytes __attribute__((vector_size(kLeafLanes)));
    typedef int16_t Shorts __attribute__((vector_size(2 * kLeafLanes)));
    typedef int32_t Ints __attribute__((vector_size(4 * kLeafLanes)));
    typedef float Floats __attribute__((vector_size(4 * kLeafLanes)));
    Bytes bytes;
    std::memcpy(&bytes, plane, sizeof(bytes));
    // Through 16- and 32-bit integers: GCC 12 widens bytes to floats, or to ints, one at a time.
    const Shorts shorts = __builtin_convertvector(bytes, Shorts);
    const Floats floats = __builtin_convertvector(__builtin_convertvector(shorts, Ints), Floats);
    std::memcpy(out, &floats, sizeof(floats));
#else
    for (int e = 0; e < kLeafLanes; ++e) out[e] = float(plane[e]);
#endif
}

// Which of a block's edges (its six planes of `stride` packed coordinates, kLeafLanes of each
// read, those past its count ignored) are not shown quiet: bit e set for edge e. `frame` holds
// the leaf's origin in the point's frame (3) and one packed step along each axis there (9).
SB_INLINE
unsigned packed_survivors(const int8_t* __restrict packed, size_t stride, const float* __restrict frame, float ball,
                          bool tangent, float half_k, float margin) {
    float ends[6][kLeafLanes];
    for (int k = 0; k < 6; ++k) widen_plane(packed + size_t(k) * stride, ends[k]);
    unsigned keep[kLeafLanes];
    for (int e = 0; e < kLeafLanes; ++e) {
        float a[3], b[3];
        for (int k = 0; k < 3; ++k) {
            a[k] = frame[k] + frame[3 + 3 * k] * ends[0][e] + frame[4 + 3 * k] * ends[1][e] + frame[5 + 3 * k] * ends[2][e];
            b[k] = frame[k] + frame[3 + 3 * k] * ends[3][e] + frame[4 + 3 * k] * ends[4][e] + frame[5 + 3 * k] * ends[5][e];
        }
        // Each lane's own bit, so that the mask is an OR of the lanes (a 0/1 per lane cost a
        // shift per lane after its extraction as well).
        keep[e] = packed_edge_is_quiet(a, b, ball, tangent, half_k, margin) ? 0u : 1u << e;
    }
    unsigned mask = 0;
    for (int e = 0; e < kLeafLanes; ++e) mask |= keep[e];
    return mask;
}

// packed_survivors() of each of `count` lane groups (its lanes past the group's edges cleared).
SB_INLINE
void packed_survivors_of_groups(size_t count, const LoneSearchScratch::LaneGroup* __restrict groups,
                                const int8_t* __restrict packed, bool tangent, float half_k, float margin,
                                uint32_t* __restrict masks) {
    for (size_t g = 0; g < count; ++g) {
        const LoneSearchScratch::LaneGroup& group = groups[g];
        const unsigned keep = packed_survivors(packed + 6 * size_t(group.first), group.lanes, group.frame, group.ball,
                                               tangent, half_k, margin);
        masks[g] = group.lanes < uint32_t(kLeafLanes) ? keep & ((1u << group.lanes) - 1) : keep;
    }
}

// Lane groups tested in one call (a few cache lines of frames, their leaves' ends recently asked for).
constexpr size_t kGroupBatch = 32;

// Nodes asked for this many visits ahead of their turn in the breadth-first queue, and leaves' edges
// this many leaves ahead.
constexpr size_t kNodesAhead = 16;
constexpr size_t kLeavesAhead = 8;
constexpr size_t kSurvivorsAhead = 16;

// A lone point's values for the single-precision node tests.
struct PacketPoint {
    float p[3];
    float n[3];      // zero without the half-space test
    float magnitude; // |p|_1 + 1, for the rounding bounds
    float ball;      // max_distance rounded up (infinite: no test)
    float rows[9];   // the frame's rows
    float half_k;
    float strip_margin;  // of the float strip tests, in strips
};

// Which of a node's four children (bit c for child c) the point must open: the tests of
// DualBvh::find_contours, less the children whose bounding sphere it sees quiet. Node is
// DualBvh::Node4 (a template parameter only because that type is private to DualBvh).
template <class Node>
SB_INLINE unsigned lone_children(const Node& node, const PacketPoint& point, uint32_t empty) {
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
        const BallStrips strips = ball_strips(cx, cy, cz, node.radius[c] + sphere_slack, half_k, point.strip_margin);
        const bool quiet = strips.off_anchor & (int(strips.t_lo) == int(strips.t_hi));
        open[c] = contour & !quiet & (node.count[c] != empty);
    }
    return unsigned(open[0]) | unsigned(open[1]) << 1 | unsigned(open[2]) << 2 | unsigned(open[3]) << 3;
}

// Breadth first over (node, the points that reached it) from the root (`queue` holds it): the
// inner nodes reached go on `queue`, the leaves on `leaves`. A kernel (simd::dispatch) so that the
// node test, inlined here, is compiled for AVX2 too (three-operand forms and broadcasts from
// memory: 27 % fewer instructions in the walk than the baseline's SSE2, the same arithmetic).
template <class Node>
SB_INLINE void walk_lone_nodes(const Node* __restrict nodes, const PacketPoint* __restrict packet, uint32_t empty,
                               std::vector<LoneSearchScratch::NodeVisit>* queue_out,
                               std::vector<LoneSearchScratch::LeafVisit>* leaves_out, LoneSearchStats* stats) {
    std::vector<LoneSearchScratch::NodeVisit>& queue = *queue_out;
    std::vector<LoneSearchScratch::LeafVisit>& leaves = *leaves_out;
    for (size_t head = 0; head < queue.size(); ++head) {
        if (head + kNodesAhead < queue.size()) prefetch_bytes(&nodes[queue[head + kNodesAhead].node], sizeof(Node));
        const Node& node = nodes[queue[head].node];
        uint64_t reached[4] = {0, 0, 0, 0};
        for (uint64_t mask = queue[head].points; mask != 0; mask &= mask - 1) {
            const int i = __builtin_ctzll(mask);
            stats[i].nodes_visited += 4;
            const unsigned open = lone_children(node, packet[i], empty);
            for (int c = 0; c < 4; ++c) reached[c] |= uint64_t((open >> c) & 1u) << i;
        }
        for (int c = 0; c < 4; ++c) {
            if (reached[c] == 0) continue;
            if (node.count[c] == 0) queue.push_back({node.index[c], reached[c]});
            else
                leaves.push_back({node.index[c], node.count[c], reached[c],
                                  {node.origin[0][c], node.origin[1][c], node.origin[2][c]}, node.radius[c]});
        }
    }
}

}  // namespace

std::vector<SpecialEdgeRun> special_edge_runs(const Mesh& mesh) {
    std::vector<SpecialEdgeRun> runs;
    const uint32_t special = uint32_t(mesh.special_edges.size());
    for (uint32_t first = 0; first < special; first += kSpecialRunEdges) {
        SpecialEdgeRun run;
        run.first = first;
        run.count = std::min(kSpecialRunEdges, special - first);
        Box<3> box;
        for (uint32_t s = first; s < first + run.count; ++s)
            for (uint32_t v : mesh.edges[mesh.special_edges[s]]) box.extend_point(mesh.positions[v]);
        // The radius from the rounded origin, rounded up: a bound in exact arithmetic to a few ulps
        // (the node tests' slack covers far more).
        for (int k = 0; k < 3; ++k) run.origin[k] = float(box.center(k));
        const Vec3 origin = {run.origin[0], run.origin[1], run.origin[2]};
        double radius = 0.0;
        for (uint32_t s = first; s < first + run.count; ++s)
            for (uint32_t v : mesh.edges[mesh.special_edges[s]])
                radius = max_of(radius, length(mesh.positions[v] - origin));
        run.radius = round_up_to_float(radius * (1.0 + 1e-12));
        runs.push_back(run);
    }
    return runs;
}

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

void DualBvh::find_lone_contours(const LonePoint* points, size_t count, bool tangent, const IsolineTable& isolines,
                                 const std::vector<SpecialEdgeRun>& special_runs, LoneSearchScratch& scratch,
                                 std::vector<ContourEdge>* out,
                                 LoneSearchStats* stats) const {
    static_assert(kLeafLanes == int(kEndBlock), "a lane group is one block of packed end points");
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
        point.strip_margin = kNodeStripMargin + kStripRounding * point.half_k;
        out[i].clear();
        stats[i] = LoneSearchStats{};
    }
    // Non-manifold, boundary and mis-wound edges: tested at every point.
    auto keep = [&](size_t i, const ContourEdge& edge) {
        const LonePoint& lone = points[i];
        const Vec3 a = lone.frame.to_local(edge.a - lone.p), b = lone.frame.to_local(edge.b - lone.p);
        if (!projected_edge_is_quiet(a, b, tangent, half_k)) out[i].push_back(edge);
    };
    // A run whose ball the point sees quiet (as a leaf's packed end points are shown quiet) adds
    // nothing; the others' edges are tested one by one, in their order.
    for (size_t i = 0; i < count; ++i) {
        const PacketPoint& point = packet[i];
        stats[i].edges_tested += int32_t(mesh_.special_edges.size());
        for (const SpecialEdgeRun& run : special_runs) {
            const float qx = point.p[0] - run.origin[0], qy = point.p[1] - run.origin[1], qz = point.p[2] - run.origin[2];
            const float* rows = point.rows;
            const float centre[3] = {-(rows[0] * qx + rows[1] * qy + rows[2] * qz),
                                     -(rows[3] * qx + rows[4] * qy + rows[5] * qz),
                                     -(rows[6] * qx + rows[7] * qy + rows[8] * qz)};
            const float ball =
                run.radius + kFloatSlack * (std::fabs(qx) + std::fabs(qy) + std::fabs(qz) + point.magnitude + run.radius);
            if (packed_edge_is_quiet(centre, centre, ball, tangent, point.half_k, point.strip_margin)) continue;
            for (uint32_t s = run.first; s < run.first + run.count; ++s) {
                const int change = special_change(s, points[i].p);
                if (change != 0) keep(i, contour(mesh_.special_edges[s], change));
            }
        }
    }
    if (nodes_.empty() || count == 0) return;

    // Breadth first over (node, the points that reached it).
    std::vector<LoneSearchScratch::NodeVisit>& queue = scratch.queue;
    std::vector<LoneSearchScratch::LeafVisit>& leaves = scratch.leaves;
    std::vector<LoneSearchScratch::Survivor>& survivors = scratch.survivors;
    queue.clear();
    leaves.clear();
    survivors.clear();
    queue.push_back({0, count == 64 ? ~uint64_t(0) : (uint64_t(1) << count) - 1});
    simd::dispatch<walk_lone_nodes<Node4>>(nodes_.data(), static_cast<const PacketPoint*>(packet), kEmpty, &queue,
                                           &leaves, stats);
    // Each leaf's edges at each point that reached it are a lane group (or more, past kLeafLanes
    // edges), tested from their packed end points a batch at a time (the kernel overlaps their
    // chains of arithmetic); each group's survivors are kept in order.
    std::vector<LoneSearchScratch::LaneGroup>& groups = scratch.groups;
    std::vector<uint32_t>& masks = scratch.group_masks;
    groups.clear();
    auto test_groups = [&] {
        masks.resize(groups.size());
        const LoneSearchScratch::LaneGroup* batch = groups.data();
        const int8_t* packed = leaf_ends_.data();
        simd::dispatch<packed_survivors_of_groups>(groups.size(), batch, packed, tangent, float(half_k),
                                                   packet[0].strip_margin, masks.data());
        for (size_t g = 0; g < groups.size(); ++g)
            for (uint32_t keep = masks[g]; keep != 0; keep &= keep - 1)
                survivors.push_back({groups[g].first + uint32_t(__builtin_ctz(keep)), groups[g].point});
        groups.clear();
    };
    // The leaves' packed end points, those a few leaves ahead asked for while these are grouped.
    for (size_t r = 0; r < leaves.size() && r < kLeavesAhead; ++r)
        prefetch_bytes(&leaf_ends_[6 * size_t(leaves[r].first)], 6 * size_t(leaves[r].count));
    for (size_t r = 0; r < leaves.size(); ++r) {
        if (r + kLeavesAhead < leaves.size()) {
            const LoneSearchScratch::LeafVisit& ahead = leaves[r + kLeavesAhead];
            prefetch_bytes(&leaf_ends_[6 * size_t(ahead.first)], 6 * size_t(ahead.count));
        }
        const LoneSearchScratch::LeafVisit leaf = leaves[r];
        for (uint64_t mask = leaf.points; mask != 0; mask &= mask - 1) {
            const int i = __builtin_ctzll(mask);
            const PacketPoint& point = packet[i];
            stats[i].edges_tested += int32_t(leaf.count);
            // The leaf's origin in the point's frame, and there one packed step along each axis;
            // an end point lies within `ball` of where it decodes to (sqrt(3) / 2 steps of
            // packing, and the slack of the node tests for single precision).
            const float qx = point.p[0] - leaf.origin[0], qy = point.p[1] - leaf.origin[1], qz = point.p[2] - leaf.origin[2];
            const float* rows = point.rows;
            const float cx = -(rows[0] * qx + rows[1] * qy + rows[2] * qz);
            const float cy = -(rows[3] * qx + rows[4] * qy + rows[5] * qz);
            const float cz = -(rows[6] * qx + rows[7] * qy + rows[8] * qz);
            const float step = leaf.radius / kEndStep;
            LoneSearchScratch::LaneGroup group;
            group.frame[0] = cx;
            group.frame[1] = cy;
            group.frame[2] = cz;
            for (int k = 0; k < 9; ++k) group.frame[3 + k] = step * rows[k];
            group.ball =
                step + kFloatSlack * (std::fabs(qx) + std::fabs(qy) + std::fabs(qz) + point.magnitude + leaf.radius);
            group.point = uint32_t(i);
            // A leaf's edges a lane group at a time (the builder's leaves fit one).
            for (uint32_t base = 0; base < leaf.count; base += kLeafLanes) {
                group.first = leaf.first + base;
                group.lanes = std::min(leaf.count - base, uint32_t(kLeafLanes));
                groups.push_back(group);
            }
        }
        if (groups.size() >= kGroupBatch || r + 1 == leaves.size()) test_groups();
    }
    // The exact tests of the edges not shown quiet, as the contour scan makes them (each point's in
    // leaf order), with the records, then the faces and end points, asked for ahead of their turn.
    for (size_t s = 0; s < survivors.size(); ++s) {
        if (s + kSurvivorsAhead < survivors.size()) {
            const uint32_t ahead = survivors[s + kSurvivorsAhead].edge;
            prefetch_bytes(&leaf_edges_[ahead], sizeof(LeafEdge));
            prefetch_bytes(&mesh_.edges[ahead], sizeof(mesh_.edges[0]));
        }
        if (s + kSurvivorsAhead / 2 < survivors.size()) {
            const uint32_t ahead = survivors[s + kSurvivorsAhead / 2].edge;
            prefetch_edge_data(leaf_edges_[ahead]);
            prefetch_bytes(&mesh_.positions[leaf_vertices(ahead)[0]], sizeof(Vec3));
            prefetch_bytes(&mesh_.positions[leaf_vertices(ahead)[1]], sizeof(Vec3));
        }
        const uint32_t index = survivors[s].edge, i = survivors[s].point;
        const LonePoint& lone = points[i];
        const LeafEdge& leaf_edge = leaf_edges_[index];
        const int change = leaf_change(leaf_edge, lone.p);
        if (change == 0) continue;
        const Vec3 da = lone.frame.to_local(mesh_.positions[leaf_vertices(index)[0]] - lone.p);
        const Vec3 db = lone.frame.to_local(mesh_.positions[leaf_vertices(index)[1]] - lone.p);
        if (projected_edge_is_quiet(da, db, tangent, half_k)) continue;
        out[i].push_back(leaf_contour(index, change));
    }
}

}  // namespace sb
