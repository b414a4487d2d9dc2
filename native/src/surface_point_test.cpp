// Unit tests of clear_lift (surface_point.h), checked against an independent segment-triangle test
// (Moeller-Trumbore in world coordinates over every face), not against the function's own helpers:
// run by tests/test_native_units.py through the CMake target surface_point_test.
//
// - Random soups: a point inside a random face, lifted by a random vector; the answer is the lifted
//   point when no other face crosses the segment, else the point halfway to the nearest crossing
//   (trials where a crossing lies within 1e-9 of an edge or of the segment's ends are skipped: the
//   tolerance decides those).
// - The floor: a model's face with a corner on the floor (z = 0), a point on it a hair above the
//   floor lifted through it stops between the two; one lifted upwards keeps its lift; a point on a
//   face lying in the floor's plane (contact) is not lifted at all.

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "mesh.h"
#include "ray_bvh.h"
#include "surface_point.h"
#include "unit_check.h"

using namespace sb;
using sb::unit::check;
using sb::unit::finish;

namespace {

struct Soup {
    std::vector<double> vertices;
    std::vector<int64_t> triangles;
    Vec3 vertex(int64_t i) const { return {vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]}; }
    void add(Vec3 a, Vec3 b, Vec3 c) {
        const int64_t base = int64_t(vertices.size() / 3);
        for (Vec3 v : {a, b, c}) vertices.insert(vertices.end(), {v.x, v.y, v.z});
        triangles.insert(triangles.end(), {base, base + 1, base + 2});
    }
};

// Where the segment s + t (q - s), t in [0, 1], crosses triangle (a, b, c): t, or -1; with the
// smallest barycentric weight at the crossing in `margin` (how far inside the triangle it is).
double crossing(Vec3 s, Vec3 q, Vec3 a, Vec3 b, Vec3 c, double& margin) {
    const Vec3 d = q - s, e1 = b - a, e2 = c - a;
    const Vec3 h = cross(d, e2);
    const double det = dot(e1, h);
    if (std::fabs(det) < 1e-300) return -1.0;
    const Vec3 o = s - a;
    const double u = dot(o, h) / det;
    const Vec3 k = cross(o, e1);
    const double v = dot(d, k) / det;
    const double t = dot(e2, k) / det;
    margin = std::fmin(std::fmin(u, v), 1.0 - u - v);
    return (margin >= 0.0 && t >= 0.0 && t <= 1.0) ? t : -1.0;
}

bool build(const Soup& soup, Mesh& mesh) {
    std::string error;
    ThreadPool pool(1);
    return build_mesh(soup.vertices.data(), int64_t(soup.vertices.size() / 3), soup.triangles.data(),
                      int64_t(soup.triangles.size() / 3), mesh, error, pool);
}

void test_random_soups(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int checked = 0;
    for (int trial = 0; trial < 400; ++trial) {
        Soup soup;
        for (int f = 0; f < 40; ++f) {
            const Vec3 centre = {u(rng), u(rng), u(rng)};
            soup.add(centre + 0.4 * Vec3{u(rng), u(rng), u(rng)}, centre + 0.4 * Vec3{u(rng), u(rng), u(rng)},
                     centre + 0.4 * Vec3{u(rng), u(rng), u(rng)});
        }
        Mesh mesh;
        if (!build(soup, mesh)) continue;
        ThreadPool pool(1);
        RayBvh rays(mesh, pool);
        SurfaceScratch scratch;
        for (int point = 0; point < 20; ++point, ++checked) {
            const int own = int(rng() % 40);
            double w1 = std::uniform_real_distribution<double>(0.05, 0.9)(rng);
            double w2 = std::uniform_real_distribution<double>(0.05, 0.95 - w1)(rng);
            const Vec3 a = soup.vertex(3 * own), b = soup.vertex(3 * own + 1), c = soup.vertex(3 * own + 2);
            const Vec3 s = (1.0 - w1 - w2) * a + w1 * b + w2 * c;
            const Vec3 q = s + std::uniform_real_distribution<double>(0.01, 0.6)(rng) * normalize({u(rng), u(rng), u(rng)});
            double first = 2.0;
            bool ambiguous = false;
            for (int f = 0; f < 40; ++f) {
                if (f == own) continue;
                double margin = 0.0;
                const double t = crossing(s, q, soup.vertex(3 * f), soup.vertex(3 * f + 1), soup.vertex(3 * f + 2), margin);
                if (t >= 0.0) {
                    ambiguous |= margin < 1e-9 || t < 1e-9 || t > 1.0 - 1e-9;
                    first = std::fmin(first, t);
                } else if (margin > -1e-9 && margin < 0.0) {
                    ambiguous = true;
                }
            }
            // A face that passes through s itself (another face of the soup touching the point) decides
            // by the contact rule; skip those too.
            for (int f = 0; f < 40 && !ambiguous; ++f) {
                if (f == own) continue;
                double margin = 0.0;
                const Vec3 fa = soup.vertex(3 * f), fb = soup.vertex(3 * f + 1), fc = soup.vertex(3 * f + 2);
                const Vec3 n = normalize(cross(fb - fa, fc - fa));
                if (std::fabs(dot(n, s - fa)) < 1e-9 && crossing(s - n, s + n, fa, fb, fc, margin) >= 0.0) ambiguous = true;
            }
            if (ambiguous) continue;
            const Vec3 got = clear_lift(mesh, rays, s, q, scratch);
            const Vec3 want = first <= 1.0 ? s + (0.5 * first) * (q - s) : q;
            check(length(got - want) <= 1e-9 * (1.0 + length(q - s)), "clear_lift: random soup", trial);
        }
    }
    check(checked > 5000, "clear_lift: enough random trials", checked);
}

