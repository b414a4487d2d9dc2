#include "ray_bvh.h"

#include <cmath>
#include <utility>

#include "bvh_builder.h"

namespace sb {
namespace {

// A ray sheared to run along +z (Woop, Benthin and Wald 2013), so that its tests against a
// triangle are edge functions of the vertices' sheared x and y: watertight, with exact signs.
struct ShearedRay {
    Vec3 origin, direction, inverse;
    int kx = 0, ky = 1, kz = 2;
    double sx = 0, sy = 0, sz = 0;

    ShearedRay(Vec3 o, Vec3 d) : origin(o), direction(d), inverse{1.0 / d.x, 1.0 / d.y, 1.0 / d.z} {
        kz = 0;
        if (std::fabs(d.y) > std::fabs(d[kz])) kz = 1;
        if (std::fabs(d.z) > std::fabs(d[kz])) kz = 2;
        kx = (kz + 1) % 3, ky = (kx + 1) % 3;
        if (d[kz] < 0) std::swap(kx, ky);
        sx = d[kx] / d[kz], sy = d[ky] / d[kz], sz = 1.0 / d[kz];
    }

    /// A triangle seen along the ray: its edge functions (one per vertex, of the opposite edge) and
    /// the vertices' offsets from the origin along the ray's main axis.
    struct Triangle {
        double e[3];
        double z[3];
    };
    Triangle triangle(Vec3 a_world, Vec3 b_world, Vec3 c_world) const {
        const Vec3 a = a_world - origin, b = b_world - origin, c = c_world - origin;
        const double ax = a[kx] - sx * a[kz], ay = a[ky] - sy * a[kz];
        const double bx = b[kx] - sx * b[kz], by = b[ky] - sy * b[kz];
        const double cx = c[kx] - sx * c[kz], cy = c[ky] - sy * c[kz];
        return {{cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax}, {a[kz], b[kz], c[kz]}};
    }

    /// Whether the ray meets the box between 0 and t_far (boxes with lo and hi, of any node type).
    template <class Node>
    bool meets_box(const Node& node, double t_far) const {
        double t_near = 0.0;
        for (int k = 0; k < 3; ++k) {
            if (direction[k] == 0.0) {
                if (origin[k] < node.lo[k] || origin[k] > node.hi[k]) return false;
                continue;
            }
            double t0 = (node.lo[k] - origin[k]) * inverse[k], t1 = (node.hi[k] - origin[k]) * inverse[k];
            if (t0 > t1) std::swap(t0, t1);
            t_near = max_of(t_near, t0);
            t_far = min_of(t_far, t1 * (1 + 4e-16));
            if (t_near > t_far) return false;
        }
        return true;
    }
};

}  // namespace

RayBvh::RayBvh(const Mesh& mesh, ThreadPool& pool) : mesh_(mesh) {
    // Build keys in single precision (they only shape the tree); the nodes' bounds are computed
    // below from the exact vertices.
    std::vector<Box<3, float>> boxes(mesh.faces.size());
    pool.parallel_for(0, int64_t(boxes.size()), 1 << 14, [&](int64_t begin, int64_t end, int) {
        for (int64_t f = begin; f < end; ++f)
            for (uint32_t v : mesh.faces[size_t(f)]) boxes[size_t(f)].extend_point(mesh.positions[v]);
    });
    auto surface_area = [](const Box<3, float>& b) {
        const double x = b.extent(0), y = b.extent(1), z = b.extent(2);
        return x * y + y * z + z * x + 1e-12;
    };
    const auto built = build_bvh(std::move(boxes), leaf_faces_, 4, surface_area, 0, &pool);

    // Bounds of every node from the exact vertices (children follow their parents, so walk
    // backwards): a leaf's inflated slightly, so that the slab test can only err on the side of
    // visiting a node, and rounded outwards; an inner node's the union of its children's. The
    // leaves' first, on the pool (each from its own faces alone, so the same on any thread count).
    nodes_.resize(built.size());
    pool.parallel_for(0, int64_t(built.size()), 1 << 12, [&](int64_t begin, int64_t end, int) {
        for (int64_t n = begin; n < end; ++n) {
            if (!built[size_t(n)].is_leaf()) continue;
            Node& node = nodes_[size_t(n)];
            node.index = built[size_t(n)].index;
            node.count = built[size_t(n)].count;
            Box<3> box;
            for (uint32_t i = node.index; i < node.index + node.count; ++i)
                for (uint32_t v : mesh.faces[leaf_faces_[i]]) box.extend_point(mesh.positions[v]);
            for (int k = 0; k < 3; ++k) {
                const double pad = 1e-12 * (1.0 + std::fabs(box.lo[k]) + std::fabs(box.hi[k]));
                node.lo[k] = round_down_to_float(box.lo[k] - pad);
                node.hi[k] = round_up_to_float(box.hi[k] + pad);
            }
        }
    });
    for (size_t n = built.size(); n-- > 0;) {
        if (!built[n].is_leaf()) {
            Node& node = nodes_[n];
            node.index = built[n].index;
            node.count = built[n].count;
            const Node& a = nodes_[node.index];
            const Node& b = nodes_[node.index + 1];
            for (int k = 0; k < 3; ++k) {
                node.lo[k] = std::min(a.lo[k], b.lo[k]);
                node.hi[k] = std::max(a.hi[k], b.hi[k]);
            }
        }
    }
}

template <class NodeTest, class FaceVisit>
void RayBvh::walk(NodeTest&& node_test, FaceVisit&& visit_face) const {
    if (nodes_.empty()) return;
    uint32_t stack[128];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
        const Node& node = nodes_[stack[--top]];
        if (!node_test(node)) continue;
        if (!node.count) {
            stack[top++] = node.index + 1;
            stack[top++] = node.index;
            continue;
        }
        for (uint32_t i = node.index; i < node.index + node.count; ++i) visit_face(leaf_faces_[i]);
    }
}

