// Unit tests of unresolved_arrays.{h,cpp}: the single-precision tests must never decide what
// double precision would decide otherwise. Run by tests/test_native_units.py through the CMake
// target unresolved_arrays_test. Planes are placed at chosen distances (0, 1e-12 ... 1e-1) from
// the box's or the point's extreme, where rounding decides, and checked against plane_value in
// double precision at the box's corners and at points inside it:
//
// - resolve_over_box: a resolved edge has the code's depth change at every point of the box; an
//   edge it drops is a contour edge of none of them or lies below every tangent plane of the cone.
// - changes_at_point: every change it is sure of is the exact one (depth_change of mesh.h).

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "unit_check.h"
#include "unresolved_arrays.h"

using namespace sb;
using sb::unit::check;
using sb::unit::finish;

namespace {

Vec3 random_unit(std::mt19937_64& rng) {
    std::normal_distribution<double> g;
    const Vec3 v = {g(rng), g(rng), g(rng)};
    return v / length(v);
}

// Distances from a plane to the extreme point where single or double rounding decides.
double random_distance(std::mt19937_64& rng) {
    static const double scales[] = {0.0, 1e-12, 1e-10, 1e-9, 1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 1e-5, 1e-3, 1e-1};
    const double scale = scales[std::uniform_int_distribution<int>(0, 11)(rng)];
    return (std::uniform_int_distribution<int>(0, 1)(rng) ? 1.0 : -1.0) * scale *
           std::uniform_real_distribution<double>(0.5, 1.0)(rng);
}

int side_at(const Vec4& plane, Vec3 p) { return plane_value(plane, p) >= 0.0 ? 1 : -1; }

// A plane with unit normal n at signed distance `distance` from the point x: plane_value(x) ~ distance.
Vec4 plane_near(Vec3 n, Vec3 x, double distance) { return {n.x, n.y, n.z, distance - dot(n, x)}; }

void test_resolve_over_box(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> unit(-1.0, 1.0), fraction(0.0, 1.0);
    static const double extents[] = {0.0, 1e-6, 1e-3, 0.01, 0.1};
    int resolved = 0, unresolved = 0, dropped_below = 0;
    for (int trial = 0; trial < 4000; ++trial) {
        ArraysBox box;
        box.centre = {unit(rng), unit(rng), unit(rng)};
        for (int k = 0; k < 3; ++k) box.half_extent[k] = extents[std::uniform_int_distribution<int>(0, 4)(rng)];
        box.cull_below = trial % 2 == 1;
        box.mean_normal = random_unit(rng);
        box.normal_spread = trial % 4 == 1 ? 0.0 : 0.3 * fraction(rng);
        // As dual_bvh.cpp's below_reach_of, without the 1e-12 term (the arrays add their own).
        const Vec3 h = box.half_extent, m = box.mean_normal;
        box.below_reach = std::fabs(m.x) * h.x + std::fabs(m.y) * h.y + std::fabs(m.z) * h.z +
                          box.normal_spread * (h.x + h.y + h.z);
        // The corners and a few points inside, and normals of the cone (its axis and rim).
        std::vector<Vec3> points;
        for (int c = 0; c < 8; ++c)
            points.push_back({box.centre.x + ((c & 1) ? h.x : -h.x), box.centre.y + ((c & 2) ? h.y : -h.y),
                              box.centre.z + ((c & 4) ? h.z : -h.z)});
        for (int i = 0; i < 8; ++i)
            points.push_back({box.centre.x + unit(rng) * h.x, box.centre.y + unit(rng) * h.y,
                              box.centre.z + unit(rng) * h.z});
        UnresolvedArrays arrays;
        arrays.reset(box.centre + Vec3{0.1 * unit(rng), 0.1 * unit(rng), 0.1 * unit(rng)});
        const int edges = 64;
        arrays.resize(edges);
        std::vector<Vec4> plane1(edges), plane2(edges);
        std::vector<int> sigma1(edges), sigma2(edges);
        std::vector<Vec3> end_a(edges), end_b(edges);
        for (int e = 0; e < edges; ++e) {
            // Each plane grazes the corner that is extreme along its normal (or its opposite).
            for (int j = 0; j < 2; ++j) {
                const Vec3 n = random_unit(rng);
                Vec3 extreme = box.centre;
                const double towards = std::uniform_int_distribution<int>(0, 1)(rng) ? 1.0 : -1.0;
                for (int k = 0; k < 3; ++k) extreme[k] += (n[k] * towards >= 0 ? h[k] : -h[k]);
                (j == 0 ? plane1 : plane2)[e] = plane_near(n, extreme, random_distance(rng));
            }
            sigma1[e] = std::uniform_int_distribution<int>(0, 1)(rng) ? 1 : -1;
            sigma2[e] = e % 8 == 0 ? 0 : (std::uniform_int_distribution<int>(0, 1)(rng) ? 1 : -1);
            if (sigma2[e] == 0) plane2[e] = Vec4{};
            // End points near the lowest tangent plane of the box's points (so "below" is close).
            for (Vec3* end : {&end_a[e], &end_b[e]}) {
                const Vec3 base = points[std::uniform_int_distribution<int>(0, 7)(rng)];
                const Vec3 along = {unit(rng), unit(rng), unit(rng)};
                *end = base + along - dot(along, m) * m + m * (random_distance(rng) - box.below_reach * fraction(rng));
            }
            arrays.set(size_t(e), plane1[e], plane2[e], sigma1[e], sigma2[e], end_a[e], end_b[e]);
        }
        std::vector<float> codes;
        resolve_over_box(arrays, box, codes);
        for (int e = 0; e < edges; ++e) {
            const int code = int(codes[size_t(e)]);
            if (code == kStillUnresolved) {
                ++unresolved;
                continue;
            }
            // The change at every point, as depth_change() gives it.
            bool same = true, none = true;
            for (const Vec3& p : points) {
                const int change = -(sigma1[e] * side_at(plane1[e], p) + sigma2[e] * side_at(plane2[e], p));
                same = same && change == code;
                none = none && change == 0;
            }
            if (code != 0) {
                ++resolved;
                check(same, "resolve_over_box: a resolved change differs at a point of the box", trial);
                continue;
            }
            if (none) continue;
            // Dropped although a contour edge somewhere: it must lie below every tangent plane.
            ++dropped_below;
            check(box.cull_below, "resolve_over_box: a contour edge dropped without the horizon test", trial);
            bool below = true;
            for (int s = 0; s < 16 && below; ++s) {
                Vec3 n = box.mean_normal;
                if (s > 0 && box.normal_spread > 0) {
                    // A normal on the cone's rim: |n - m| = spread.
                    Vec3 t = random_unit(rng);
                    t = t - dot(t, m) * m;
                    t = t / length(t);
                    const double angle = 2.0 * std::asin(std::fmin(1.0, 0.5 * box.normal_spread));
                    n = std::cos(angle) * m + std::sin(angle) * t;
                }
                for (const Vec3& p : points)
                    below = below && dot(n, end_a[e] - p) < 0.0 && dot(n, end_b[e] - p) < 0.0;
            }
            check(below, "resolve_over_box: a dropped edge is not below every tangent plane", trial);
        }
    }
    check(resolved > 5000 && unresolved > 10000 && dropped_below > 1000,
          "resolve_over_box: too few cases of each kind", 0);
    std::printf("resolve_over_box: %d resolved, %d unresolved, %d below\n", resolved, unresolved, dropped_below);
}

void test_changes_at_point(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    int sure = 0, unsure = 0;
    for (int trial = 0; trial < 4000; ++trial) {
        const Vec3 origin = {unit(rng), unit(rng), unit(rng)};
        const Vec3 p = origin + Vec3{0.05 * unit(rng), 0.05 * unit(rng), 0.05 * unit(rng)};
        UnresolvedArrays arrays;
        arrays.reset(origin);
        const int edges = 64;
        arrays.resize(edges);
        std::vector<Vec4> plane1(edges), plane2(edges);
        std::vector<int> sigma1(edges), sigma2(edges);
        for (int e = 0; e < edges; ++e) {
            plane1[e] = plane_near(random_unit(rng), p, random_distance(rng));
            plane2[e] = plane_near(random_unit(rng), p, random_distance(rng));
            sigma1[e] = std::uniform_int_distribution<int>(0, 1)(rng) ? 1 : -1;
            sigma2[e] = e % 8 == 0 ? 0 : (std::uniform_int_distribution<int>(0, 1)(rng) ? 1 : -1);
            if (sigma2[e] == 0) plane2[e] = Vec4{};
            arrays.set(size_t(e), plane1[e], plane2[e], sigma1[e], sigma2[e], p, p);
        }
        const float* planes1[4] = {arrays.plane1[0].data(), arrays.plane1[1].data(), arrays.plane1[2].data(),
                                   arrays.plane1[3].data()};
        const float* planes2[4] = {arrays.plane2[0].data(), arrays.plane2[1].data(), arrays.plane2[2].data(),
                                   arrays.plane2[3].data()};
        std::vector<int8_t> changes(edges);
        const size_t count = changes_at_point(size_t(edges), planes1, planes2, arrays.sigma1.data(),
                                              arrays.sigma2.data(), origin, arrays.largest_offset, p, changes.data());
        size_t counted = 0;
        for (int e = 0; e < edges; ++e) {
            if (changes[size_t(e)] == kUnsureChange) {
                ++counted;
                ++unsure;
                continue;
            }
            ++sure;
            const int exact = -(sigma1[e] * side_at(plane1[e], p) + sigma2[e] * side_at(plane2[e], p));
            check(changes[size_t(e)] == exact, "changes_at_point: a sure change is not the exact one", trial);
        }
        check(counted == count, "changes_at_point: the count of unsure changes", trial);
    }
    check(sure > 20000 && unsure > 10000, "changes_at_point: too few cases of each kind", 0);
    std::printf("changes_at_point: %d sure, %d unsure\n", sure, unsure);
}

}  // namespace

int main() {
    std::mt19937_64 rng(20261224);
    test_resolve_over_box(rng);
    test_changes_at_point(rng);
    return finish("unresolved_arrays");
}
