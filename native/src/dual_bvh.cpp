#include "dual_bvh.h"

#include <cmath>

#include "bvh_builder.h"

namespace sb {
namespace {

// Relative slack of the conservative node tests: far above rounding (1e-16), far below geometry.
constexpr double kSlack = 1e-12;

// The smallest float >= x, and the float nearest to x.
float round_up(double x) {
    float f = float(x);
    return double(f) >= x ? f : std::nextafter(f, INFINITY);
}

// Build-time weight of position against normal spread: nodes must be compact in space as well as
// in normal direction (measured on the models in ../shared/models: fewest nodes visited near 8).
constexpr double kPositionWeight = 8.0;

}  // namespace

DualBvh::DualBvh(const Mesh& mesh) : mesh_(mesh) {
    const size_t count = mesh.dual_edges.size();
    // Build keys: the normals of both (edge-oriented) face planes and the edge's extent in space.
    std::vector<Box<6>> keys(count);
    for (size_t i = 0; i < count; ++i) {
        const DualEdge& e = mesh.dual_edges[i];
        const auto& edge = mesh.edges[e.edge];
        const Vec4 d1 = double(e.f1.sigma) * mesh.planes[e.f1.face], d2 = double(-e.f2.sigma) * mesh.planes[e.f2.face];
        for (const Vec4& d : {d1, d2})
            for (uint32_t v : edge) {
                const Vec3 x = mesh.positions[v];
                keys[i].extend_point(std::array<double, 6>{d.x, d.y, d.z, x.x, x.y, x.z});
            }
    }
    auto cost = [](const Box<6>& b) {
        return b.extent(0) + b.extent(1) + b.extent(2) + kPositionWeight * (b.extent(3) + b.extent(4) + b.extent(5)) + 1e-9;
    };
    std::vector<uint32_t> order;
    const auto built = build_bvh<6>(keys, order, 4, cost);

    leaf_edges_.resize(count);
    leaf_endpoints_.resize(count);
    for (size_t i = 0; i < count; ++i) {
        const DualEdge& e = mesh.dual_edges[order[i]];
        leaf_edges_[i] = {mesh.planes[e.f1.face], mesh.planes[e.f2.face], e.edge, int16_t(e.f1.sigma), int16_t(e.f2.sigma)};
        leaf_endpoints_[i] = {mesh.positions[mesh.edges[e.edge][0]], mesh.positions[mesh.edges[e.edge][1]]};
    }

    // Leaf ranges of every node (children follow their parents, so walk backwards).
    nodes_.resize(built.size());
    std::vector<uint32_t> first(built.size()), last(built.size());
    for (size_t n = built.size(); n-- > 0;) {
        nodes_[n].index = built[n].index;
        nodes_[n].count = built[n].count;
        if (built[n].count) {
            first[n] = built[n].index;
            last[n] = built[n].index + built[n].count;
        } else {
            first[n] = first[built[n].index];
            last[n] = last[built[n].index + 1];
        }
    }
    for (size_t n = 0; n < built.size(); ++n) {
        Node& node = nodes_[n];
        Box<3> primal;
        for (uint32_t i = first[n]; i < last[n]; ++i)
            for (uint32_t v : mesh.edges[leaf_edges_[i].edge]) primal.extend_point(mesh.positions[v]);
        for (int k = 0; k < 3; ++k) node.origin[k] = float(primal.center(k));
        const Vec3 o = {node.origin[0], node.origin[1], node.origin[2]};
        // Dual bounds seen from o: the plane (n, d) becomes (n, d + n . o), and
        // f . (p, 1) = (n, d + n . o) . (p - o, 1). Centring removes the spread of d that comes from
        // the node's distance to the scene origin.
        Box<4> local;
        double radius = 0;
        for (uint32_t i = first[n]; i < last[n]; ++i) {
            const LeafEdge& e = leaf_edges_[i];
            for (const Vec4& d : {double(e.sigma1) * e.plane1, double(-e.sigma2) * e.plane2})
                local.extend_point(Vec4{d.x, d.y, d.z, d.w + d.x * o.x + d.y * o.y + d.z * o.z});
            for (uint32_t v : mesh.edges[e.edge]) radius = std::fmax(radius, length(mesh.positions[v] - o));
        }
        node.radius = round_up(radius * (1 + 1e-12));
        for (int k = 0; k < 4; ++k) {
            node.center[k] = float(local.center(k));
            // Half extent about the rounded centre, covering both ends of the exact interval.
            const double reach = std::fmax(local.hi[k] - double(node.center[k]), double(node.center[k]) - local.lo[k]);
            node.half_extent[k] = round_up(reach * (1 + 1e-12));
        }
    }
}

bool DualBvh::node_may_hold_contours(const Node& node, Vec3 p) const {
    // The hyperplane misses the box when the box centre is farther from it than the box's support
    // in the direction q (the slack covers rounding in this test and in the leaf test).
    const double q[3] = {p.x - node.origin[0], p.y - node.origin[1], p.z - node.origin[2]};
    double at_center = node.center[3], support = node.half_extent[3];
    double magnitude = std::fabs(node.center[3]) + node.half_extent[3];
    for (int k = 0; k < 3; ++k) {
        const double qa = std::fabs(q[k]);
        at_center += q[k] * node.center[k];
        support += qa * node.half_extent[k];
        magnitude += qa * (std::fabs(node.center[k]) + node.half_extent[k]);
    }
    return std::fabs(at_center) <= support + kSlack * magnitude;
}

bool DualBvh::node_below(const Node& node, Vec3 p, Vec3 n) {
    // Bounding sphere strictly below the plane through p with unit normal n.
    const double height = n.x * (node.origin[0] - p.x) + n.y * (node.origin[1] - p.y) + n.z * (node.origin[2] - p.z);
    const double magnitude = std::fabs(node.origin[0] - p.x) + std::fabs(node.origin[1] - p.y) +
                             std::fabs(node.origin[2] - p.z) + node.radius;
    return height + node.radius < -kSlack * magnitude;
}

bool DualBvh::edge_below(uint32_t edge, Vec3 p, Vec3 n) const {
    // Both end points strictly below the plane (by more than rounding): the whole edge is.
    const Vec3 a = mesh_.positions[mesh_.edges[edge][0]] - p, b = mesh_.positions[mesh_.edges[edge][1]] - p;
    const double slack_a = kSlack * (std::fabs(n.x * a.x) + std::fabs(n.y * a.y) + std::fabs(n.z * a.z));
    const double slack_b = kSlack * (std::fabs(n.x * b.x) + std::fabs(n.y * b.y) + std::fabs(n.z * b.z));
    return dot(n, a) < -slack_a && dot(n, b) < -slack_b;
}

void DualBvh::test_special_edges(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                                 ContourSearchStats& stats) const {
    for (size_t i = 0; i < mesh_.special_edges.size(); ++i) {
        const uint32_t edge = mesh_.special_edges[i];
        ++stats.edges_tested;
        if (filter != HalfSpaceFilter::None && edge_below(edge, p, normal)) continue;
        const uint32_t begin = mesh_.special_offsets[i], end = mesh_.special_offsets[i + 1];
        const int change = depth_change(mesh_.planes, &mesh_.special_faces[begin], int(end - begin), p);
        if (change != 0) out.push_back(contour(edge, change));
    }
}

ContourEdge DualBvh::contour(uint32_t edge, int change) const {
    return {edge, change, mesh_.positions[mesh_.edges[edge][0]], mesh_.positions[mesh_.edges[edge][1]]};
}

inline void DualBvh::test_leaf_edge(uint32_t leaf_edge, Vec3 p, Vec3 normal, HalfSpaceFilter filter,
                                    std::vector<ContourEdge>& out) const {
    const LeafEdge& e = leaf_edges_[leaf_edge];
    // As depth_change() in mesh.h, on the copied planes.
    const int s1 = plane_value(e.plane1, p) >= 0.0 ? 1 : -1;
    const int s2 = plane_value(e.plane2, p) >= 0.0 ? 1 : -1;
    const int change = -(e.sigma1 * s1 + e.sigma2 * s2);
    if (change == 0) return;
    if (filter == HalfSpaceFilter::Exact && edge_below(e.edge, p, normal)) return;
    const auto& ends = leaf_endpoints_[leaf_edge];
    out.push_back({e.edge, change, ends[0], ends[1]});
}

void DualBvh::find_contours(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                            ContourSearchStats& stats) const {
    test_special_edges(p, normal, filter, out, stats);
    if (nodes_.empty()) return;
    const bool cull = filter != HalfSpaceFilter::None;
    // Children are tested when their parent is visited, so a rejected child is never popped.
    uint32_t stack[128];
    int top = 0;
    ++stats.nodes_visited;
    if (!node_may_hold_contours(nodes_[0], p) || (cull && node_below(nodes_[0], p, normal))) return;
    stack[top++] = 0;
    while (top > 0) {
        const Node& node = nodes_[stack[--top]];
        if (node.count) {
            stats.edges_tested += node.count;
            for (uint32_t i = node.index; i < node.index + node.count; ++i)
                test_leaf_edge(i, p, normal, filter, out);
            continue;
        }
        stats.nodes_visited += 2;
        for (uint32_t child : {node.index + 1, node.index}) {
            const Node& c = nodes_[child];
            if (node_may_hold_contours(c, p) && !(cull && node_below(c, p, normal))) stack[top++] = child;
        }
    }
}

void DualBvh::find_contours_brute_force(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                                        ContourSearchStats& stats) const {
    test_special_edges(p, normal, filter, out, stats);
    // Mesh order, not leaf order, so this shares nothing with the tree but the copied planes.
    for (const DualEdge& e : mesh_.dual_edges) {
        ++stats.edges_tested;
        const EdgeFace faces[2] = {e.f1, e.f2};
        const int change = depth_change(mesh_.planes, faces, 2, p);
        if (change == 0) continue;
        if (filter == HalfSpaceFilter::Exact && edge_below(e.edge, p, normal)) continue;
        out.push_back(contour(e.edge, change));
    }
}

}  // namespace sb
