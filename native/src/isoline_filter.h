#pragma once
/// \file isoline_filter.h
/// A fast, conservative test of which contour edges can add anything to a point's sweep.
///
/// Seen from a shade point, most contour edges of a dense mesh are short arcs that lie strictly
/// between two u-isolines, off the anchor's line v = 0 and inside one octant (or wholly below the
/// horizon): they put no crossing on any isoline and change no start depth, so the exact
/// projection would drop them after doing all its work. This filter finds them in single
/// precision, many edges at a time, with error bounds wide enough that it never drops an edge the
/// exact projection would keep; everything it cannot rule out goes to the exact projection, so
/// results are bit-identical with or without it.

#include <cstdint>
#include <vector>

#include "dual_bvh.h"
#include "isolines.h"
#include "vec.h"

namespace sb {

/// A cluster's candidate contour edges (see ContourCandidates), stored for the per-point work:
/// exact contour tests of the unresolved ones (double precision, as plane_value), and the filter
/// (end points in single precision relative to the cluster's centre), structure of arrays.
class IsolineFilter {
public:
    /// Takes the candidates (normalised coordinates), which must outlive every select() call, as
    /// must the arrays their unresolved edges are in (their own, or their parent's: see
    /// ensure_arrays), whose origin is the filter's centre.
    void assign(const ContourCandidates& candidates);

    /// The centre end points and points are taken relative to (the unresolved edges' arrays' origin).
    Vec3 centre() const { return centre_; }

    /// The candidates last assigned.
    const ContourCandidates& candidates() const { return *candidates_; }

    /// Leaves out of every later select() (until the next assign()) the candidates that select()
    /// would find quiet at every point seen in `frame` (with `tangent` and K as select() is given
    /// them) whose offset from the centre, in frame coordinates, lies in [offset_lo, offset_hi] and
    /// whose 1-norm |p - centre|_1 is at most offset_norm: the points of a cluster that share one
    /// frame (a flat patch, or any cluster in the world frame) then filter only what may matter to
    /// one of them. select() at another frame, or with every piece, still sees every candidate; what
    /// it keeps is the same with or without this.
    void leave_out_quiet(const Frame& frame, bool tangent, const IsolineTable& isolines, Vec3 offset_lo,
                         Vec3 offset_hi, double offset_norm);

    /// Appends to `out` the contour edges of p (normalised coordinates) among the candidates that
    /// may cross an isoline or the line v = 0, or need clipping or splitting at an octant plane,
    /// seen in `frame`; all of them with `every_piece`. `tangent`: the tangent frame, where edges
    /// wholly below the horizon are dropped too; otherwise the world frame, where every loop is
    /// tracked. Returns the number of contour edges of p among the candidates; without
    /// `count_contours`, that count may miss unresolved ones left out as quiet (which are then not
    /// tested at all: what is appended is the same).
    size_t select(Vec3 p, const Frame& frame, bool tangent, const IsolineTable& isolines, bool every_piece,
                  bool count_contours, std::vector<ContourEdge>& out);

private:
    const ContourCandidates* candidates_ = nullptr;
    Vec3 centre_;
    // End points relative to the centre, every a then every b: of the resolved edges, and of the
    // unresolved ones that are contour edges of the current point (the unresolved ones' own are
    // the candidates' arrays). The largest 1-norm among them bounds the rounding of the test.
    std::vector<float> x_, y_, z_, active_x_, active_y_, active_z_;
    std::vector<uint32_t> active_;       // the indices of those
    float end_point_reach_ = 0;
    // Face planes (single precision, offsets about the centre) and orientations of unresolved edges.
    struct Planes {
        std::vector<float> plane1[4], plane2[4];
        std::vector<float> sigma1, sigma2;
    };
    // The arrays the unresolved edges are in, and their positions there (null: the same as among
    // the candidates); the planes of all of them gathered from there when a select() needs them.
    const UnresolvedArrays* source_ = nullptr;
    const uint32_t* map_ = nullptr;
    Planes all_planes_;
    bool all_planes_ready_ = false;
    std::vector<float> box_ends_[6];  // leave_out_quiet()'s end points (a then b), where mapped
    std::vector<int8_t> changes_;  // per unresolved edge tested, at the current point
    // The planes of the unresolved edges `picked` (positions among the candidates; all: null) from
    // `arrays` (where they sit at map_).
    void gather_planes(const UnresolvedArrays& arrays, const uint32_t* picked, size_t count, Planes& to) const;
    std::vector<int8_t> active_changes_;  // per edge of active_
    std::vector<uint32_t> codes_;  // per end point, at the current point
    std::vector<uint8_t> flags_;
    std::vector<uint32_t> selected_;
    // What leave_out_quiet() kept: the resolved edges' end points (every a, then every b) and
    // indices, and per unresolved edge whether it was left out; for which frame, frame kind and K.
    bool left_out_ = false;
    Frame left_out_frame_;
    bool left_out_tangent_ = false;
    int left_out_k_ = 0;
    std::vector<float> kept_x_, kept_y_, kept_z_;
    std::vector<uint32_t> kept_resolved_;
    std::vector<uint8_t> quiet_unresolved_;
    std::vector<uint32_t> kept_unresolved_;  // the unresolved edges not left out, and their planes
    Planes kept_planes_;
};

}  // namespace sb
