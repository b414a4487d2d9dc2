#include "distance_bound.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sb {
namespace {

constexpr double kTwoPi = 6.283185307179586;

// Below this radius (relative to R) a face's circle is a speck: its arcs are replaced by their
// chords (the region they bound covers less than 1e-13 of the sphere either way).
constexpr double kSpeckCircle = 1e-7;

// An angle between two points of a circle of radius rho on a sphere of radius R is known to about
// 1e-16 R / rho; below this many times that, which way the arc runs is decided geometrically.
constexpr double kAngleTrust = 1e7 * 1e-16;

// The roots of A cos(t) + B sin(t) + K = 0 where the left side changes sign (a touching, double
// root is left out: nothing crosses there). Returns their number.
int sign_changes(double A, double B, double K, double roots[2]) {
    const double r = std::hypot(A, B);
    if (!(r > 0.0)) return 0;
    const double c = -K / r;
    if (!(c > -1.0 && c < 1.0)) return 0;
    const double phi = std::atan2(B, A), delta = std::acos(c);
    roots[0] = phi - delta;
    roots[1] = phi + delta;
    return 2;
}

// Angle in [0, 2 pi) of `angle` - `origin`.
double offset_from(double angle, double origin) {
    double x = std::fmod(angle - origin, kTwoPi);
    if (x < 0.0) x += kTwoPi;
    return x >= kTwoPi ? 0.0 : x;
}

// A circle on the sphere |x| = R: x(theta) = centre + cos(theta) axis1 + sin(theta) axis2.
struct Circle {
    Vec3 centre, axis1, axis2;
    double rho;   // |axis1| = |axis2|
    Vec3 e1, e2;  // unit axes, e1 x e2 = the face normal

    Vec3 at(double theta) const { return centre + std::cos(theta) * axis1 + std::sin(theta) * axis2; }
    double angle_of(Vec3 x) const {
        const Vec3 d = x - centre;
        return std::atan2(dot(d, e2), dot(d, e1));
    }
};

// A point on the arc and its angle (relative to the arc's start).
struct ArcNode {
    double offset;
    Vec3 point;
};

// Cuts the arc from theta_start over `span` (> 0) into upper-hemisphere, one-octant, u-monotone
// pieces. `start` and `end` are its end points when they are junctions with edges (kept bit for
// bit); otherwise the points are computed, with the coordinate that vanishes at an octant plane set
// to exactly zero (as split_into_octant_pieces does). A full circle passes the same start and end.
void emit_arc(const Circle& circle, double theta_start, double span, const Vec3* start, const Vec3* end,
              int depth_change, SphereBoundary& out) {
    ArcNode nodes[8];
    int count = 0;
    nodes[count++] = {0.0, start ? *start : circle.at(theta_start)};
    for (int k = 0; k < 3; ++k) {
        double roots[2];
        const int n = sign_changes(circle.axis1[k], circle.axis2[k], circle.centre[k], roots);
        for (int r = 0; r < n; ++r) {
            const double offset = offset_from(roots[r], theta_start);
            if (!(offset > 0.0 && offset < span)) continue;
            Vec3 x = circle.at(theta_start + offset);
            x[k] = 0.0;
            nodes[count++] = {offset, x};
        }
    }
    for (int i = 2; i < count; ++i)
        for (int j = i; j > 1 && nodes[j].offset < nodes[j - 1].offset; --j) std::swap(nodes[j], nodes[j - 1]);
    nodes[count++] = {span, end ? *end : circle.at(theta_start + span)};

    auto push = [&](double t0, Vec3 a, double t1, Vec3 b, int sx, int sy) {
        SphereArcPiece piece;
        piece.centre = circle.centre;
        piece.axis1 = circle.axis1;
        piece.axis2 = circle.axis2;
        piece.theta0 = t0;
        piece.theta1 = t1;
        octahedral_uv(a, piece.u0, piece.v0);
        octahedral_uv(b, piece.u1, piece.v1);
        if (piece.u0 == piece.u1 && piece.v0 == piece.v1) return;  // crosses nothing
        piece.sx = sx;
        piece.sy = sy;
        piece.depth_change = depth_change;
        out.arcs.push_back(piece);
    };
    for (int i = 0; i + 1 < count; ++i) {
        const double t0 = theta_start + nodes[i].offset, t1 = theta_start + nodes[i + 1].offset;
        if (!(t1 > t0)) continue;
        const Vec3 middle = circle.at(0.5 * (t0 + t1));
        if (!(middle.z > 0.0)) continue;  // below the horizon
        const int sx = middle.x >= 0.0 ? 1 : -1, sy = middle.y >= 0.0 ? 1 : -1;
        // Where u = x / (sx x + sy y + z) turns along the circle: d/dtheta (N / D) = 0 with
        // N = a1 + b1 cos + c1 sin, D = a2 + b2 cos + c2 sin.
        const Vec3 L = {double(sx), double(sy), 1.0};
        const double a1 = circle.centre.x, b1 = circle.axis1.x, c1 = circle.axis2.x;
        const double a2 = dot(L, circle.centre), b2 = dot(L, circle.axis1), c2 = dot(L, circle.axis2);
        double turns[2];
        const int n = sign_changes(a1 * c2 - a2 * c1, a2 * b1 - a1 * b2, b1 * c2 - b2 * c1, turns);
        double cut[4] = {t0};
        Vec3 cut_point[4] = {nodes[i].point};
        int cuts = 1;
        for (int r = 0; r < n; ++r) {
            const double t = t0 + offset_from(turns[r], t0);
            if (t > t0 && t < t1) {
                cut[cuts] = t;
                cut_point[cuts++] = circle.at(t);
            }
        }
        if (cuts == 3 && cut[2] < cut[1]) {
            std::swap(cut[1], cut[2]);
            std::swap(cut_point[1], cut_point[2]);
        }
        cut[cuts] = t1;
        cut_point[cuts] = nodes[i + 1].point;
        for (int c = 0; c < cuts; ++c) {
            const Vec3 a = cut_point[c], b = cut_point[c + 1];
            // A piece that leaves v = 0 and comes back to it would cross the anchor's line twice
            // with one end point each way: halve it so each half has one end on the line.
            if (a.y == 0.0 && b.y == 0.0 && cut[c + 1] > cut[c]) {
                const double mid = 0.5 * (cut[c] + cut[c + 1]);
                const Vec3 m = circle.at(mid);
                push(cut[c], a, mid, m, sx, sy);
                push(mid, m, cut[c + 1], b, sx, sy);
            } else {
                push(cut[c], a, cut[c + 1], b, sx, sy);
            }
        }
    }
}

// A straight stand-in for an arc too short to tell from its chord: clipped to the hemisphere and
// split at the octant planes as the integrator does with contour edges.
void emit_chord(Vec3 a, Vec3 b, int depth_change, SphereBoundary& out) {
    if (!clip_to_upper_hemisphere(a, b)) return;
    OctantPiece pieces[4];
    const int count = split_into_octant_pieces(a, b, false, pieces);
    for (int k = 0; k < count; ++k) out.chords.push_back({pieces[k], depth_change});
}

}  // namespace