RayCount RayBvh::count_crossings(Vec3 origin, Vec3 direction, double t_max) const {
    // A limited ray: crossings within this relative distance of t_max are too close to call.
    constexpr double kLimitSlack = 1e-9;
    const bool limited = t_max < INFINITY;
    // Watertight ray/triangle tests (Woop, Benthin and Wald 2013).
    const ShearedRay ray(origin, direction);
    const double box_limit = limited ? t_max * (1 + kLimitSlack) : INFINITY;
    RayCount result;
    walk([&](const Node& node) { return ray.meets_box(node, box_limit); }, [&](uint32_t f) {
        const ShearedRay::Triangle tri = ray.triangle(mesh_.positions[mesh_.faces[f][0]], mesh_.positions[mesh_.faces[f][1]],
                                                     mesh_.positions[mesh_.faces[f][2]]);
        const double (&e)[3] = tri.e;
        const double total = std::fabs(e[0]) + std::fabs(e[1]) + std::fabs(e[2]);
        // Classify each edge function as clearly positive, clearly negative, or within rounding.
        bool positive = false, negative = false, near_zero = false;
        for (double v : e) {
            if (std::fabs(v) <= 1e-12 * total) near_zero = true;
            else if (v > 0) positive = true;
            else negative = true;
        }
        if (positive && negative) return;  // clearly outside
        const double det = e[0] + e[1] + e[2];
        const double t_scaled = ray.sz * (e[0] * tri.z[0] + e[1] * tri.z[1] + e[2] * tri.z[2]);
        const double t_magnitude =
            std::fabs(ray.sz) * (std::fabs(e[0] * tri.z[0]) + std::fabs(e[1] * tri.z[1]) + std::fabs(e[2] * tri.z[2]));
        if (total == 0.0 || near_zero) {
            // Through an edge or vertex, or in the face's plane: unless clearly behind, ambiguous.
            const bool behind = t_scaled * det < 0 && std::fabs(t_scaled) > 1e-12 * t_magnitude;
            const bool beyond = limited && det != 0.0 && t_scaled / det > t_max * (1 + kLimitSlack);
            if (!behind && !beyond) result.ambiguous = true;
            return;
        }
        if (std::fabs(t_scaled) <= 1e-12 * t_magnitude) {
            result.ambiguous = true;  // the face passes through the origin
            return;
        }
        if ((t_scaled > 0) != (det > 0)) return;  // behind the origin
        if (limited) {
            const double t = t_scaled / det;
            if (t > t_max * (1 + kLimitSlack)) return;  // beyond the limit
            if (t >= t_max * (1 - kLimitSlack)) {
                result.ambiguous = true;
                return;
            }
        }
        // A ray almost in the face's plane sees it as a sliver whose facing is a rounding matter.
        const Vec4& plane = mesh_.planes[f];
        if (std::fabs(plane.x * direction.x + plane.y * direction.y + plane.z * direction.z) < 1e-9 * length(direction))
            result.ambiguous = true;
        ++result.crossings;
    });
    return result;
}

