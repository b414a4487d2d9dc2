#include "exact_strips.h"

#include <algorithm>
#include <cmath>

namespace sb {
namespace {

// Gauss-Legendre rules on [-1, 1].
struct GaussRule {
    int count;
    const double* nodes;
    const double* weights;
};
constexpr double kNodes4[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526};
constexpr double kWeights4[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538};
constexpr double kNodes2[2] = {-0.5773502691896258, 0.5773502691896258};
constexpr double kWeights2[2] = {1.0, 1.0};
constexpr GaussRule kGauss8 = {8, kStripGaussNodes, kStripGaussWeights};
constexpr GaussRule kGauss4 = {4, kNodes4, kWeights4};
constexpr GaussRule kGauss2 = {2, kNodes2, kWeights2};

}  // namespace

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
    // Each interval between candidate events by the visible stretches at its middle: which pieces
    // (or v = 0, or the horizon) bound them. Where that signature is the same on both sides of an
    // event, F is the same analytic function across it (the event only concerns hidden pieces), so
    // the intervals merge; where it is empty, F is zero.
    intervals_.clear();
    signatures_.clear();
    for (size_t e = 0; e + 1 < events_.size(); ++e) {
        const double lo = events_[e], hi = events_[e + 1];
        if (!(hi > lo)) continue;
        visible_stretches(0.5 * (lo + hi), first, last, depth_at, stretches_);
        const int32_t begin = int32_t(signatures_.size());
        for (const Stretch& stretch : stretches_) signatures_.insert(signatures_.end(), {stretch.sy, stretch.from, stretch.to});
        const int32_t end = int32_t(signatures_.size());
        if (!intervals_.empty()) {
            Interval& previous = intervals_.back();
            if (std::equal(signatures_.begin() + previous.begin, signatures_.begin() + previous.end,
                           signatures_.begin() + begin, signatures_.begin() + end)) {
                previous.hi = hi;
                signatures_.resize(size_t(begin));
                continue;
            }
        }
        intervals_.push_back({lo, hi, begin, end});
    }
    int node = 0;
    for (const Interval& interval : intervals_) {
        if (interval.begin == interval.end) continue;  // nothing visible: F = 0
        const double from = interval.lo, to = interval.hi;
        // How fast the stretches' ends move along the isolines: the steepest bounding piece.
        double steepest = 0.0;
        for (int32_t k = interval.begin; k < interval.end; k += 3)
            for (int32_t bound : {signatures_[size_t(k) + 1], signatures_[size_t(k) + 2]})
                if (bound >= 0) steepest = std::max(steepest, std::fabs(segments_[size_t(bound)].slope));
        // Parts of width <= 1/32, as the open strips' integrals (isolines.h). F continues analytically
        // past the part's ends; what bounds its derivatives is the integrand's scale in u over
        // (1 + the steepest end's slope), so a part's rule follows h (1 + slope): 8 points above
        // 1/128, 4 above 1/1024, 2 below. Measured: 2e-11 at worst over 8 bands (tests/
        // test_core_exact_strips.py), 1e-12 over 12 (test_core_sh's orthonormality); thresholds of
        // 1/16 and 1/256 left 2e-11 there, of 1/8 and 1/64 1e-8 over 8 bands.
        const int parts = std::max(1, int(std::ceil((to - from) * 32.0)));
        for (int part = 0; part < parts; ++part) {
            const double lo = from + (to - from) * part / parts;
            const double hi = part + 1 == parts ? to : from + (to - from) * (part + 1) / parts;
            const double half = 0.5 * (hi - lo), mid = lo + half;
            const double reach = (hi - lo) * (1.0 + steepest);
            const GaussRule& rule = reach > 1.0 / 128.0 ? kGauss8 : reach > 1.0 / 1024.0 ? kGauss4 : kGauss2;
            for (int k = 0; k < rule.count; ++k, ++node) {
                const double u = mid + half * rule.nodes[k], weight = half * rule.weights[k];
                visible_stretches(u, first, last, depth_at, stretches_);
                for (const Stretch& stretch : stretches_)
                    out.push_back({u, weight, stretch.t0, stretch.t1, stretch.sy, node});
            }
        }
    }
}

void ExactStrips::visible_stretches(double u, const int32_t* first, const int32_t* last,
                                    const std::function<int(double)>& depth_at, std::vector<Stretch>& out) {
    out.clear();
    const double w = 1.0 - std::fabs(u);
    // The pieces' crossings with this isoline, on its loop parameter s as the buckets do:
    // v in (0, w] -> s = v, v in [-w, 0] -> s = 4w + v.
    crossings_.clear();
    for (const int32_t* p = first; p != last; ++p) {
        const Segment& s = segments_[size_t(*p)];
        if (!(u >= s.umin && u < s.umax)) continue;
        const double vmin = std::min(s.v0, s.v1), vmax = std::max(s.v0, s.v1);
        const double v = std::min(vmax, std::max(vmin, s.v0 + (u - s.u0) * s.slope));
        crossings_.push_back({v > 0.0 ? v : 4.0 * w + v, s.change, *p});
    }
    std::sort(crossings_.begin(), crossings_.end(), [](const Crossing& x, const Crossing& y) { return x.s < y.s; });
    auto emit = [&](int sy, double t0, int32_t from, double t1, int32_t to) {
        if (!(t0 > 0.0)) t0 = 0.0, from = kLineStart;
        if (!(t1 < w)) t1 = w, to = kHorizon;
        if (t1 > t0) out.push_back({t0, t1, sy, from, to});
    };
    // Up from v = 0+ to the horizon at v = w, then down from v = 0 to v = -w (as the sweep).
    const int start = depth_at(u);
    int depth = start;
    double t = 0.0;
    int32_t at = kLineStart;
    size_t split = 0;
    for (; split < crossings_.size() && crossings_[split].s <= 2.0 * w; ++split) {
        const Crossing& c = crossings_[split];
        if (depth == 0) emit(+1, t, at, c.s, c.segment);
        t = c.s;
        at = c.segment;
        depth += c.change;
    }
    if (depth == 0) emit(+1, t, at, w, kHorizon);
    depth = start;
    t = 0.0;
    at = kLineStart;
    for (size_t j = crossings_.size(); j > split;) {
        const Crossing& c = crossings_[--j];
        const double te = 4.0 * w - c.s;
        if (depth == 0) emit(-1, t, at, te, c.segment);
        t = te;
        at = c.segment;
        depth -= c.change;
    }
    if (depth == 0) emit(-1, t, at, w, kHorizon);
}

}  // namespace sb