SegmentInBall segment_in_ball(Vec3 a, Vec3 b, double radius2) {
    SegmentInBall part;
    part.a_inside = dot(a, a) <= radius2;
    part.b_inside = dot(b, b) <= radius2;
    if (part.a_inside && part.b_inside) {
        part.empty = false;
        part.entry = a;
        part.exit = b;
        return part;
    }
    // |a + s d|^2 = radius2: A s^2 + 2 B s + C = 0, roots in the numerically stable form.
    const Vec3 d = b - a;
    const double A = dot(d, d), B = dot(a, d), C = dot(a, a) - radius2;
    const bool one_inside = part.a_inside || part.b_inside;
    // Note: with an end inside there is a crossing whatever rounding says (an end exactly on the
    // sphere can make the discriminant a hair negative): a face's boundary relies on it.
    const double discriminant = one_inside ? max_of(0.0, B * B - A * C) : B * B - A * C;
    if (!(A > 0.0) || !(discriminant >= 0.0)) return part;  // both ends outside (A = 0: a == b)
    const double root = std::sqrt(discriminant);
    double s_low, s_high;
    if (B >= 0.0) {
        const double q = -(B + root);
        s_low = q / A;
        s_high = q != 0.0 ? C / q : 0.0;
    } else {
        const double q = root - B;
        s_high = q / A;
        s_low = C / q;
    }
    s_low = min_of(1.0, max_of(0.0, s_low));
    s_high = min_of(1.0, max_of(0.0, s_high));
    if (part.a_inside) {
        part.empty = false;
        part.entry = a;
        part.exit = a + s_high * d;
    } else if (part.b_inside) {
        part.empty = false;
        part.entry = a + s_low * d;
        part.exit = b;
    } else if (discriminant > 0.0 && s_low < s_high) {
        part.empty = false;
        part.entry = a + s_low * d;
        part.exit = a + s_high * d;
    }
    return part;
}

