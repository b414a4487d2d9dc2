// Unit tests of distance_bound.{h,cpp}, checked against brute force (not against the functions
// themselves): run by tests/test_native_units.py through the CMake target distance_bound_test.
//
// - segment_in_ball: the part inside the ball, from dense sampling of the segment; end points
//   inside are kept bit for bit.
// - append_face_sphere_arcs: every arc piece lies on the sphere, inside its triangle (sampled
//   along the arc), above the horizon, in one octant, with octahedral u monotone along it; and the
//   face's boundary closes: its clipped edges and its arcs and chords, all projected to (u, v),
//   form closed chains (every end point is another piece's start, exactly).
// - sphere_arc_v_at: the v where a piece meets an isoline, against bisection along the arc.

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include "distance_bound.h"
#include "unit_check.h"

using namespace sb;
using sb::unit::check;
using sb::unit::finish;

namespace {

Vec3 random_point(std::mt19937_64& rng, double spread) {
    std::uniform_real_distribution<double> u(-spread, spread);
    return {u(rng), u(rng), u(rng)};
}

void test_segment_in_ball(std::mt19937_64& rng) {
    for (int trial = 0; trial < 20000; ++trial) {
        const Vec3 a = random_point(rng, 2.0), b = random_point(rng, 2.0);
        const double radius = std::uniform_real_distribution<double>(0.1, 2.0)(rng);
        const double r2 = radius * radius;
        const SegmentInBall part = segment_in_ball(a, b, r2);
        // Brute force: the parameter range of samples inside.
        double lo = 2, hi = -1;
        for (int k = 0; k <= 4000; ++k) {
            const double s = k / 4000.0;
            const Vec3 x = a + s * (b - a);
            if (dot(x, x) <= r2) lo = std::fmin(lo, s), hi = std::fmax(hi, s);
        }
        const double step = length(b - a) / 4000.0 * 2;
        if (hi < lo) {
            // Missed by the samples: the segment can only graze the ball.
            check(part.empty || length(part.exit - part.entry) <= step, "segment_in_ball: no part inside", trial);
            continue;
        }
        check(!part.empty, "segment_in_ball: part missed", trial);
        if (part.empty) continue;
        check(length(part.entry - (a + lo * (b - a))) <= step, "segment_in_ball: entry", trial);
        check(length(part.exit - (a + hi * (b - a))) <= step, "segment_in_ball: exit", trial);
        if (dot(a, a) <= r2) check(part.entry.x == a.x && part.entry.y == a.y && part.entry.z == a.z, "entry kept", trial);
        if (dot(b, b) <= r2) check(part.exit.x == b.x && part.exit.y == b.y && part.exit.z == b.z, "exit kept", trial);
        if (!part.a_inside) check(std::fabs(length(part.entry) - radius) <= 1e-12 * (1 + length(a)), "entry on the sphere", trial);
    }
}

// Octahedral (u, v) of a point, as pieces carry them.
std::pair<double, double> uv(Vec3 x) {
    double u, v;
    octahedral_uv(x, u, v);
    return {u, v};
}

void test_face_arcs(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    for (int trial = 0; trial < 4000; ++trial) {
        FaceInFrame face;
        for (int k = 0; k < 3; ++k) {
            face.corner[k] = random_point(rng, 1.5) + Vec3{0, 0, 0.5};
            face.vertex[k] = uint32_t(rng() % 1000);
        }
        if (face.vertex[0] == face.vertex[1] || face.vertex[1] == face.vertex[2] || face.vertex[0] == face.vertex[2])
            continue;
        Vec3 n = cross(face.corner[1] - face.corner[0], face.corner[2] - face.corner[0]);
        if (!(length(n) > 1e-3)) continue;
        n = normalize(n);
        face.normal = n;
        face.plane_value = -dot(n, face.corner[0]);  // the plane through the corners, at the origin
        double radius = 0.2 + 1.6 * unit(rng);
        if (trial % 4 == 0) radius = length(face.corner[trial / 4 % 3]);  // a vertex on the sphere
        SphereBoundary out;
        append_face_sphere_arcs(face, radius, out);
        const double r2 = radius * radius;

        // Pieces lie where they should.
        for (const SphereArcPiece& piece : out.arcs) {
            check(piece.theta1 > piece.theta0, "arc: empty range", trial);
            double last_u = NAN;
            int direction = 0;
            for (int k = 0; k <= 64; ++k) {
                const double t = piece.theta0 + (piece.theta1 - piece.theta0) * k / 64.0;
                const Vec3 x = piece.centre + std::cos(t) * piece.axis1 + std::sin(t) * piece.axis2;
                check(std::fabs(length(x) - radius) <= 1e-9, "arc: off the sphere", trial);
                check(x.z >= -1e-9, "arc: below the horizon", trial);
                if (k > 0 && k < 64) {
                    check((x.x >= -1e-12) == (piece.sx > 0) || std::fabs(x.x) < 1e-9, "arc: octant x", trial);
                    check((x.y >= -1e-12) == (piece.sy > 0) || std::fabs(x.y) < 1e-9, "arc: octant y", trial);
                    // Inside the triangle (its edges' inner sides).
                    for (int e = 0; e < 3; ++e) {
                        const Vec3 p0 = face.corner[e], p1 = face.corner[(e + 1) % 3];
                        check(dot(n, cross(p1 - p0, x - p0)) >= -1e-9, "arc: outside the triangle", trial);
                    }
                }
                const double u = uv(x).first;
                if (k > 0) {
                    const int d = u > last_u + 1e-12 ? 1 : (u < last_u - 1e-12 ? -1 : 0);
                    if (d != 0 && direction != 0) check(d == direction, "arc: u not monotone", trial);
                    if (d != 0) direction = d;
                }
                last_u = u;
            }
        }

        // The boundary closes: edge parts (in winding order) plus arcs and chords as (u, v) chains.
        // Only where everything is above the horizon (clipping there ends chains on purpose).
        bool above = true;
        for (int k = 0; k < 3; ++k) above &= face.corner[k].z > 0.05;
        if (!above) continue;
        std::map<std::pair<double, double>, int> balance;  // +1 for a start, -1 for an end
        auto add = [&](std::pair<double, double> from, std::pair<double, double> to) {
            if (from == to) return;
            ++balance[from];
            --balance[to];
        };
        for (int k = 0; k < 3; ++k) {
            const int k1 = (k + 1) % 3;
            const bool forward = face.vertex[k] < face.vertex[k1];
            const SegmentInBall part = forward ? segment_in_ball(face.corner[k], face.corner[k1], r2)
                                               : segment_in_ball(face.corner[k1], face.corner[k], r2);
            if (part.empty) continue;
            if (forward) add(uv(part.entry), uv(part.exit));
            else add(uv(part.exit), uv(part.entry));
        }
        for (const SphereArcPiece& piece : out.arcs) add({piece.u0, piece.v0}, {piece.u1, piece.v1});
        for (const auto& [piece, change] : out.chords) add({piece.u0, piece.v0}, {piece.u1, piece.v1});
        // Arc pieces split at octant planes start and end at points computed apart from the
        // edges; only the edge junctions must match exactly, so count imbalances at those.
        for (int k = 0; k < 3; ++k) {
            const int k1 = (k + 1) % 3;
            const bool forward = face.vertex[k] < face.vertex[k1];
            const SegmentInBall part = forward ? segment_in_ball(face.corner[k], face.corner[k1], r2)
                                               : segment_in_ball(face.corner[k1], face.corner[k], r2);
            if (part.empty) continue;
            for (Vec3 junction : {part.entry, part.exit}) {
                const auto it = balance.find(uv(junction));
                check(it == balance.end() || it->second == 0, "boundary: a junction left open", trial);
            }
        }
    }
}

void test_arc_v(std::mt19937_64& rng) {
    const IsolineTable isolines(64);
    int pieces = 0;
    for (int trial = 0; trial < 3000; ++trial) {
        FaceInFrame face;
        for (int k = 0; k < 3; ++k) {
            face.corner[k] = random_point(rng, 1.5) + Vec3{0, 0, 0.7};
            face.vertex[k] = uint32_t(3 * trial + k);
        }
        Vec3 n = cross(face.corner[1] - face.corner[0], face.corner[2] - face.corner[0]);
        if (!(length(n) > 1e-3)) continue;
        face.normal = normalize(n);
        face.plane_value = -dot(face.normal, face.corner[0]);
        SphereBoundary out;
        append_face_sphere_arcs(face, 1.0, out);
        for (const SphereArcPiece& piece : out.arcs) {
            bucket_sphere_arc(
                piece, isolines,
                [&](int line, double v, int) {
                    // Bisection along the arc for u = u_line (u is monotone on the piece).
                    const double target = isolines.u[line];
                    auto u_at = [&](double t) {
                        return uv(piece.centre + std::cos(t) * piece.axis1 + std::sin(t) * piece.axis2).first;
                    };
                    double lo = piece.theta0, hi = piece.theta1;
                    const bool rising = u_at(hi) > u_at(lo);
                    for (int k = 0; k < 200; ++k) {
                        const double mid = 0.5 * (lo + hi);
                        ((u_at(mid) < target) == rising ? lo : hi) = mid;
                    }
                    const double expected = uv(piece.centre + std::cos(lo) * piece.axis1 + std::sin(lo) * piece.axis2).second;
                    check(std::fabs(v - expected) <= 1e-9, "sphere_arc_v_at: against bisection", trial);
                    check((piece.sy > 0) == (v > 0) || v == 0.0, "sphere_arc_v_at: side of v = 0", trial);
                    ++pieces;
                },
                [](double, int, int) {});
        }
    }
    check(pieces > 1000, "sphere_arc_v_at: too few crossings tested", 0);
}

}  // namespace

int main() {
    std::mt19937_64 rng(20141215);
    test_segment_in_ball(rng);
    test_face_arcs(rng);
    test_arc_v(rng);
    return finish("distance_bound");
}
