#include "dual_bvh.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "bvh_builder.h"
#include "distance_bound.h"
#include "octahedral.h"

namespace sb {
namespace {

// Relative slack of the conservative node tests: far above rounding (1e-16), far below geometry.
constexpr double kSlack = 1e-12;

// Build-time weight of position against normal spread: nodes must be compact in space as well as
// in normal direction (measured on the models in ../shared/models: fewest nodes visited near 8).
constexpr double kPositionWeight = 8.0;

// Nodes of more edges than twice this choose their split from a sample of about this many.
constexpr uint32_t kSampleLimit = 1024;

// Edges per block of the build's per-edge passes on the pool.
constexpr int64_t kBuildBlock = 1 << 14;

}  // namespace

DualBvh::DualBvh(const Mesh& mesh, std::vector<DualEdge> edges, ThreadPool& pool) : mesh_(mesh) {
    const size_t count = edges.size();
    // Build keys: the normals of both (edge-oriented) face planes and the edge's extent in space,
    // quantised to 16 bits over [-1, 1] (normalised coordinates lie there): keys only shape the tree
    // (every bound a search tests is computed below from the exact planes), and a large mesh has
    // millions of them.
    // To nearest, halves up (std::lround's rule on these non-negative values, without its library
    // call, twelve per edge): the fraction x - trunc(x) is exact.
    auto quantised = [](double x) {
        const double scaled = (min_of(1.0, max_of(-1.0, x)) + 1.0) * 32767.5;
        const int whole = int(scaled);
        return uint16_t(whole + (scaled - double(whole) >= 0.5));
    };
    std::vector<Box<6, uint16_t>> keys(count);
    pool.parallel_for(0, int64_t(count), kBuildBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) {
            const DualEdge& e = edges[size_t(i)];
            const auto& edge = mesh.edges[e.edge];
            const Vec4 d1 = double(e.f1.sigma) * mesh.planes[e.f1.face], d2 = double(-e.f2.sigma) * mesh.planes[e.f2.face];
            // The box of the four (plane, end point) pairs: each coordinate quantised once.
            std::array<uint16_t, 3> normal[2], position[2];
            for (int k = 0; k < 2; ++k) {
                const Vec4& d = k == 0 ? d1 : d2;
                const Vec3 x = mesh.positions[edge[size_t(k)]];
                normal[k] = {quantised(d.x), quantised(d.y), quantised(d.z)};
                position[k] = {quantised(x.x), quantised(x.y), quantised(x.z)};
            }
            for (const auto& n : normal)
                for (const auto& x : position)
                    keys[i].extend_point(std::array<uint16_t, 6>{n[0], n[1], n[2], x[0], x[1], x[2]});
        }
    });
    auto cost = [](const Box<6, uint16_t>& b) {
        return b.extent(0) + b.extent(1) + b.extent(2) + kPositionWeight * (b.extent(3) + b.extent(4) + b.extent(5)) +
               1e-9;
    };
    std::vector<uint32_t> order;
    const auto binary = build_bvh(std::move(keys), order, 6, cost, kSampleLimit, &pool);


    leaf_edges_.resize(count);
    leaf_source_.resize(count);
    leaf_ends_.resize(6 * count + kEndPadding);  // the packed test reads whole planes past a block's end
    pool.parallel_for(0, int64_t(count), kBuildBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) {
            const DualEdge& e = edges[order[size_t(i)]];
            // Note: a dual edge's faces run opposite ways along it (mesh.cpp), so sigma2 = -sigma1.
            leaf_edges_[size_t(i)] = {e.f1.face | (e.f1.sigma < 0 ? kNegativeSigma : 0u), e.f2.face};
            leaf_source_[size_t(i)] = e.edge;
        }
    });
    order = std::vector<uint32_t>();
    edges = std::vector<DualEdge>();
    if (binary.empty()) return;

    // Leaf range of every binary node (children follow their parents, so walk backwards).
    std::vector<uint32_t> first(binary.size()), last(binary.size());
    for (size_t n = binary.size(); n-- > 0;) {
        if (binary[n].count) {
            first[n] = binary[n].index;
            last[n] = binary[n].index + binary[n].count;
        } else {
            first[n] = first[binary[n].index];
            last[n] = last[binary[n].index + 1];
        }
    }

    // Collapse the binary tree into a 4-wide one: a node takes its children's children until it
    // has four, opening the child with the most edges first.
    struct Pending { uint32_t binary_node, parent, slot; };
    std::vector<Pending> pending;
    auto children_of = [&](uint32_t b) {
        std::vector<uint32_t> children;
        if (binary[b].is_leaf()) {
            children.push_back(b);  // a tree of a single leaf: one node with one child
        } else {
            children = {binary[b].index, binary[b].index + 1};
            while (children.size() < 4) {
                int widest = -1;
                for (int c = 0; c < int(children.size()); ++c)
                    if (!binary[children[c]].is_leaf() &&
                        (widest < 0 || last[children[c]] - first[children[c]] > last[children[widest]] - first[children[widest]]))
                        widest = c;
                if (widest < 0) break;
                const uint32_t open = children[widest];
                children[widest] = binary[open].index;
                children.push_back(binary[open].index + 1);
            }
        }
        return children;
    };
    auto make_node = [&](uint32_t b) {
        const std::vector<uint32_t> children = children_of(b);
        const uint32_t index = uint32_t(nodes_.size());
        nodes_.emplace_back();
        Node4& node = nodes_[index];
        std::memset(&node, 0, sizeof(Node4));
        for (int slot = 0; slot < 4; ++slot) node.count[slot] = kEmpty;
        for (int slot = 0; slot < int(children.size()); ++slot) {
            const uint32_t child = children[size_t(slot)];
            if (binary[child].is_leaf()) {
                node.index[slot] = binary[child].index;
                node.count[slot] = binary[child].count;
            } else {
                node.count[slot] = 0;
                pending.push_back({child, index, uint32_t(slot)});
            }
        }
        return index;
    };
    // As many nodes as the collapse makes, counted first (growing the array would hold two copies).
    size_t node_count = 0;
    for (std::vector<uint32_t> open = {0}; !open.empty();) {
        const uint32_t b = open.back();
        open.pop_back();
        ++node_count;
        for (uint32_t child : children_of(b))
            if (!binary[child].is_leaf()) open.push_back(child);
    }
    nodes_.reserve(node_count);
    make_node(0);
    while (!pending.empty()) {
        const Pending task = pending.back();
        pending.pop_back();
        const uint32_t child = make_node(task.binary_node);
        nodes_[task.parent].index[task.slot] = child;
    }
}

