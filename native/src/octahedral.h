#pragma once
/// \file octahedral.h
/// The octahedral parameterisation of Section 3.3: a direction (x, y, z) maps to
/// (u, v) = (x, y) / (|x| + |y| + |z|), one diamond per sign of z. Within an octant great-circle
/// arcs map to straight segments, so an edge seen from the shade point is split where it crosses
/// the planes x = 0, y = 0 (and z = 0 when both diamonds are used) and each piece is projected.

#include <algorithm>
#include <cmath>

#include "vec.h"

namespace sb {

/// A projected piece of an edge inside one octant, oriented like the edge (from its a to its b end).
struct OctantPiece {
    double u0, v0, u1, v1;
    int diamond;  ///< +1 for z >= 0, -1 for z < 0
};

/// Octahedral coordinates of a direction (not necessarily unit).
inline void octahedral_uv(Vec3 d, double& u, double& v) {
    const double norm1 = std::fabs(d.x) + std::fabs(d.y) + std::fabs(d.z);
    u = d.x / norm1;
    v = d.y / norm1;
}

/// A conservative range of the octahedral u = x / (|x| + |y| + |z|) over the box [lo, hi] (frame
/// coordinates relative to the shade point); false when the box holds the origin (no bound).
// u grows with x and, for fixed x, moves towards 0 as |y| + |z| grows: the extremes sit at the
// box's x faces with the smallest or largest |y| + |z|.
inline bool octahedral_u_range(Vec3 lo, Vec3 hi, double& u_min, double& u_max) {
    auto abs_range = [](double a, double b, double& least, double& most) {
        least = (a <= 0.0 && b >= 0.0) ? 0.0 : std::fmin(std::fabs(a), std::fabs(b));
        most = std::fmax(std::fabs(a), std::fabs(b));
    };
    double y_least, y_most, z_least, z_most;
    abs_range(lo.y, hi.y, y_least, y_most);
    abs_range(lo.z, hi.z, z_least, z_most);
    const double side_least = y_least + z_least, side_most = y_most + z_most;
    const double top = hi.x > 0.0 ? hi.x + side_least : -hi.x + side_most;
    const double bottom = lo.x < 0.0 ? -lo.x + side_least : lo.x + side_most;
    if (!(top > 0.0 && bottom > 0.0)) return false;
    u_max = hi.x / top;
    u_min = lo.x / bottom;
    return true;
}

/// Clips the segment from a to b (frame coordinates relative to the shade point) to the upper
/// hemisphere z >= 0, keeping its orientation; false when no part of it lies above z = 0.
inline bool clip_to_upper_hemisphere(Vec3& a, Vec3& b) {
    if (a.z <= 0.0 && b.z <= 0.0) return false;
    if (a.z < 0.0) {
        a = a + (a.z / (a.z - b.z)) * (b - a);
        a.z = 0.0;
    } else if (b.z < 0.0) {
        b = b + (b.z / (b.z - a.z)) * (a - b);
        b.z = 0.0;
    }
    return true;
}

/// Where a projected piece from (u0, v0) to (u1, v1), inside one octant, meets the line v = 0 with
/// one end on it or below and the other above: its u there, the side of that point towards which
/// the piece's upper end lies (+1 larger u, -1 otherwise) and whether it runs upwards (v1 > v0).
struct AnchorLineCrossing {
    bool crosses = false;
    double u = 0.0;
    int side = 0;
    bool rising = false;
};

inline AnchorLineCrossing anchor_line_crossing(double u0, double v0, double u1, double v1) {
    AnchorLineCrossing crossing;
    if (!(min_of(v0, v1) <= 0.0 && 0.0 < max_of(v0, v1))) return crossing;
    crossing.crosses = true;
    crossing.rising = v1 > v0;
    const double u_low = crossing.rising ? u0 : u1, v_low = crossing.rising ? v0 : v1;
    const double u_high = crossing.rising ? u1 : u0, v_high = crossing.rising ? v1 : v0;
    // A piece lies in one octant, so it can meet v = 0 only at an end point; the interpolation is a
    // fallback for an end point left a rounding error across.
    crossing.u = v_low == 0.0 ? u_low : u_low + (0.0 - v_low) * (u_high - u_low) / (v_high - v_low);
    crossing.side = u_high > crossing.u ? 1 : -1;
    return crossing;
}

/// Whether the segment from a to b has end points strictly on both sides of x = 0 or y = 0 (or
/// z = 0 when both diamonds are used), i.e. whether split_into_octant_pieces would split it.
inline bool crosses_octant_plane(Vec3 a, Vec3 b, bool split_at_equator) {
    auto opposite = [](double s, double t) { return (s > 0 && t < 0) || (s < 0 && t > 0); };
    return opposite(a.x, b.x) || opposite(a.y, b.y) || (split_at_equator && opposite(a.z, b.z));
}

/// Splits the segment from a to b (points relative to the shade point, frame coordinates) at the
/// coordinate planes and writes the projected pieces; returns their number (at most 4). The split
/// points get their zero coordinate exactly, so neighbouring pieces share exact end points.
inline int split_into_octant_pieces(Vec3 a, Vec3 b, bool split_at_equator, OctantPiece pieces[4]) {
    double t[4];
    int axis_of[4];
    int splits = 0;
    t[splits] = 0.0;
    axis_of[splits++] = -1;
    for (int k = 0; k < (split_at_equator ? 3 : 2); ++k) {
        if ((a[k] > 0 && b[k] < 0) || (a[k] < 0 && b[k] > 0)) {
            t[splits] = a[k] / (a[k] - b[k]);
            axis_of[splits++] = k;
        }
    }
    // Sort the split parameters (at most three) together with their axes.
    for (int i = 1; i < splits; ++i)
        for (int j = i; j > 0 && t[j] < t[j - 1]; --j) {
            std::swap(t[j], t[j - 1]);
            std::swap(axis_of[j], axis_of[j - 1]);
        }
    Vec3 points[5];
    for (int i = 0; i < splits; ++i) {
        if (axis_of[i] < 0) {
            points[i] = a;
            continue;
        }
        points[i] = a + t[i] * (b - a);
        points[i][axis_of[i]] = 0.0;
    }
    points[splits] = b;

    int count = 0;
    for (int i = 0; i < splits; ++i) {
        const Vec3 p0 = points[i], p1 = points[i + 1];
        OctantPiece& piece = pieces[count];
        octahedral_uv(p0, piece.u0, piece.v0);
        octahedral_uv(p1, piece.u1, piece.v1);
        if (piece.u0 == piece.u1 && piece.v0 == piece.v1) continue;  // empty piece
        piece.diamond = (p0.z + p1.z) >= 0.0 ? 1 : -1;
        ++count;
    }
    return count;
}

}  // namespace sb