void test_the_floor() {
    Soup soup;
    soup.add({-5, -5, 0}, {5, -5, 0}, {5, 5, 0});
    soup.add({-5, -5, 0}, {5, 5, 0}, {-5, 5, 0});
    // A model's face with one corner on the floor (its lowest vertex), rising from it.
    const Vec3 foot = {0.25, 0.5, 0.0}, b = {0.45, 0.5, 0.04}, c = {0.25, 0.7, 0.04};
    soup.add(foot, b, c);
    // A face lying in the floor's plane (a sole resting on it).
    const Vec3 sa = {-1, -1, 0}, sb = {-0.5, -1, 0}, sc = {-1, -0.5, 0};
    soup.add(sa, sb, sc);
    Mesh mesh;
    check(build(soup, mesh), "floor: builds", 0);
    ThreadPool pool(1);
    RayBvh rays(mesh, pool);
    SurfaceScratch scratch;
    // A point on the foot face 1e-5 above the floor, lifted 1e-4 straight down: it stops halfway to
    // the floor, above it.
    const double w = 1e-5 / 0.04;
    const Vec3 s = (1.0 - 2.0 * w) * foot + w * b + w * c;
    const Vec3 down = clear_lift(mesh, rays, s, s + Vec3{0, 0, -1e-4}, scratch);
    check(std::fabs(down.z - 0.5 * s.z) <= 1e-15, "floor: a lift through the floor stops halfway to it", 0);
    check(down.x == s.x && down.y == s.y, "floor: and stays on the line of the lift", 0);
    // The same point lifted up (away from the floor) keeps its lift, bit for bit.
    const Vec3 up_lifted = s + Vec3{0, 0, 1e-4};
    const Vec3 up = clear_lift(mesh, rays, s, up_lifted, scratch);
    check(up.x == up_lifted.x && up.y == up_lifted.y && up.z == up_lifted.z, "floor: a lift away from it is kept", 0);
    // A point of the sole (in the floor's plane): two surfaces meet there, it is not lifted at all.
    const Vec3 on_sole = (1.0 / 3.0) * (sa + sb + sc);
    const Vec3 sole = clear_lift(mesh, rays, on_sole, on_sole + Vec3{0.0, 0.0, -1e-3}, scratch);
    check(sole.x == on_sole.x && sole.y == on_sole.y && sole.z == on_sole.z, "floor: contact is not lifted", 0);
    // A point on the floor alone, lifted sideways within its plane: no face in the way but its own.
    const Vec3 open = {3.0, -2.0, 0.0};
    const Vec3 slid = clear_lift(mesh, rays, open, open + Vec3{0.0, 0.0, 1e-3}, scratch);
    check(slid.z == 1e-3, "floor: its own face does not stop a lift off it", 0);
}

}  // namespace

int main() {
    std::mt19937_64 rng(20261224);
    test_random_soups(rng);
    test_the_floor();
    return finish("surface_point_test");
}