void DualBvh::fill_slot(Node4& node, int slot, uint32_t first, uint32_t last) {
    // Reads the planes and end points by the numbering the scene gives them (renumber()), in which
    // a slot's edges name neighbouring faces and vertices.
    Box<3> primal;
    for (uint32_t i = first; i < last; ++i)
        for (uint32_t v : leaf_vertices(i)) primal.extend_point(mesh_.positions[v]);
    for (int k = 0; k < 3; ++k) node.origin[k][slot] = float(primal.center(k));
    const Vec3 o = {node.origin[0][slot], node.origin[1][slot], node.origin[2][slot]};
    Box<4> local;
    // The largest squared distance, then one root: a correctly rounded square root is monotonic,
    // so this is the largest of the distances bit for bit.
    double radius_squared = 0;
    for (uint32_t i = first; i < last; ++i) {
        const LeafEdge& e = leaf_edges_[i];
        const double sigma = double(e.sigma1());  // = -sigma2
        for (const Vec4& d : {sigma * mesh_.planes[e.face1()], sigma * mesh_.planes[e.face2]})
            local.extend_point(Vec4{d.x, d.y, d.z, d.w + d.x * o.x + d.y * o.y + d.z * o.z});
        for (uint32_t v : leaf_vertices(i)) {
            const Vec3 offset = mesh_.positions[v] - o;
            radius_squared = std::fmax(radius_squared, dot(offset, offset));
        }
    }
    const double radius = std::sqrt(radius_squared);
    node.radius[slot] = round_up_to_float(radius * (1 + 1e-12));
    if (node.count[slot] != 0) pack_leaf_ends(first, last, o, node.radius[slot]);
    double scale = 0;
    for (int k = 0; k < 4; ++k) {
        node.center[k][slot] = float(local.center(k));
        // Half extent about the rounded centre, covering both ends of the exact interval.
        const double reach = std::fmax(local.hi[k] - double(node.center[k][slot]),
                                       double(node.center[k][slot]) - local.lo[k]);
        node.half_extent[k][slot] = round_up_to_float(reach * (1 + 1e-12));
        scale = std::fmax(scale, std::fabs(double(node.center[k][slot])) + double(node.half_extent[k][slot]));
    }
    node.scale[slot] = round_up_to_float(scale);
}

