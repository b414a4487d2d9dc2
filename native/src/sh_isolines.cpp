#include "sh_isolines.h"

#include <algorithm>
#include <cmath>

#include "sh_environment.h"

namespace sb {
namespace {

constexpr double kSqrt2 = 1.41421356237309504880;

inline int octant_of(int sy, int sz) { return (sy < 0 ? 1 : 0) + (sz < 0 ? 2 : 0); }

using Line = ShIsolineTable::Line;

// The meridian of the isoline at u (its full solid angle aside).
Line meridian_at(double u) {
    Line m{};
    m.u = u;
    m.w = 1.0 - std::fabs(u);
    m.half_m = std::sqrt(u * u + 0.5 * m.w * m.w);
    m.cos_beta = u / m.half_m;
    m.sin_beta = m.w / (kSqrt2 * m.half_m);
    m.scale = 1.0 / (kSqrt2 * m.half_m * m.half_m);
    return m;
}

void latitude_on(const Line& m, int sy, int sz, double t, double& z, double& c) {
    const double r = std::sqrt((2.0 * t - 2.0 * m.w) * t + m.u * m.u + m.w * m.w);
    z = (sy * sz) * (m.w - 2.0 * t) / (kSqrt2 * r);
    c = m.half_m / r;
}

// Adds weight x the integral over the whole +z-diamond isoline at u to both octants' sums.
void add_whole_line(const Line& m, double weight, std::array<MeridianSums, 2>& sums) {
    for (int k = 0; k < 2; ++k) {
        const int sy = k == 0 ? 1 : -1;
        double z0, c0, z1, c1;
        latitude_on(m, sy, 1, 0.0, z0, c0);
        latitude_on(m, sy, 1, m.w, z1, c1);
        const double w = -double(sy) * weight * m.scale;
        sums[size_t(k)].begin_line(m.cos_beta, m.sin_beta);
        sums[size_t(k)].add(&w, z0, c0, z1, c1);
        sums[size_t(k)].end_line();
    }
}

}  // namespace

ShIsolineTable::ShIsolineTable(const IsolineTable& isolines, int bands, const Frame& world_frame)
    : isolines_(isolines), bands_(bands), count_(sh_count(2, bands)), integrals_(2, bands) {
    for (int octant = 0; octant < 4; ++octant) {
        const double sy = (octant & 1) ? -1.0 : 1.0, sz = (octant & 2) ? -1.0 : 1.0;
        const Frame meridian_rows = {{1, 0, 0}, {0, sy / kSqrt2, sz / kSqrt2}, {0, -sz / kSqrt2, sy / kSqrt2}};
        octant_to_frame_[size_t(octant)].set(transpose(meridian_rows), bands);
    }
    world_frame_to_world_.set(transpose(world_frame), bands);
    const int K = isolines.K;
    lines_.resize(size_t(K));
    open_strip_.assign(size_t(K) * count_, 0.0);
    residual_.assign(size_t(K) * count_, 0.0);
    std::array<MeridianSums, 2> strip, line;
    for (int i = 0; i < K; ++i) {
        const Line m = meridian_at(isolines.u[size_t(i)]);
        const Isoline& iso = isolines.lines[size_t(i)];
        lines_[size_t(i)] = m;
        lines_[size_t(i)].full_solid_angle = 2.0 * (line_primitives(iso, iso.w).P - line_primitives(iso, 0.0).P);
        // The strip: Gauss-Legendre in u on sub-intervals of width <= 1/32, split at the kink u = 0.
        for (auto& s : strip) s.reset(integrals_, 1);
        for (auto& s : line) s.reset(integrals_, 1);
        const double a = -1.0 + i * isolines.du, b = -1.0 + (i + 1) * isolines.du;
        const double ends[3] = {a, a < 0.0 && b > 0.0 ? 0.0 : b, b};
        for (int part = 0; part < 2; ++part) {
            const double lo = ends[part], hi = ends[part + 1];
            if (!(hi > lo)) continue;
            const int pieces = std::max(1, int(std::ceil((hi - lo) * 32.0)));
            const double width = (hi - lo) / pieces;
            for (int piece = 0; piece < pieces; ++piece) {
                const double half = 0.5 * width, mid = lo + piece * width + half;
                for (int k = 0; k < 8; ++k)
                    add_whole_line(meridian_at(mid + half * kStripGaussNodes[k]), half * kStripGaussWeights[k], strip);
            }
        }
        add_whole_line(m, 1.0, line);
        double* exact = open_strip_.data() + size_t(i) * count_;
        std::vector<double> centre(size_t(count_), 0.0);
        for (int k = 0; k < 2; ++k) {
            const ShRotation& rotation = octant_to_frame_[size_t(k)];  // octants (+1, +1) and (-1, +1)
            rotation.apply_add(strip[size_t(k)].coefficients().data(), exact, 2);
            rotation.apply_add(line[size_t(k)].coefficients().data(), centre.data(), 2);
        }
        const double w_sa = isolines.upper_weights[size_t(i)].solid_angle;
        for (int c = 0; c < count_; ++c) residual_[size_t(i) * count_ + c] = exact[c] - w_sa * centre[size_t(c)];
    }
}

ShIsolineTable::Line ShIsolineTable::meridian(double u) { return meridian_at(u); }

void ShIsolineTable::latitude(int i, int sy, int sz, double t, double& z, double& c) const {
    latitude_on(lines_[size_t(i)], sy, sz, t, z, c);
}

void ShIsolineSums::begin_point(const ShIsolineTable& table, const ShEnvironmentTable* environment, bool tangent,
                                bool geometry) {
    table_ = &table;
    environment_ = environment;
    tangent_ = tangent;
    geometry_wanted_ = geometry;
    for (auto& s : geometry_) s.reset(table.integrals(), 1);
    if (environment)
        for (auto& s : radiance_) s.reset(table.integrals(), 3);
    octant_line_.fill(-1);
    line_ = -1;
    visible_solid_angle_ = 0.0;
    frame_geometry_.assign(size_t(table.count()), 0.0);
    frame_radiance_.assign(size_t(3 * table.count()), 0.0);
    terms0_.resize(size_t(3 * LatitudeTerms::kSize));
    terms1_.resize(size_t(3 * LatitudeTerms::kSize));
}

void ShIsolineSums::finish_line() {
    if (line_ >= 0 && tangent_ && geometry_wanted_) {
        // The strip rule's correction, by the isoline's visible share of its solid angle.
        const double share = visible_solid_angle_ / table_->line(line_).full_solid_angle;
        const double* residual = table_->strip_residual(line_);
        for (int c = 0; c < table_->count(); ++c) frame_geometry_[size_t(c)] += share * residual[c];
    }
    line_ = -1;
    visible_solid_angle_ = 0.0;
}

void ShIsolineSums::add_segment(int line, int sy, int sz, double t0, double t1, double weight, double solid_angle) {
    if (line != line_) {
        finish_line();
        line_ = line;
    }
    visible_solid_angle_ += solid_angle;
    const int octant = octant_of(sy, sz);
    const ShIsolineTable::Line& l = table_->line(line);
    if (octant_line_[size_t(octant)] != line) {
        octant_line_[size_t(octant)] = line;
        if (geometry_wanted_) geometry_[size_t(octant)].begin_line(l.cos_beta, l.sin_beta);
        if (environment_) radiance_[size_t(octant)].begin_line(l.cos_beta, l.sin_beta);
    }
    // The latitude terms at the ends, where something reads them: the visibility bands always, the
    // environment's cumulative sums only inside an octant (they start at zero and end at a table entry).
    const LatitudeIntegrals& integrals = table_->integrals();
    const double w_line = l.w;
    const bool need0 = geometry_wanted_ || t0 > 0.0, need1 = geometry_wanted_ || t1 < w_line;
    double z, c;
    if (need0) {
        table_->latitude(line, sy, sz, t0, z, c);
        at0_.set(z, c, integrals.degree(), integrals.needs_angle());
    }
    if (need1) {
        table_->latitude(line, sy, sz, t1, z, c);
        at1_.set(z, c, integrals.degree(), integrals.needs_angle());
    }
    const double w = -double(sy * sz) * weight * l.scale;
    if (geometry_wanted_) geometry_[size_t(octant)].add_difference(&w, at0_, at1_);
    if (environment_) {
        const int terms = 2 * integrals.degree() + 1;
        if (t0 > 0.0) environment_->cumulative(line, octant, t0, at0_, terms0_.data());
        environment_->cumulative(line, octant, t1, at1_, terms1_.data());
        for (int channel = 0; channel < 3; ++channel)
            for (int k = 0; k < terms; ++k) {
                const size_t i = size_t(channel) * LatitudeTerms::kSize + size_t(k);
                terms1_[i] = w * (terms1_[i] - (t0 > 0.0 ? terms0_[i] : 0.0));
            }
        radiance_[size_t(octant)].add_terms(terms1_.data());
    }
}

void ShIsolineSums::add_open_strip(int line) {
    finish_line();
    if (!geometry_wanted_) return;
    const double* exact = table_->open_strip(line);
    for (int c = 0; c < table_->count(); ++c) frame_geometry_[size_t(c)] += exact[c];
}

void ShIsolineSums::begin_node(double u) {
    finish_line();
    node_ = meridian_at(u);
    node_open_.fill(false);
}

void ShIsolineSums::add_node_segment(int sy, double t0, double t1, double weight) {
    if (!geometry_wanted_) return;
    const int octant = octant_of(sy, 1);
    MeridianSums& sums = geometry_[size_t(octant)];
    if (!node_open_[size_t(octant)]) {
        node_open_[size_t(octant)] = true;
        octant_line_[size_t(octant)] = -1;  // a table line added later begins its own meridian
        sums.begin_line(node_.cos_beta, node_.sin_beta);
    }
    double z0, c0, z1, c1;
    latitude_on(node_, sy, 1, t0, z0, c0);
    latitude_on(node_, sy, 1, t1, z1, c1);
    const double w = -double(sy) * weight * node_.scale;
    sums.add(&w, z0, c0, z1, c1);
}

void ShIsolineSums::finish(const Frame& frame, double* geometry, double* radiance) {
    finish_line();
    const int count = table_->count();
    for (int octant = 0; octant < 4; ++octant) {
        MeridianSums& g = geometry_[size_t(octant)];
        g.end_line();
        if (geometry_wanted_ && !g.empty())
            table_->octant_to_frame(octant).apply_add(g.coefficients().data(), frame_geometry_.data(), 2);
        if (!environment_) continue;
        MeridianSums& r = radiance_[size_t(octant)];
        r.end_line();
        if (r.empty()) continue;
        for (int channel = 0; channel < 3; ++channel)
            table_->octant_to_frame(octant).apply_add(r.coefficients().data() + size_t(channel) * count,
                                                      frame_radiance_.data() + size_t(channel) * count, 2);
    }
    const ShRotation* rotation = &table_->world_frame_to_world();
    if (tangent_) {
        to_world_.set(transpose(frame), table_->bands());
        rotation = &to_world_;
    }
    if (geometry && geometry_wanted_) {
        std::fill_n(geometry, count, 0.0);
        rotation->apply_add(frame_geometry_.data(), geometry, 2);
    }
    if (radiance) {
        std::fill_n(radiance, 3 * count, 0.0);
        if (environment_)
            for (int channel = 0; channel < 3; ++channel)
                rotation->apply_add(frame_radiance_.data() + size_t(channel) * count, radiance + size_t(channel) * count, 2);
    }
}

}  // namespace sb
