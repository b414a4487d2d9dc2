#include "isolines.h"

#include <algorithm>

namespace sb {

Isoline isoline_at(double u) {
    Isoline line;
    line.u = u;
    line.w = 1.0 - std::fabs(u);
    line.c = u * u + line.w * line.w;
    line.delta = 8.0 * u * u + 4.0 * line.w * line.w;
    line.sqrt_delta = std::sqrt(line.delta);
    return line;
}

namespace {

// Integral over the whole isoline in the +z diamond (both octants, v in [-w, w]).
Moments upper_isoline_moments(double u) {
    const Isoline line = isoline_at(u);
    const LinePrimitives at0 = line_primitives(line, 0.0), atw = line_primitives(line, line.w);
    Moments m;
    const StripWeights unit = {1.0, 1.0, 1.0, 1.0};
    add_octant_moments(line, at0, atw, +1, +1, unit, m);
    add_octant_moments(line, at0, atw, -1, +1, unit, m);
    return m;
}

// Integral of upper_isoline_moments over u in [a, b], where it is smooth (|u| has no kink inside):
// 8-point Gauss-Legendre on sub-intervals of width at most 1/32, which is exact to rounding (the
// integrand is analytic there; one rule over a wide strip of a small K is not).
Moments integrate_strip_piece(double a, double b) {
    Moments total;
    const int pieces = std::max(1, int(std::ceil((b - a) * 32.0)));
    const double width = (b - a) / pieces;
    for (int piece = 0; piece < pieces; ++piece) {
        const double lo = a + piece * width;
        const double half = 0.5 * width, mid = lo + half;
        for (int k = 0; k < 8; ++k) {
            const Moments m = upper_isoline_moments(mid + half * kStripGaussNodes[k]);
            const double wgt = half * kStripGaussWeights[k];
            total.solid_angle += wgt * m.solid_angle;
            total.x += wgt * m.x;
            total.y += wgt * m.y;
            total.z += wgt * m.z;
        }
    }
    return total;
}

}  // namespace

IsolineTable::IsolineTable(int resolution) : K(resolution), du(2.0 / resolution), half_k(0.5 * resolution) {
    lines.resize(size_t(K));
    u.resize(size_t(K));
    upper_strip.resize(size_t(K));
    upper_weights.resize(size_t(K));
    for (int i = 0; i < K; ++i) {
        u[i] = -1.0 + (i + 0.5) * du;
        lines[i] = isoline_at(u[i]);
        // The strip integral is smooth in u except for the kink of |u| at 0: split there. Each
        // piece is a polynomial-like smooth function, so 8 Gauss points give full precision.
        const double a = -1.0 + i * du, b = -1.0 + (i + 1) * du;
        Moments m = (a < 0.0 && b > 0.0) ? integrate_strip_piece(a, 0.0) : integrate_strip_piece(a, b);
        if (a < 0.0 && b > 0.0) {
            const Moments right = integrate_strip_piece(0.0, b);
            m.solid_angle += right.solid_angle;
            m.x += right.x;
            m.y += right.y;
            m.z += right.z;
        }
        upper_strip[i] = m;
        // Ratios of the strip to its centre line; x and y fall back to the solid angle's where the
        // line's own integral vanishes (y by symmetry, x on an isoline at u = 0).
        const Moments line = upper_isoline_moments(u[i]);
        StripWeights& weight = upper_weights[i];
        weight.solid_angle = m.solid_angle / line.solid_angle;
        weight.z = m.z / line.z;
        weight.x = std::fabs(line.x) > 1e-12 * line.solid_angle ? m.x / line.x : weight.solid_angle;
        weight.y = weight.solid_angle;
    }
}

}  // namespace sb