void DualBvh::pack_leaf_ends(uint32_t first, uint32_t last, Vec3 origin, float radius) {
    // Steps per unit offset; |x - origin| <= radius, so every step count lies in [-127, 127].
    const double steps = radius > 0.0f ? double(kEndStep) / double(radius) : 0.0;
    // To nearest, halves away from zero (std::lround's rule, without its library call: an edge end
    // is packed six times per edge); x +- 0.5 may round up by an ulp, which the decoding's ball of a
    // whole step covers.
    // Component k of the end point into its block's plane k (stride: the block's edge count).
    auto pack = [&](uint32_t vertex, int8_t* out, size_t stride) {
        const Vec3 offset = mesh_.positions[vertex] - origin;
        for (int k = 0; k < 3; ++k) {
            const double x = min_of(127.0, max_of(-127.0, offset[k] * steps));
            out[size_t(k) * stride] = int8_t(int(x + (x >= 0.0 ? 0.5 : -0.5)));
        }
    };
    for (uint32_t block = first; block < last; block += kEndBlock) {
        const uint32_t edges = std::min(kEndBlock, last - block);
        int8_t* planes = &leaf_ends_[6 * size_t(block)];
        for (uint32_t j = 0; j < edges; ++j) {
            const std::array<uint32_t, 2>& ends = leaf_vertices(block + j);
            pack(ends[0], planes + j, edges);
            pack(ends[1], planes + 3 * size_t(edges) + j, edges);
        }
    }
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
    const int change = leaf_change(e, p);
    if (change == 0) return;
    if (filter == HalfSpaceFilter::Exact && edge_below(leaf_edge, p, normal)) return;
    out.push_back(leaf_contour(leaf_edge, change));
}

namespace {

// Whether a node's bounding sphere projects strictly between two u-isolines and off v = 0.
bool projects_between_isolines(const ProjectionCull& cull, Vec3 p, const float origin[3], float radius) {
    const Vec3 c = cull.frame.to_local(Vec3{origin[0], origin[1], origin[2]} - p);
    // The sphere's box in the (rotated) frame, widened by a relative 1e-9 against rounding.
    const double r = double(radius) * (1 + 1e-9) + 1e-12 * (std::fabs(c.x) + std::fabs(c.y) + std::fabs(c.z));
    const Vec3 lo = {c.x - r, c.y - r, c.z - r}, hi = {c.x + r, c.y + r, c.z + r};
    if (!(lo.y > 0.0 || hi.y < 0.0)) return false;  // touches the anchor's line v = 0
    double u_min, u_max;
    if (!octahedral_u_range(lo, hi, u_min, u_max)) return false;
    const double margin = 1e-12;
    const int first = cull.isolines->lower_bound(u_min - margin);
    return first == cull.isolines->K || cull.isolines->u[first] > u_max + margin;
}

}  // namespace

