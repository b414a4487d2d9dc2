#include "exact_strips.h"

#include <algorithm>
#include <cmath>

namespace sb {

void ExactStrips::begin_point(const IsolineTable& isolines, const std::vector<std::pair<OctantPiece, int>>& pieces) {
    isolines_ = &isolines;
    const int K = isolines.K;
    const double du = isolines.du;
    segments_.clear();
    for (const auto& [piece, change] : pieces) {
        // A piece along an isoline (u0 == u1) crosses none, at any u.
        if (piece.diamond <= 0 || piece.u0 == piece.u1) continue;
        Segment s;
        s.u0 = piece.u0;
        s.v0 = piece.v0;
        s.u1 = piece.u1;
        s.v1 = piece.v1;
        s.umin = std::min(piece.u0, piece.u1);
        s.umax = std::max(piece.u0, piece.u1);
        s.slope = (piece.v1 - piece.v0) / (piece.u1 - piece.u0);
        s.change = piece.u1 > piece.u0 ? change : -change;  // as the isolines' buckets count it
        segments_.push_back(s);
    }
    // Counting sort of (strip, segment) pairs by strip.
    strip_begin_.assign(size_t(K) + 1, 0);
    auto strips_of = [&](const Segment& s, int& first, int& last) {
        first = std::clamp(int(std::floor((s.umin + 1.0) / du)), 0, K - 1);
        last = std::clamp(int(std::floor((s.umax + 1.0) / du)), 0, K - 1);
    };
    auto enters = [&](const Segment& s, int i) { return s.umin < -1.0 + (i + 1) * du && s.umax > -1.0 + i * du; };
    for (const Segment& s : segments_) {
        int first, last;
        strips_of(s, first, last);
        for (int i = first; i <= last; ++i)
            if (enters(s, i)) ++strip_begin_[size_t(i) + 1];
    }
    for (int i = 0; i < K; ++i) strip_begin_[size_t(i) + 1] += strip_begin_[size_t(i)];
    strip_segments_.resize(size_t(strip_begin_[size_t(K)]));
    fill_.assign(strip_begin_.begin(), strip_begin_.end() - 1);
    for (size_t k = 0; k < segments_.size(); ++k) {
        int first, last;
        strips_of(segments_[k], first, last);
        for (int i = first; i <= last; ++i)
            if (enters(segments_[k], i)) strip_segments_[size_t(fill_[size_t(i)]++)] = int32_t(k);
    }
}

void ExactStrips::integrate_strip(int strip, const std::function<int(double)>& depth_at,
                                  std::vector<NodeSegment>& out) {
    out.clear();
    const double du = isolines_->du;
    const double a = -1.0 + strip * du, b = -1.0 + (strip + 1) * du;
    const int32_t* first = strip_segments_.data() + strip_begin_[size_t(strip)];
    const int32_t* last = strip_segments_.data() + strip_begin_[size_t(strip) + 1];
    // Events: where F(u) may stop being analytic inside the strip.
    events_.assign({a, b});
    auto add_event = [&](double u) {
        if (u > a && u < b) events_.push_back(u);
    };
    add_event(0.0);  // the fold of |u|
    for (const int32_t* p = first; p != last; ++p) {
        const Segment& s = segments_[size_t(*p)];
        add_event(s.umin);
        add_event(s.umax);
        // Crossings with the later segments of the same octant (v of one sign).
        const bool upper = s.v0 + s.v1 > 0.0;
        for (const int32_t* q = p + 1; q != last; ++q) {
            const Segment& r = segments_[size_t(*q)];
            if ((r.v0 + r.v1 > 0.0) != upper) continue;
            const double lo = std::max({s.umin, r.umin, a}), hi = std::min({s.umax, r.umax, b});
            if (!(hi > lo)) continue;
            const double d_lo = (s.v0 + (lo - s.u0) * s.slope) - (r.v0 + (lo - r.u0) * r.slope);
            const double d_hi = (s.v0 + (hi - s.u0) * s.slope) - (r.v0 + (hi - r.u0) * r.slope);
            if ((d_lo < 0.0 && d_hi > 0.0) || (d_lo > 0.0 && d_hi < 0.0)) add_event(lo + (hi - lo) * (d_lo / (d_lo - d_hi)));
        }
    }
    std::sort(events_.begin(), events_.end());
    int node = 0;
    for (size_t e = 0; e + 1 < events_.size(); ++e) {
        const double from = events_[e], to = events_[e + 1];
        if (!(to > from)) continue;
        // Parts of width <= 1/32, as the open strips' integrals (isolines.h): at small K one 8-point
        // rule over a whole strip leaves ~1e-11 in the high bands.
        const int parts = std::max(1, int(std::ceil((to - from) * 32.0)));
        for (int part = 0; part < parts; ++part) {
            const double lo = from + (to - from) * part / parts;
            const double hi = part + 1 == parts ? to : from + (to - from) * (part + 1) / parts;
            const double half = 0.5 * (hi - lo), mid = lo + half;
            for (int k = 0; k < 8; ++k, ++node)
                sweep_node(mid + half * kStripGaussNodes[k], half * kStripGaussWeights[k], node, first, last, depth_at,
                           out);
        }
    }
}

void ExactStrips::sweep_node(double u, double weight, int node, const int32_t* first, const int32_t* last,
                             const std::function<int(double)>& depth_at, std::vector<NodeSegment>& out) {
    const double w = 1.0 - std::fabs(u);
    // The pieces' crossings with this isoline, on its loop parameter s as the buckets do:
    // v in (0, w] -> s = v, v in [-w, 0] -> s = 4w + v.
    crossings_.clear();
    for (const int32_t* p = first; p != last; ++p) {
        const Segment& s = segments_[size_t(*p)];
        if (!(u >= s.umin && u < s.umax)) continue;
        const double vmin = std::min(s.v0, s.v1), vmax = std::max(s.v0, s.v1);
        const double v = std::min(vmax, std::max(vmin, s.v0 + (u - s.u0) * s.slope));
        crossings_.push_back({v > 0.0 ? v : 4.0 * w + v, s.change});
    }
    std::sort(crossings_.begin(), crossings_.end(), [](const Crossing& x, const Crossing& y) { return x.s < y.s; });
    auto emit = [&](int sy, double t0, double t1) {
        t0 = std::max(t0, 0.0);
        t1 = std::min(t1, w);
        if (t1 > t0) out.push_back({u, weight, t0, t1, sy, node});
    };
    // Up from v = 0+ to the horizon at v = w, then down from v = 0 to v = -w (as the sweep).
    const int start = depth_at(u);
    int depth = start;
    double t = 0.0;
    size_t split = 0;
    for (; split < crossings_.size() && crossings_[split].s <= 2.0 * w; ++split) {
        if (depth == 0) emit(+1, t, crossings_[split].s);
        t = crossings_[split].s;
        depth += crossings_[split].change;
    }
    if (depth == 0) emit(+1, t, w);
    depth = start;
    t = 0.0;
    for (size_t j = crossings_.size(); j > split;) {
        --j;
        const double te = 4.0 * w - crossings_[j].s;
        if (depth == 0) emit(-1, t, te);
        t = te;
        depth -= crossings_[j].change;
    }
    if (depth == 0) emit(-1, t, w);
}

}  // namespace sb
