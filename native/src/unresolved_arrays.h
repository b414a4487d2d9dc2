#pragma once
/// \file unresolved_arrays.h
/// Single-precision copies of a box's unresolved candidate edges (see ContourCandidates in
/// dual_bvh.h), structure of arrays, for the tests that run over thousands of them at once.
///
/// A dense mesh leaves tens of thousands of edges unresolved for a cluster's box (their face
/// planes pass through it): every halving of the box tests them all again (resolve_over_box), and
/// every point of the box tests them for being its contour edges (changes_at_point). Both run
/// many edges at a time in single precision, with error bounds wide enough that they never decide
/// what double precision would decide otherwise: where rounding could decide, an edge stays
/// unresolved, or its change at the point is left to the exact test, so results do not change
/// (unresolved_arrays_test.cpp places planes where rounding decides to check it).

#include <cstdint>
#include <vector>

#include "vec.h"

namespace sb {

/// Unresolved edges in single precision, in the order of their records: face planes with the
/// offset taken about `origin` (plane . (x - origin, 1)), rounded to nearest, end points minus
/// origin, and the faces' orientations (sigma2 = 0: a boundary edge, which has no plane2).
struct UnresolvedArrays {
    Vec3 origin;
    std::vector<float> plane1[4], plane2[4], a[3], b[3];
    std::vector<float> sigma1, sigma2;  // +1 or -1 (sigma2 0: no plane2)
    float largest_offset = 0;           ///< at least every |plane offset| above (of plane1 and plane2)
    float largest_end_norm = 0;         ///< at least every |a|_1 and |b|_1 above

    size_t size() const { return sigma1.size(); }
    /// Empties the arrays and sets the origin of what is appended next.
    void reset(Vec3 new_origin);
    /// Makes room for `count` edges (their values unset).
    void resize(size_t count);
    /// Sets edge `index` (normalised coordinates, as its record has it).
    void set(size_t index, const Vec4& face_plane1, const Vec4& face_plane2, int face_sigma1, int face_sigma2,
             Vec3 end_a, Vec3 end_b);
    /// Replaces the arrays by the edges `picked` of `other`, in that order, with its origin.
    void assign_picked(const UnresolvedArrays& other, const std::vector<uint32_t>& picked);
};

/// A box of points as resolve_over_box() tests it: centre and half extent (normalised
/// coordinates), and with `cull_below` the cone of their normals (see PointBox in dual_bvh.h).
struct ArraysBox {
    Vec3 centre, half_extent;
    bool cull_below = false;
    Vec3 mean_normal;
    double normal_spread = 0;
    double below_reach = 0;  ///< the box's own part of the below-every-plane bound (dual_bvh.cpp)
};

/// Code of an edge that the box leaves unresolved (see resolve_over_box).
constexpr int kStillUnresolved = 8;

/// For each edge: kStillUnresolved where a face plane may pass through the box, or rounding could
/// decide; else its depth change at every point of the box (0: no contour edge of any of them, or,
/// with cull_below, wholly below every point's tangent plane). Conservative against the exact
/// tests of dual_bvh.cpp (side_over_box, below_every_plane): what it resolves they resolve alike.
void resolve_over_box(const UnresolvedArrays& edges, const ArraysBox& box, std::vector<float>& codes);

/// Code of a depth change that single precision cannot tell (see changes_at_point).
constexpr int8_t kUnsureChange = 16;

/// Depth change at p (normalised coordinates) of `count` edges given by single-precision planes and
/// orientations as UnresolvedArrays holds them (offsets about `origin`, each at most
/// `largest_offset` in magnitude): -(sigma1 side1 + sigma2 side2), side +1 where plane_value >= 0,
/// as depth_change() of mesh.h gives it; kUnsureChange where a plane passes too close to p for
/// single precision to tell its side (the caller tests those exactly). Returns how many are unsure.
size_t changes_at_point(size_t count, const float* const plane1[4], const float* const plane2[4],
                        const float* sigma1, const float* sigma2, Vec3 origin, float largest_offset, Vec3 p,
                        int8_t* changes);

}  // namespace sb