void DualBvh::find_contours(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                            ContourSearchStats& stats, const ProjectionCull* projection_cull,
                            double max_distance) const {
    test_special_edges(p, normal, filter, out, stats);
    if (nodes_.empty()) return;
    const bool cull = filter != HalfSpaceFilter::None;
    const float px = float(p.x), py = float(p.y), pz = float(p.z);
    const float nx = cull ? float(normal.x) : 0.f, ny = cull ? float(normal.y) : 0.f, nz = cull ? float(normal.z) : 0.f;
    // Float rounding of p and of the tests: relative errors of a few 1e-8, covered by a slack of
    // 1e-5 of the terms' magnitude, so no node that holds a contour edge is ever rejected.
    const float p_magnitude = std::fabs(px) + std::fabs(py) + std::fabs(pz) + 1.0f;
    constexpr float kFloatSlack = 1e-5f;
    // A strip's width in u is 2/K; in angle it is at least about that (octahedral u changes no
    // faster than the angle), so a node of angular radius r / distance above it cannot fit.
    const float strip2 = projection_cull ? float(projection_cull->isolines->du * projection_cull->isolines->du) : 0.f;
    // The ball of max_distance (infinite: no test): a node's bounding sphere must reach into it.
    const float ball = max_distance < INFINITY ? round_up_to_float(max_distance) : INFINITY;
    uint32_t stack[256];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        const Node4& node = nodes_[stack[--top]];
        stats.nodes_visited += 4;
        // All four children at once (a branch-free loop the compiler vectorises). The hyperplane
        // misses a box when the box centre is farther from it than the box's support along q.
        int pass[4];
        float distance2[4];
        for (int c = 0; c < 4; ++c) {
            const float qx = px - node.origin[0][c], qy = py - node.origin[1][c], qz = pz - node.origin[2][c];
            distance2[c] = qx * qx + qy * qy + qz * qz;
            const float ax = std::fabs(qx), ay = std::fabs(qy), az = std::fabs(qz);
            const float at_center = node.center[3][c] + qx * node.center[0][c] + qy * node.center[1][c] + qz * node.center[2][c];
            const float support = node.half_extent[3][c] + ax * node.half_extent[0][c] + ay * node.half_extent[1][c] +
                                  az * node.half_extent[2][c];
            const float slack = kFloatSlack * (ax + ay + az + p_magnitude) * node.scale[c];
            // The bounding sphere wholly below the tangent plane through p: nothing in it is seen.
            const float depth = nx * qx + ny * qy + nz * qz;  // minus the origin's height above the plane
            const float depth_slack = kFloatSlack * (ax + ay + az + p_magnitude + node.radius[c]);
            const float reach = node.radius[c] + ball + depth_slack;
            pass[c] = (std::fabs(at_center) <= support + slack) & (depth <= node.radius[c] + depth_slack) &
                      (distance2[c] <= reach * reach);
        }
        for (int c = 0; c < 4; ++c) {
            if (!pass[c] || node.count[c] == kEmpty) continue;
            // Only a node that looks smaller than a strip can fit between two isolines: test those.
            if (projection_cull && node.radius[c] * node.radius[c] < strip2 * distance2[c]) {
                const float origin[3] = {node.origin[0][c], node.origin[1][c], node.origin[2][c]};
                if (projects_between_isolines(*projection_cull, p, origin, node.radius[c])) {
                    ++stats.nodes_projected_away;
                    continue;
                }
            }
            if (node.count[c] == 0) {
                stack[top++] = node.index[c];
                continue;
            }
            stats.edges_tested += node.count[c];
            for (uint32_t i = node.index[c]; i < node.index[c] + node.count[c]; ++i)
                test_leaf_edge(i, p, normal, filter, out);
        }
    }
}

namespace {

// A hint to start loading the cache line at `address` (no effect on results).
inline void prefetch(const void* address) {
#if defined(__GNUC__) || defined(__clang__)
    __builtin_prefetch(address);
#else
    (void)address;
#endif
}

// The same for every cache line of [address, address + bytes).
inline void prefetch_range(const void* address, size_t bytes) {
    const char* first = static_cast<const char*>(address);
    for (size_t offset = 0; offset < bytes; offset += 64) prefetch(first + offset);
    prefetch(first + bytes - 1);
}

// Side of a plane (unit normal) over a whole box of points: +1 or -1 when plane_value gives every
// point of the box that sign (zero counts as +1), 0 when the plane passes through the box or too
// close to tell. `magnitude` is |centre|_1 + |half_extent|_1, which bounds |normal . p| in the box.
int side_over_box(const Vec4& plane, const PointBox& box, double magnitude) {
    const double at_centre = plane_value(plane, box.centre);
    const double reach = std::fabs(plane.x) * box.half_extent.x + std::fabs(plane.y) * box.half_extent.y +
                         std::fabs(plane.z) * box.half_extent.z;
    // Far above the rounding of plane_value at any point of the box (a few 1e-16 of its terms).
    const double margin = reach + 1e-12 * (magnitude + std::fabs(plane.w));
    return at_centre > margin ? 1 : (at_centre < -margin ? -1 : 0);
}

// |centre|_1 + |half_extent|_1 of a box of points: bounds |normal . p| in it (see side_over_box).
double box_magnitude(const PointBox& box) {
    const Vec3 c = box.centre, h = box.half_extent;
    return std::fabs(c.x) + std::fabs(c.y) + std::fabs(c.z) + h.x + h.y + h.z;
}

// The box's own part of below_every_plane's bound: below every tangent plane,
// n . (x - p) <= m . (x - c) + |m| . h + spread (|x - c| + |h|).
double below_reach_of(const PointBox& box, double magnitude) {
    const Vec3 h = box.half_extent, m = box.mean_normal;
    return std::fabs(m.x) * h.x + std::fabs(m.y) * h.y + std::fabs(m.z) * h.z + box.normal_spread * (h.x + h.y + h.z) +
           1e-12 * magnitude;
}

// Whether the point x lies strictly below the tangent plane of every point of the box (whose
// normals are within box.normal_spread of box.mean_normal), with room for rounding; `reach` is
// the box's own part of the bound (see find_candidates).
bool below_every_plane(const PointBox& box, double reach, Vec3 x) {
    const Vec3 d = x - box.centre;
    const double d1 = std::fabs(d.x) + std::fabs(d.y) + std::fabs(d.z);  // >= |d|
    return dot(box.mean_normal, d) + reach + box.normal_spread * d1 < -1e-12 * (d1 + 1.0);
}

}  // namespace