bool segment_meets_ball(Vec3 a, Vec3 b, Vec3 p, double radius) {
    const Vec3 d = b - a;
    const double length2 = dot(d, d);
    const double s = length2 > 0.0 ? min_of(1.0, max_of(0.0, dot(p - a, d) / length2)) : 0.0;
    const Vec3 closest = a + s * d - p;
    return dot(closest, closest) <= radius * radius;
}

void append_face_sphere_arcs(const FaceInFrame& face, double radius, SphereBoundary& out) {
    const Vec3* V = face.corner;
    if (V[0].z <= 0.0 && V[1].z <= 0.0 && V[2].z <= 0.0) return;  // below the horizon
    const double radius2 = radius * radius;
    bool inside[3];
    for (int k = 0; k < 3; ++k) inside[k] = dot(V[k], V[k]) <= radius2;
    if (inside[0] && inside[1] && inside[2]) return;  // wholly within reach: its edges say it all
    const double h = face.plane_value;
    // The face counts from the side p sees (zero counts as front, as face_sign() does). Walking the
    // circle counter-clockwise about the face normal, the part of the face within reach lies to the
    // walker's left, which is the positive side on the sphere of directions only when p is behind.
    const int facing = h >= 0.0 ? 1 : -1;
    const int change = -facing;
    const Vec3 n = face.normal;
    Circle circle;
    circle.centre = (-h) * n;
    circle.rho = std::sqrt(max_of(0.0, radius2 - h * h));
    const Vec3 helper = std::fabs(n.x) < 0.5 ? Vec3{1, 0, 0} : (std::fabs(n.y) < 0.5 ? Vec3{0, 1, 0} : Vec3{0, 0, 1});
    circle.e1 = normalize(cross(n, helper));
    circle.e2 = cross(n, circle.e1);
    circle.axis1 = circle.rho * circle.e1;
    circle.axis2 = circle.rho * circle.e2;
    // Note: whether the face reaches into the ball is decided by its edges' clips alone, which its
    // neighbours share, never by its own plane (neighbours' planes differ in the last bits): an
    // edge part inside always gets the arcs that close the face's boundary, chords if the circle is
    // a speck (or, by rounding, does not exist).
    const bool speck = !(circle.rho >= kSpeckCircle * radius);

    // The edges' parts within reach, in winding order (entry, exit), each computed in the edge's
    // canonical order so that they are bit-identical to the contour edges' clipped ends.
    SegmentInBall part[3];
    for (int k = 0; k < 3; ++k) {
        const int k1 = (k + 1) % 3;
        if (face.vertex[k] < face.vertex[k1]) {
            part[k] = segment_in_ball(V[k], V[k1], radius2);
        } else {
            const SegmentInBall reverse = segment_in_ball(V[k1], V[k], radius2);
            part[k] = reverse;
            part[k].a_inside = reverse.b_inside;
            part[k].b_inside = reverse.a_inside;
            part[k].entry = reverse.exit;
            part[k].exit = reverse.entry;
        }
    }
    // Which side of edge k's line (in the face's plane) a point is on: > 0 inside.
    auto inner_side = [&](int k, Vec3 x) { return dot(n, cross(V[(k + 1) % 3] - V[k], x - V[k])); };
    auto inside_triangle = [&](Vec3 x) { return inner_side(0, x) > 0.0 && inner_side(1, x) > 0.0 && inner_side(2, x) > 0.0; };
    // Whether the point of the circle opposite a short chord lies inside the triangle: then the arc
    // from the chord's one end round to the other is all but the chord's sliver. (Not a side test
    // on the centre: an edge that only touches the circle at a vertex may have any centre beside it.)
    auto opposite_inside = [&](Vec3 from, Vec3 to) {
        const Vec3 away = circle.centre - 0.5 * (from + to);
        const double length_away = length(away);
        return length_away > 0.0 && inside_triangle(circle.centre + (circle.rho / length_away) * away);
    };

    if (part[0].empty && part[1].empty && part[2].empty) {
        // No edge reaches into the ball: the whole circle lies inside the triangle or outside it.
        if (speck) return;
        if (!inside_triangle(circle.centre)) return;
        // Start where the circle crosses an octant plane if it does, so that the shared start and
        // end point carries an exact zero there.
        double theta_start = 0.0;
        int zeroed = -1;
        for (int k = 0; k < 3 && zeroed < 0; ++k) {
            double roots[2];
            if (sign_changes(circle.axis1[k], circle.axis2[k], circle.centre[k], roots)) {
                theta_start = roots[0];
                zeroed = k;
            }
        }
        Vec3 point = circle.at(theta_start);
        if (zeroed >= 0) point[zeroed] = 0.0;
        emit_arc(circle, theta_start, kTwoPi, &point, &point, change, out);
        return;
    }
    // Arcs run from where an edge leaves the ball to where the next edge with a part inside enters it.
    const double trust = kAngleTrust * radius / circle.rho;
    for (int k = 0; k < 3; ++k) {
        if (part[k].empty || inside[(k + 1) % 3]) continue;
        int j = k;
        for (int step = 1; step <= 3; ++step) {
            j = (k + step) % 3;
            if (!part[j].empty) break;
        }
        if (inside[j]) continue;  // cannot happen for a convex region; keep going rather than guess
        const Vec3 from = part[k].exit, to = part[j].entry;
        if (speck) {
            emit_chord(from, to, change, out);
            continue;
        }
        const double theta_from = circle.angle_of(from);
        const double delta = std::remainder(circle.angle_of(to) - theta_from, kTwoPi);
        if (std::fabs(delta) > trust) {
            emit_arc(circle, theta_from, delta > 0.0 ? delta : delta + kTwoPi, &from, &to, change, out);
        } else if (j == k && opposite_inside(from, to)) {
            // One edge cuts a sliver off a circle that the triangle holds: all but a sliver.
            emit_arc(circle, theta_from, kTwoPi - std::fabs(delta), &from, &to, change, out);
        } else {
            // The arc around a corner, a sliver of the disc, or a touch: its chord. (With two edges
            // reaching in, a near-zero arc between them is always the short way round.)
            emit_chord(from, to, change, out);
        }
    }
}

