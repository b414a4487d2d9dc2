#pragma once
/// \file distance_bound.h
/// Visibility within a maximum occluder distance R (Cycles' AO distance; not in the paper).
///
/// A direction is occluded within R when its ray from p meets a face at a distance <= R. The
/// boundary of that region on the sphere of directions is made of two kinds of curves, and the
/// depth complexity counted within R (W_R) changes only across them:
/// - the contour edges' parts inside the ball |x - p| <= R (clip_segment_to_ball), with the edges'
///   own depth changes;
/// - the arcs where faces cross the sphere |x - p| = R: a face's plane meets that sphere in a
///   circle, which seen from p is a small circle on the unit sphere, and the part of it inside the
///   triangle is where the face enters or leaves the ball. W_R changes by one across it.
/// Seen face by face, triangle n ball is convex: its boundary runs along the clipped edges and
/// along circle arcs from where one edge leaves the ball to where the next one enters it.
///
/// Everything here is in the tangent frame of the integrator: coordinates relative to the shade
/// point, z along the normal, only the visible hemisphere z >= 0 is kept. Arcs are cut into pieces
/// that lie in one octant and along which the octahedral u is monotone, so that each piece meets an
/// isoline at most once and the integrator's half-open rule on u (isolines with umin <= u_i < umax)
/// works on them as on straight pieces.
///
/// Note: an arc ends exactly where the adjacent contour piece ends. Both come from
/// segment_in_ball() on the same edge, with its end points in canonical order and computed by the
/// same expression (frame.to_local(position - p)), so the shared end point is bit-identical and
/// the octahedral (u, v) of both pieces' ends agree; callers must keep it so.

#include <cmath>
#include <cstdint>
#include <vector>

#include "isolines.h"
#include "mesh.h"
#include "octahedral.h"
#include "ray_bvh.h"

namespace sb {

/// The part of a segment inside a ball about the origin: entry and exit in the segment's direction.
/// An end point inside the ball (|x|^2 <= radius^2) is kept bit for bit; `empty` when the segment
/// misses the ball or only touches it.
struct SegmentInBall {
    bool empty = true;
    bool a_inside = false, b_inside = false;
    Vec3 entry, exit;
};

/// Where the segment from a to b lies in the ball |x|^2 <= radius2 (origin-centred). Depends only
/// on (a, b) in this order.
SegmentInBall segment_in_ball(Vec3 a, Vec3 b, double radius2);

/// Clips the segment from a to b to the ball |x|^2 <= radius2 in place (keeping its direction);
/// false when nothing of it is inside.
inline bool clip_segment_to_ball(Vec3& a, Vec3& b, double radius2) {
    const SegmentInBall part = segment_in_ball(a, b, radius2);
    if (part.empty) return false;
    a = part.entry;
    b = part.exit;
    return true;
}

/// Whether the segment from a to b comes within `radius` of the point p (closest-point test).
bool segment_meets_ball(Vec3 a, Vec3 b, Vec3 p, double radius);

/// A piece of a face's circle on the sphere |x| = R, inside one octant of the upper hemisphere,
/// along which octahedral u is monotone. Points: x(theta) = centre + cos(theta) axis1 +
/// sin(theta) axis2 for theta0 <= theta <= theta1, oriented by increasing theta. depth_change is the
/// change of W_R when a direction crosses the piece from its right to its left (as OctantPiece and
/// mesh.h's depth_change count it).
struct SphereArcPiece {
    Vec3 centre, axis1, axis2;
    double theta0 = 0, theta1 = 0;
    double u0 = 0, v0 = 0, u1 = 0, v1 = 0;  ///< octahedral coordinates of the end points
    int sx = 1, sy = 1;                     ///< signs of x and y in the piece's octant
    int depth_change = 0;
};

/// One triangle as the sphere-boundary code sees it.
struct FaceInFrame {
    Vec3 corner[3];       ///< frame coordinates relative to p (frame.to_local(position - p))
    uint32_t vertex[3];   ///< welded vertex indices (to clip each edge in canonical order)
    Vec3 normal;          ///< unit normal of the face's winding, frame coordinates
    double plane_value;   ///< plane_value(face plane, p): signed distance of p from the plane
};

/// What the faces that cross the sphere add to one shade point's boundary: the arc pieces, and
/// straight pieces standing in for arcs too short (or circles too small) to be told from chords.
struct SphereBoundary {
    std::vector<SphereArcPiece> arcs;
    std::vector<std::pair<OctantPiece, int>> chords;  ///< upper-diamond pieces with their depth change
    int faces = 0;                                    ///< faces whose circle added anything
};

/// Appends the boundary that one face adds on the sphere |x| = radius (upper hemisphere only).
void append_face_sphere_arcs(const FaceInFrame& face, double radius, SphereBoundary& out);

/// Clears `out` and fills it with the sphere boundary of every face that crosses the sphere of
/// `radius` about p (normalised coordinates) above the tangent plane of `frame` (row2 = normal).
/// `faces` is scratch space.
void find_sphere_boundary(const Mesh& mesh, const RayBvh& ray_bvh, Vec3 p, const Frame& frame, double radius,
                          std::vector<uint32_t>& faces, SphereBoundary& out);

/// The octahedral v where the piece meets the isoline at u (umin <= u <= umax of the piece),
/// kept on the piece's side of v = 0 and within the diamond.
double sphere_arc_v_at(const SphereArcPiece& piece, double u);

/// Buckets one arc piece like Integrator::bucket_piece does a straight one: for every isoline i
/// with umin <= u_i < umax, on_isoline(i, v, change) with the change of W moving towards +v; and,
/// when the piece leaves the line v = 0 into v > 0, on_line(u, side, change) with the change of W
/// moving along v = 0 towards +u and side -1 when it leaves towards smaller u (or straight up).
template <class OnIsoline, class OnLine>
void bucket_sphere_arc(const SphereArcPiece& piece, const IsolineTable& isolines, OnIsoline&& on_isoline,
                       OnLine&& on_line) {
    const double du = piece.u1 - piece.u0;
    if (du != 0.0) {
        const double umin = min_of(piece.u0, piece.u1), umax = max_of(piece.u0, piece.u1);
        const int i_begin = isolines.lower_bound(umin), i_end = isolines.lower_bound(umax);
        const int change = du > 0 ? piece.depth_change : -piece.depth_change;
        for (int i = i_begin; i < i_end; ++i) {
            // At an end point its own v, exactly (as for straight pieces, see bucket_piece).
            const double u = isolines.u[i];
            const double v = u == piece.u0 ? piece.v0 : u == piece.u1 ? piece.v1 : sphere_arc_v_at(piece, u);
            on_isoline(i, v, change);
        }
    }
    const AnchorLineCrossing line = anchor_line_crossing(piece.u0, piece.v0, piece.u1, piece.v1);
    if (line.crosses) on_line(line.u, line.side, line.rising ? -piece.depth_change : piece.depth_change);
}

}  // namespace sb