void DualBvh::find_candidates(const PointBox& box, ContourCandidates& out, ContourSearchStats& stats) const {
    search_candidates(box, out, stats);
    out.resolved.reserve(out.found.size());
    for (const ContourEdge& edge : out.found) out.resolved.push_back(&edge);
    // The tree's records were pointed to during the search; the copies of special edges' only now
    // that their storage is complete.
    for (const UnresolvedEdge& edge : out.records) out.unresolved.push_back(&edge);
    out.arrays.reset(box.centre);
    out.arrays.resize(out.unresolved.size());
    for (size_t i = 0; i < out.unresolved.size(); ++i) {
        const UnresolvedEdge& e = *out.unresolved[i];
        out.arrays.set(i, e.plane1, e.plane2, e.sigma1, e.sigma2, e.edge.a, e.edge.b);
    }
}

void DualBvh::search_candidates(const PointBox& box, ContourCandidates& out, ContourSearchStats& stats) const {
    out.clear();
    const double magnitude = box_magnitude(box);
    const double below_reach = below_reach_of(box, magnitude);
    for (size_t i = 0; i < mesh_.special_edges.size(); ++i) {
        ++stats.edges_tested;
        int change = 0;
        bool resolved = true;
        for (uint32_t j = mesh_.special_offsets[i]; j < mesh_.special_offsets[i + 1] && resolved; ++j) {
            const int side = side_over_box(mesh_.planes[mesh_.special_faces[j].face], box, magnitude);
            resolved = side != 0;
            change -= mesh_.special_faces[j].sigma * side;
        }
        const uint32_t begin = mesh_.special_offsets[i], faces = mesh_.special_offsets[i + 1] - begin;
        if (resolved) {
            if (change != 0) out.found.push_back(contour(mesh_.special_edges[i], change));
        } else if (faces <= 2) {
            const EdgeFace& f1 = mesh_.special_faces[begin];
            const EdgeFace* f2 = faces == 2 ? &mesh_.special_faces[begin + 1] : nullptr;
            out.records.push_back({contour(mesh_.special_edges[i], 0), mesh_.planes[f1.face],
                                      f2 ? mesh_.planes[f2->face] : Vec4{}, f1.sigma, f2 ? f2->sigma : 0});
        } else {
            out.unresolved_special.push_back(uint32_t(i));
        }
    }
    if (nodes_.empty()) return;
    const float px = float(box.centre.x), py = float(box.centre.y), pz = float(box.centre.z);
    const float hx = round_up_to_float(box.half_extent.x), hy = round_up_to_float(box.half_extent.y), hz = round_up_to_float(box.half_extent.z);
    const bool cull = box.cull_below;
    const float mx = cull ? float(box.mean_normal.x) : 0.f, my = cull ? float(box.mean_normal.y) : 0.f;
    const float mz = cull ? float(box.mean_normal.z) : 0.f;
    const float spread = cull ? round_up_to_float(box.normal_spread) : 0.f;
    // As find_contours, with every term widened by what the box adds to it.
    const float p_magnitude = std::fabs(px) + std::fabs(py) + std::fabs(pz) + hx + hy + hz + 1.0f;
    constexpr float kFloatSlack = 1e-5f;
    const float normal_reach = std::fabs(mx) * hx + std::fabs(my) * hy + std::fabs(mz) * hz;
    // The balls of max_distance about the box's points lie within max_distance + |half extent| of
    // its centre.
    const bool bounded = box.max_distance < INFINITY;
    const double ball_radius = bounded ? box.max_distance + length(box.half_extent) : INFINITY;
    const float ball = bounded ? round_up_to_float(ball_radius) : INFINITY;
    // Breadth first, so that a node asked for when its parent passed waits behind the others
    // before it is opened.
    std::vector<uint32_t> queue;
    queue.reserve(4096);
    queue.push_back(0);
    struct LeafRun {
        uint32_t first, count;
    };
    std::vector<LeafRun> leaves;  // the passing leaves, tested after the walk
    leaves.reserve(1024);
    for (size_t head = 0; head < queue.size(); ++head) {
        const Node4& node = nodes_[queue[head]];
        stats.nodes_visited += 4;
        int pass[4];
        for (int c = 0; c < 4; ++c) {
            const float qx = px - node.origin[0][c], qy = py - node.origin[1][c], qz = pz - node.origin[2][c];
            const float ax = std::fabs(qx), ay = std::fabs(qy), az = std::fabs(qz);
            const float at_center = node.center[3][c] + qx * node.center[0][c] + qy * node.center[1][c] + qz * node.center[2][c];
            const float support = node.half_extent[3][c] + ax * node.half_extent[0][c] + ay * node.half_extent[1][c] +
                                  az * node.half_extent[2][c];
            // How far f . (p, 1) moves for p anywhere in the box, for any plane f of the node.
            const float box_reach = (std::fabs(node.center[0][c]) + node.half_extent[0][c]) * hx +
                                    (std::fabs(node.center[1][c]) + node.half_extent[1][c]) * hy +
                                    (std::fabs(node.center[2][c]) + node.half_extent[2][c]) * hz;
            const float slack = kFloatSlack * (ax + ay + az + p_magnitude) * node.scale[c];
            // Below every point's tangent plane: the mean normal's plane through the box, tilted by
            // at most the spread of the normals over the distance from the box to the node.
            const float depth = mx * qx + my * qy + mz * qz;
            const float depth_reach = normal_reach + spread * (ax + ay + az + hx + hy + hz + node.radius[c]);
            const float depth_slack = kFloatSlack * (ax + ay + az + p_magnitude + node.radius[c]);
            // Within every point's ball of max_distance (infinite: no test).
            const float distance2 = qx * qx + qy * qy + qz * qz;
            const float ball_reach = node.radius[c] + ball + depth_slack;
            pass[c] = (std::fabs(at_center) <= support + box_reach + slack) &
                      (depth <= node.radius[c] + depth_reach + depth_slack) & (distance2 <= ball_reach * ball_reach);
        }
        // The walk waits on memory (a search visits thousands of scattered nodes and leaves): ask
        // for every passing child node before testing any of them; leaves wait in a list.
        for (int c = 0; c < 4; ++c)
            if (pass[c] && node.count[c] == 0) prefetch_range(&nodes_[node.index[c]], sizeof(Node4));
        for (int c = 0; c < 4; ++c) {
            if (!pass[c] || node.count[c] == kEmpty) continue;
            if (node.count[c] == 0) queue.push_back(node.index[c]);
            else leaves.push_back({node.index[c], node.count[c]});
        }
    }
    // The leaves' edges, with the loads of those a few leaves ahead asked for while these are tested.
    constexpr size_t kPrefetchAhead = 8;
    auto prefetch_leaf = [&](const LeafRun& leaf) {
        prefetch_range(&leaf_edges_[leaf.first], leaf.count * sizeof(LeafEdge));
        prefetch_range(&mesh_.edges[leaf.first], leaf.count * sizeof(mesh_.edges[0]));
    };
    for (size_t r = 0; r < leaves.size() && r < kPrefetchAhead; ++r) prefetch_leaf(leaves[r]);
    for (size_t r = 0; r < leaves.size(); ++r) {
        if (r + kPrefetchAhead < leaves.size()) prefetch_leaf(leaves[r + kPrefetchAhead]);
        // Half as far ahead (their edges have arrived by now), the faces' planes and the end points
        // (most edges a cluster's walk reaches are candidates, which need them).
        if (r + kPrefetchAhead / 2 < leaves.size()) {
            const LeafRun& ahead = leaves[r + kPrefetchAhead / 2];
            for (uint32_t e = ahead.first; e < ahead.first + ahead.count; ++e) {
                prefetch_edge_data(leaf_edges_[e]);
                prefetch(&mesh_.positions[leaf_vertices(e)[0]]);
                prefetch(&mesh_.positions[leaf_vertices(e)[1]]);
            }
        }
        const LeafRun run = leaves[r];
        stats.edges_tested += run.count;
        for (uint32_t i = run.first; i < run.first + run.count; ++i) {
            const LeafEdge& e = leaf_edges_[i];
            const int s1 = side_over_box(mesh_.planes[e.face1()], box, magnitude);
            const int s2 = side_over_box(mesh_.planes[e.face2], box, magnitude);
            const bool unresolved = s1 == 0 || s2 == 0;
            const int change = -e.sigma1() * (s1 - s2);  // when resolved
            if (!unresolved && change == 0) continue;
            // Wholly below every point's horizon, or out of every point's reach: no point of the
            // box sees any of it.
            const Vec3 a = mesh_.positions[leaf_vertices(i)[0]], b = mesh_.positions[leaf_vertices(i)[1]];
            if (cull && below_every_plane(box, below_reach, a) && below_every_plane(box, below_reach, b)) continue;
            if (bounded && !segment_meets_ball(a, b, box.centre, ball_radius * (1 + 1e-9))) continue;
            if (unresolved) out.records.push_back(leaf_record(i));
            else out.found.push_back(leaf_contour(i, change));
        }
    }
}