void find_sphere_boundary(const Mesh& mesh, const RayBvh& ray_bvh, Vec3 p, const Frame& frame, double radius,
                          std::vector<uint32_t>& faces, SphereBoundary& out) {
    out.arcs.clear();
    out.chords.clear();
    out.faces = 0;
    faces.clear();
    ray_bvh.faces_crossing_sphere(p, radius, frame.row2, faces);
    for (uint32_t f : faces) {
        FaceInFrame face;
        for (int k = 0; k < 3; ++k) {
            face.vertex[k] = mesh.faces[f][k];
            // The same expression as the integrator's for contour edges' end points.
            face.corner[k] = frame.to_local(mesh.positions[face.vertex[k]] - p);
        }
        const Vec4& plane = mesh.planes[f];
        face.normal = frame.to_local({plane.x, plane.y, plane.z});
        face.plane_value = plane_value(plane, p);
        const size_t before = out.arcs.size() + out.chords.size();
        append_face_sphere_arcs(face, radius, out);
        if (out.arcs.size() + out.chords.size() > before) ++out.faces;
    }
}

double sphere_arc_v_at(const SphereArcPiece& piece, double u) {
    // On the isoline u inside the piece's octant, x - u (sx x + sy y + z) = 0: m . x(theta) = 0.
    const Vec3 m = {1.0 - u * piece.sx, -u * piece.sy, -u};
    const double A = dot(m, piece.axis1), B = dot(m, piece.axis2), K = dot(m, piece.centre);
    const double r = std::hypot(A, B);
    double theta = 0.5 * (piece.theta0 + piece.theta1);
    if (r > 0.0) {
        const double phi = std::atan2(B, A), delta = std::acos(min_of(1.0, max_of(-1.0, -K / r)));
        // The piece is u-monotone, so one of the two roots is on it: take the one nearest to it.
        const double middle = theta;
        double best = INFINITY;
        for (double root : {phi - delta, phi + delta}) {
            const double candidate = root + kTwoPi * std::nearbyint((middle - root) / kTwoPi);
            const double miss = max_of(0.0, max_of(piece.theta0 - candidate, candidate - piece.theta1));
            if (miss < best) {
                best = miss;
                theta = min_of(piece.theta1, max_of(piece.theta0, candidate));
            }
        }
    }
    const Vec3 x = piece.centre + std::cos(theta) * piece.axis1 + std::sin(theta) * piece.axis2;
    const double v = x.y / (std::fabs(x.x) + std::fabs(x.y) + std::fabs(x.z));
    const double w = 1.0 - std::fabs(u);
    // Keep the crossing on its piece's side of v = 0: a rounding error across would move it to the
    // other end of the isoline's loop.
    if (piece.sy > 0) return min_of(w, max_of(std::numeric_limits<double>::denorm_min(), v));
    return max_of(-w, min_of(0.0, v));
}

}  // namespace sb
