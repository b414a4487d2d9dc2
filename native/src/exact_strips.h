#pragma once
/// \file exact_strips.h
/// The exact cross-strip rule of the tangent frame (issue 29, "a plane at a known angle").
///
/// The strip rule of isolines.h integrates a strip that a contour cuts as (exact strip) x (visible
/// share of its centre isoline): O(1/K^2). But on the octahedral map every contour piece is a
/// straight segment inside its octant, so the exact integral F(u) of the visible part of the isoline
/// at u is analytic in u between events: the ends of pieces, the crossings of two pieces, and the
/// fold u = 0. Splitting a cut strip at its events and integrating F with Gauss-Legendre on each
/// part is then exact to rounding (spectral), at a cost only on the strips a contour enters.

#include <cstdint>
#include <functional>
#include <utility>
#include <vector>

#include "isolines.h"
#include "octahedral.h"

namespace sb {

/// A visible stretch [t0, t1] (t = |v|) of the isoline at u in octant (sy, +1) of the +z diamond,
/// counted with the Gauss-Legendre weight of its node in u; `node` numbers the nodes of one strip.
struct NodeSegment {
    double u, weight, t0, t1;
    int32_t sy, node;
};

/// One point's exact strip rule (per-thread scratch; deterministic, no state beyond the point).
class ExactStrips {
public:
    /// Starts a point: buckets the +z diamond's contour pieces (with their depth changes; pieces of
    /// the lower diamond are ignored) by the strips of `isolines` that their u-range enters.
    void begin_point(const IsolineTable& isolines, const std::vector<std::pair<OctantPiece, int>>& pieces);

    /// Whether a contour piece enters strip i; if not, visibility is constant across the strip.
    bool cut(int strip) const { return strip_begin_[size_t(strip)] != strip_begin_[size_t(strip) + 1]; }

    /// The visible stretches of strip i's Gauss-Legendre nodes (its u-range split at every event),
    /// replacing `out`; `depth_at(u)` is the depth complexity W at (u, 0+).
    void integrate_strip(int strip, const std::function<int(double)>& depth_at, std::vector<NodeSegment>& out);

private:
    struct Segment {
        double u0, v0, u1, v1, umin, umax, slope;
        int32_t change;  // change of W when crossing it towards +v along an isoline
    };
    struct Crossing {
        double s;
        int32_t change, segment;
    };
    // A visible stretch of one isoline and what bounds it: a segment's index, or kLineStart (v = 0)
    // or kHorizon.
    struct Stretch {
        double t0, t1;
        int32_t sy, from, to;
    };
    static constexpr int32_t kLineStart = -1, kHorizon = -2;
    // A run of u between events where the same pieces bound the visible stretches (signatures_
    // [begin, end): sy, from, to per stretch).
    struct Interval {
        double lo, hi;
        int32_t begin, end;
    };
    // The visible stretches of the isoline at u among the segments [first, last).
    void visible_stretches(double u, const int32_t* first, const int32_t* last,
                           const std::function<int(double)>& depth_at, std::vector<Stretch>& out);
    const IsolineTable* isolines_ = nullptr;
    std::vector<Segment> segments_;
    std::vector<int32_t> strip_begin_, strip_segments_, fill_;
    std::vector<double> events_;
    std::vector<Crossing> crossings_;
    std::vector<Stretch> stretches_;
    std::vector<Interval> intervals_;
    std::vector<int32_t> signatures_;
};

}  // namespace sb