void DualBvh::refine_candidates(const ContourCandidates& parent, const PointBox& box, bool tighter_cone,
                                ContourCandidates& out) const {
    out.clear();
    const double magnitude = box_magnitude(box);
    const double below_reach = below_reach_of(box, magnitude);
    auto below = [&](const ContourEdge& e) {
        return box.cull_below && below_every_plane(box, below_reach, e.a) && below_every_plane(box, below_reach, e.b);
    };
    // Many edges at a time in single precision, as conservative as side_over_box and
    // below_every_plane (see unresolved_arrays.h).
    ArraysBox tested;
    tested.centre = box.centre;
    tested.half_extent = box.half_extent;
    tested.cull_below = box.cull_below;
    tested.mean_normal = box.mean_normal;
    tested.normal_spread = box.normal_spread;
    tested.below_reach = below_reach;
    std::vector<float>& codes = out.codes;
    resolve_over_box(parent.arrays, tested, codes);
    // Most stay unresolved: kept without a branch on each, the resolved contours in a pass of their own.
    const size_t count = parent.unresolved.size();
    std::vector<uint32_t>& picked = out.picked;
    picked.resize(count);
    out.unresolved.resize(count);
    size_t kept = 0;
    bool any_resolved_contour = false;
    for (size_t i = 0; i < count; ++i) {
        const bool unresolved = codes[i] == float(kStillUnresolved);
        picked[kept] = uint32_t(i);
        out.unresolved[kept] = parent.unresolved[i];
        kept += unresolved;
        any_resolved_contour |= !unresolved & (codes[i] != 0.0f);
    }
    picked.resize(kept);
    out.unresolved.resize(kept);
    if (any_resolved_contour)
        for (size_t i = 0; i < count; ++i) {
            const int code = int(codes[i]);
            if (code == 0 || code == kStillUnresolved) continue;
            out.found.push_back(parent.unresolved[i]->edge);
            out.found.back().depth_change = code;
        }
    out.parent_arrays = &parent.arrays;  // picked from there if out is refined in turn
    for (uint32_t i : parent.unresolved_special) {
        int change = 0;
        bool resolved = true;
        for (uint32_t j = mesh_.special_offsets[i]; j < mesh_.special_offsets[i + 1] && resolved; ++j) {
            const int side = side_over_box(mesh_.planes[mesh_.special_faces[j].face], box, magnitude);
            resolved = side != 0;
            change -= mesh_.special_faces[j].sigma * side;
        }
        if (!resolved) out.unresolved_special.push_back(i);
        else if (change != 0) out.found.push_back(contour(mesh_.special_edges[i], change));
    }
    out.resolved.reserve(parent.resolved.size() + out.found.size());
    if (tighter_cone) {
        for (const ContourEdge* edge : parent.resolved)
            if (!below(*edge)) out.resolved.push_back(edge);
    } else {
        out.resolved.insert(out.resolved.end(), parent.resolved.begin(), parent.resolved.end());
    }
    for (const ContourEdge& edge : out.found) out.resolved.push_back(&edge);
}