void RayBvh::faces_crossing_sphere(Vec3 centre, double radius, Vec3 normal, std::vector<uint32_t>& out) const {
    const double radius2 = radius * radius;
    auto box_meets_sphere = [&](const Node& node) {
        double near2 = 0.0, far2 = 0.0, top = 0.0;
        for (int k = 0; k < 3; ++k) {
            const double lo = node.lo[k] - centre[k], hi = node.hi[k] - centre[k];
            const double nearest = lo > 0.0 ? lo : (hi < 0.0 ? -hi : 0.0), farthest = max_of(-lo, hi);
            near2 += nearest * nearest;
            far2 += farthest * farthest;
            top += normal[k] > 0.0 ? normal[k] * hi : normal[k] * lo;  // highest point above the plane
        }
        // The box holds points on both sides of the sphere (boxes are padded, so this is safe).
        return near2 <= radius2 * (1 + 1e-9) && far2 >= radius2 * (1 - 1e-9) && top >= 0.0;
    };
    walk(box_meets_sphere, [&](uint32_t f) { out.push_back(f); });
}

RayHit RayBvh::closest_hit(Vec3 origin, Vec3 direction, double t_max) const {
    // The same sheared ray as count_crossings, kept exact in its signs.
    const ShearedRay ray(origin, direction);
    RayHit best;
    double best_t = t_max;
    walk([&](const Node& node) { return ray.meets_box(node, best_t); }, [&](uint32_t f) {
        const ShearedRay::Triangle tri = ray.triangle(mesh_.positions[mesh_.faces[f][0]], mesh_.positions[mesh_.faces[f][1]],
                                                     mesh_.positions[mesh_.faces[f][2]]);
        const double e0 = tri.e[0], e1 = tri.e[1], e2 = tri.e[2];
        // Either facing: all edge functions of one sign (zero counts as both: edges are shared).
        if ((e0 < 0 || e1 < 0 || e2 < 0) && (e0 > 0 || e1 > 0 || e2 > 0)) return;
        const double det = e0 + e1 + e2;
        if (det == 0.0) return;  // seen edge-on
        const double t = ray.sz * (e0 * tri.z[0] + e1 * tri.z[1] + e2 * tri.z[2]) / det;
        if (!(t >= 0.0) || t > best_t) return;
        if (t == best_t && best.face >= 0 && mesh_.face_input_index[f] > mesh_.face_input_index[size_t(best.face)]) return;
        best.face = f;
        best.t = t;
        best.barycentric[0] = e0 / det;
        best.barycentric[1] = e1 / det;
        best.barycentric[2] = e2 / det;
        best_t = t;
    });
    return best;
}

void RayBvh::faces_in_box(Vec3 lo, Vec3 hi, std::vector<uint32_t>& out) const {
    auto overlaps = [&](const Node& node) {
        for (int k = 0; k < 3; ++k)
            if (node.hi[k] < lo[k] || node.lo[k] > hi[k]) return false;
        return true;
    };
    walk(overlaps, [&](uint32_t f) {
        for (int k = 0; k < 3; ++k) {
            const double a = mesh_.positions[mesh_.faces[f][0]][k], b = mesh_.positions[mesh_.faces[f][1]][k];
            const double c = mesh_.positions[mesh_.faces[f][2]][k];
            if (max_of(a, max_of(b, c)) < lo[k] || min_of(a, min_of(b, c)) > hi[k]) return;
        }
        out.push_back(f);
    });
}

bool RayBvh::faces_near(Vec3 p, double tolerance, std::vector<uint32_t>& out) const {
    const size_t before = out.size();
    auto box_holds_point = [&](const Node& node) {
        bool inside = true;
        for (int k = 0; k < 3; ++k) inside &= p[k] >= node.lo[k] - tolerance && p[k] <= node.hi[k] + tolerance;
        return inside;
    };
    walk(box_holds_point, [&](uint32_t f) {
        // In the face's plane and inside its own bounds: a face seen edge-on from far away (its plane
        // alone through p) has no area to gain or lose, so it does not count.
        if (std::fabs(plane_value(mesh_.planes[f], p)) > tolerance) return;
        for (int k = 0; k < 3; ++k) {
            const double a = mesh_.positions[mesh_.faces[f][0]][k], b = mesh_.positions[mesh_.faces[f][1]][k];
            const double c = mesh_.positions[mesh_.faces[f][2]][k];
            if (p[k] < min_of(a, min_of(b, c)) - tolerance || p[k] > max_of(a, max_of(b, c)) + tolerance) return;
        }
        out.push_back(f);
    });
    return out.size() > before;
}

}  // namespace sb
