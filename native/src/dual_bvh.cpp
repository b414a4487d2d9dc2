#include "dual_bvh.h"

#include <cmath>

#include "bvh_builder.h"

namespace sb {
namespace {

// Relative slack of the conservative node tests: far above rounding (1e-16), far below geometry.
constexpr double kSlack = 1e-12;

// The dual endpoints of an edge: the two face planes oriented along the edge, so that the edge is a
// contour exactly when they take different signs at (p, 1), whatever the faces' winding.
void dual_endpoints(const Mesh& mesh, const DualEdge& e, Vec4& d1, Vec4& d2) {
    d1 = double(e.f1.sigma) * mesh.planes[e.f1.face];
    d2 = double(-e.f2.sigma) * mesh.planes[e.f2.face];
}

}  // namespace

DualBvh::DualBvh(const Mesh& mesh) : mesh_(mesh) {
    std::vector<Box<4>> dual_boxes(mesh.dual_edges.size());
    std::vector<Box<3>> primal_boxes(mesh.dual_edges.size());
    for (size_t i = 0; i < mesh.dual_edges.size(); ++i) {
        Vec4 d1, d2;
        dual_endpoints(mesh, mesh.dual_edges[i], d1, d2);
        dual_boxes[i].extend_point(d1);
        dual_boxes[i].extend_point(d2);
        const auto& edge = mesh.edges[mesh.dual_edges[i].edge];
        primal_boxes[i].extend_point(mesh.positions[edge[0]]);
        primal_boxes[i].extend_point(mesh.positions[edge[1]]);
    }
    // Expected visits of a box by hyperplanes f . (p, 1) = 0 with p spread over the normalised scene
    // (|p_i| about 1/2 on average): the box test below weighs extent i by |q_i|.
    auto hyperplane_cost = [](const Box<4>& b) {
        return 0.5 * (b.extent(0) + b.extent(1) + b.extent(2)) + b.extent(3) + 1e-9;
    };
    std::vector<uint32_t> order;
    const auto built = build_bvh<4>(dual_boxes, order, 4, hyperplane_cost);

    leaf_edges_.resize(order.size());
    for (size_t i = 0; i < order.size(); ++i) leaf_edges_[i] = mesh.dual_edges[order[i]];

    nodes_.resize(built.size());
    for (size_t n = 0; n < built.size(); ++n) {
        Node& node = nodes_[n];
        for (int k = 0; k < 4; ++k) {
            node.center[k] = built[n].box.center(k);
            node.half_extent[k] = 0.5 * built[n].box.extent(k);
        }
        node.index = built[n].index;
        node.count = built[n].count;
    }
    // Primal bounds bottom-up: children are stored after their parents.
    for (size_t n = built.size(); n-- > 0;) {
        Node& node = nodes_[n];
        Box<3> box;
        if (node.count) {
            for (uint32_t i = node.index; i < node.index + node.count; ++i) box.extend(primal_boxes[order[i]]);
        } else {
            for (uint32_t c : {node.index, node.index + 1}) {
                box.extend_point(std::array<double, 3>{nodes_[c].lo[0], nodes_[c].lo[1], nodes_[c].lo[2]});
                box.extend_point(std::array<double, 3>{nodes_[c].hi[0], nodes_[c].hi[1], nodes_[c].hi[2]});
            }
        }
        for (int k = 0; k < 3; ++k) {
            node.lo[k] = box.lo[k];
            node.hi[k] = box.hi[k];
        }
    }
}

bool DualBvh::below_half_space(const double lo[3], const double hi[3], Vec3 p, Vec3 n) const {
    // Highest point of the box above the plane through p with normal n.
    double top = -dot(n, p), magnitude = std::fabs(dot(n, p));
    for (int k = 0; k < 3; ++k) {
        top += n[k] > 0 ? n[k] * hi[k] : n[k] * lo[k];
        magnitude += std::fabs(n[k]) * std::fmax(std::fabs(lo[k]), std::fabs(hi[k]));
    }
    return top < -kSlack * magnitude;
}

bool DualBvh::edge_below(uint32_t edge, Vec3 p, Vec3 n) const {
    // Both end points strictly below the plane (by more than rounding): the whole edge is.
    const Vec3 a = mesh_.positions[mesh_.edges[edge][0]] - p, b = mesh_.positions[mesh_.edges[edge][1]] - p;
    const double slack_a = kSlack * (std::fabs(n.x * a.x) + std::fabs(n.y * a.y) + std::fabs(n.z * a.z));
    const double slack_b = kSlack * (std::fabs(n.x * b.x) + std::fabs(n.y * b.y) + std::fabs(n.z * b.z));
    return dot(n, a) < -slack_a && dot(n, b) < -slack_b;
}

void DualBvh::test_special_edges(Vec3 p, const Vec3* half_space_normal, std::vector<ContourEdge>& out,
                                 ContourSearchStats& stats) const {
    for (size_t i = 0; i < mesh_.special_edges.size(); ++i) {
        const uint32_t edge = mesh_.special_edges[i];
        ++stats.edges_tested;
        if (half_space_normal && edge_below(edge, p, *half_space_normal)) continue;
        const uint32_t begin = mesh_.special_offsets[i], end = mesh_.special_offsets[i + 1];
        const int change = depth_change(mesh_.planes, &mesh_.special_faces[begin], int(end - begin), p);
        if (change != 0) out.push_back({edge, change});
    }
}

void DualBvh::find_contours(Vec3 p, const Vec3* half_space_normal, std::vector<ContourEdge>& out,
                            ContourSearchStats& stats) const {
    test_special_edges(p, half_space_normal, out, stats);
    if (nodes_.empty()) return;
    const double q[4] = {p.x, p.y, p.z, 1.0};
    const double q_abs[4] = {std::fabs(p.x), std::fabs(p.y), std::fabs(p.z), 1.0};
    uint32_t stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        const Node& node = nodes_[stack[--top]];
        ++stats.nodes_visited;
        // The hyperplane misses the box when the box centre is farther from it than the box's
        // support in the direction q (slack covers rounding in this test and in the leaf test).
        double at_center = 0, support = 0, magnitude = 0;
        for (int k = 0; k < 4; ++k) {
            at_center += q[k] * node.center[k];
            support += q_abs[k] * node.half_extent[k];
            magnitude += q_abs[k] * (std::fabs(node.center[k]) + node.half_extent[k]);
        }
        if (std::fabs(at_center) > support + kSlack * magnitude) continue;
        if (half_space_normal && below_half_space(node.lo, node.hi, p, *half_space_normal)) continue;
        if (!node.count) {
            stack[top++] = node.index + 1;
            stack[top++] = node.index;
            continue;
        }
        for (uint32_t i = node.index; i < node.index + node.count; ++i) {
            const DualEdge& e = leaf_edges_[i];
            ++stats.edges_tested;
            const EdgeFace faces[2] = {e.f1, e.f2};
            const int change = depth_change(mesh_.planes, faces, 2, p);
            if (change == 0) continue;
            if (half_space_normal && edge_below(e.edge, p, *half_space_normal)) continue;
            out.push_back({e.edge, change});
        }
    }
}

void DualBvh::find_contours_brute_force(Vec3 p, const Vec3* half_space_normal, std::vector<ContourEdge>& out,
                                        ContourSearchStats& stats) const {
    test_special_edges(p, half_space_normal, out, stats);
    for (const DualEdge& e : mesh_.dual_edges) {
        ++stats.edges_tested;
        const EdgeFace faces[2] = {e.f1, e.f2};
        const int change = depth_change(mesh_.planes, faces, 2, p);
        if (change == 0) continue;
        if (half_space_normal && edge_below(e.edge, p, *half_space_normal)) continue;
        out.push_back({e.edge, change});
    }
}

}  // namespace sb