namespace {

// The new index of each of `count` items in the order `each_named` names them first (names of
// items already numbered are skipped); the items never named follow in their order.
template <class EachNamed>
std::vector<uint32_t> order_of_first_naming(size_t count, EachNamed each_named) {
    constexpr uint32_t kUnset = 0xffffffffu;
    std::vector<uint32_t> new_index(count, kUnset);
    uint32_t next = 0;
    each_named([&](uint32_t item) {
        if (new_index[item] == kUnset) new_index[item] = next++;
    });
    for (uint32_t& index : new_index)
        if (index == kUnset) index = next++;
    return new_index;
}

}  // namespace

std::vector<uint32_t> DualBvh::face_order() const {
    return order_of_first_naming(mesh_.faces.size(), [&](auto&& name) {
        for (const LeafEdge& e : leaf_edges_) {
            name(e.face1());
            name(e.face2);
        }
    });
}

std::vector<uint32_t> DualBvh::vertex_order() const {
    return order_of_first_naming(mesh_.positions.size(), [&](auto&& name) {
        for (uint32_t i = 0; i < leaf_edges_.size(); ++i) {
            name(leaf_vertices(i)[0]);
            name(leaf_vertices(i)[1]);
        }
    });
}

std::vector<uint32_t> DualBvh::take_leaf_sources() {
    std::vector<uint32_t> sources;
    sources.swap(leaf_source_);
    return sources;
}

void DualBvh::renumber(const std::vector<uint32_t>& new_face, ThreadPool& pool) {
    pool.parallel_for(0, int64_t(leaf_edges_.size()), kBuildBlock, [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) {
            LeafEdge& e = leaf_edges_[size_t(i)];
            e.face1_and_sign = new_face[e.face1()] | (e.face1_and_sign & kNegativeSigma);
            e.face2 = new_face[e.face2];
        }
    });
    // The leaf edges under each node, [first, last): its slots' ranges together make one range (a
    // binary subtree's), and children follow their parents, so walk backwards.
    std::vector<std::array<uint32_t, 2>> node_edges(nodes_.size());
    auto slot_edges = [&](const Node4& node, int slot) -> std::array<uint32_t, 2> {
        if (node.count[slot] == 0) return node_edges[node.index[slot]];
        return {node.index[slot], node.index[slot] + node.count[slot]};
    };
    for (size_t n = nodes_.size(); n-- > 0;) {
        std::array<uint32_t, 2> range = slot_edges(nodes_[n], 0);
        for (int slot = 1; slot < 4 && nodes_[n].count[slot] != kEmpty; ++slot) {
            const std::array<uint32_t, 2> edges = slot_edges(nodes_[n], slot);
            range = {std::min(range[0], edges[0]), std::max(range[1], edges[1])};
        }
        node_edges[n] = range;
    }
    // The bounds, the costly part, one block per slot: the upper nodes' slots span most of the
    // edges each, so finer blocks share them out best. A slot's bounds depend on its edges alone,
    // so the nodes are the same on any thread count.
    pool.parallel_for(0, int64_t(4 * nodes_.size()), 1, [&](int64_t begin, int64_t end, int) {
        for (int64_t i = begin; i < end; ++i) {
            Node4& node = nodes_[size_t(i / 4)];
            const int slot = int(i % 4);
            if (node.count[slot] == kEmpty) continue;
            const std::array<uint32_t, 2> edges = slot_edges(node, slot);
            fill_slot(node, slot, edges[0], edges[1]);
        }
    });
}

int DualBvh::special_change(uint32_t index, Vec3 p) const {
    const uint32_t begin = mesh_.special_offsets[index], end = mesh_.special_offsets[index + 1];
    return depth_change(mesh_.planes, &mesh_.special_faces[begin], int(end - begin), p);
}

ContourEdge DualBvh::leaf_contour(uint32_t leaf_edge, int change) const {
    return contour(leaf_edge, change);  // leaf edge i is the mesh's edge i
}

UnresolvedEdge DualBvh::leaf_record(uint32_t leaf_edge) const {
    const LeafEdge& e = leaf_edges_[leaf_edge];
    return {leaf_contour(leaf_edge, 0), mesh_.planes[e.face1()], mesh_.planes[e.face2], e.sigma1(), -e.sigma1()};
}

void DualBvh::find_contours_brute_force(Vec3 p, Vec3 normal, HalfSpaceFilter filter, std::vector<ContourEdge>& out,
                                        ContourSearchStats& stats) const {
    test_special_edges(p, normal, filter, out, stats);
    // Every edge, with depth_change() of mesh.h on its faces: nothing of the tree but the list of
    // edges. Edge by edge, the half-space filter is exact for both filter levels (there are no
    // nodes to cull).
    for (uint32_t i = 0; i < leaf_edges_.size(); ++i) {
        const LeafEdge& e = leaf_edges_[i];
        ++stats.edges_tested;
        const EdgeFace faces[2] = {{e.face1(), e.sigma1()}, {e.face2, -e.sigma1()}};
        const int change = depth_change(mesh_.planes, faces, 2, p);
        if (change == 0) continue;
        if (filter != HalfSpaceFilter::None && edge_below(i, p, normal)) continue;
        out.push_back(contour(i, change));
    }
}

}  // namespace sb
