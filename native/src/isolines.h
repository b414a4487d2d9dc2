#pragma once
/// \file isolines.h
/// The discretisation of Eq. (5) on the octahedral map: K u-isolines at the strip centres
/// u_i = -1 + (i + 1/2) * 2/K, and the closed-form integrals along them.
///
/// On a u-isoline inside one octant, write t = |v| and w = 1 - |u|; the direction is
/// (u, +-t, +-(w - t)) / r with r^2 = Q(t) = 2t^2 - 2wt + u^2 + w^2, and the solid-angle element is
/// du dv / r^3 (the paper prints the reciprocal). The integrands 1 and omega then become
/// Q^(-3/2), u / Q^2, t / Q^2 and (w - t) / Q^2, all of which have elementary antiderivatives.

#include <cmath>
#include <vector>

namespace sb {

/// The 8-point Gauss-Legendre rule on [-1, 1]: the strips' integrals in u use it on sub-intervals
/// of width at most 1/32 (exact to rounding for their smooth integrands).
inline constexpr double kStripGaussNodes[8] = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                                               -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                                               0.7966664774136267,  0.9602898564975363};
inline constexpr double kStripGaussWeights[8] = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                                                 0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                                                 0.2223810344533745, 0.1012285362903763};

/// Constants of one isoline.
struct Isoline {
    double u, w;                         ///< strip centre and half-length of the isoline in one diamond
    double c, delta, sqrt_delta;         ///< Q = 2t^2 - 2wt + c, delta = 4ac - b^2 = 8u^2 + 4w^2
};

/// The isoline at any u in (-1, 1) (the table's are at the strip centres; the exact strip rule,
/// exact_strips.h, integrates along others).
Isoline isoline_at(double u);

/// The antiderivatives at t: P = int Q^(-3/2), A = int Q^(-2), B = int t Q^(-2).
struct LinePrimitives {
    double P, A, B;
};

/// Evaluates the antiderivatives of an isoline's integrands at t (0 <= t <= w).
inline LinePrimitives line_primitives(const Isoline& line, double t) {
    const double q = (2.0 * t - 2.0 * line.w) * t + line.c;
    const double g = 4.0 * t - 2.0 * line.w;  // dQ/dt
    const double f = (2.0 / line.sqrt_delta) * std::atan(g / line.sqrt_delta);  // int 1/Q
    LinePrimitives r;
    r.P = 2.0 * g / (line.delta * std::sqrt(q));
    r.A = g / (line.delta * q) + (4.0 / line.delta) * f;
    r.B = -0.25 / q + 0.5 * line.w * r.A;
    return r;
}

/// Moments of visibility over a region: solid angle and the integral of the direction.
struct Moments {
    double solid_angle = 0, x = 0, y = 0, z = 0;
};

/// Per-component weights of a line integral in the sum over strips (Eq. 5's du, refined below).
struct StripWeights {
    double solid_angle, x, y, z;
};

/// Adds the integrals of (1, omega) d omega over t in [t0, t1] of an isoline's octant, each times
/// its weight; sy and sz are the signs of the octant's v and z (the sign of u is the isoline's own).
inline void add_octant_moments(const Isoline& line, const LinePrimitives& at0, const LinePrimitives& at1,
                               int sy, int sz, const StripWeights& weight, Moments& m) {
    const double dP = at1.P - at0.P, dA = at1.A - at0.A, dB = at1.B - at0.B;
    m.solid_angle += weight.solid_angle * dP;
    m.x += weight.x * line.u * dA;
    m.y += weight.y * sy * dB;
    m.z += weight.z * sz * (line.w * dA - dB);
}

/// The isolines for resolution K, with the exact integrals of whole strips of the upper diamond.
///
/// Upper-diamond weights: a strip's visible part is integrated as (exact strip integral) x (visible
/// share of its centre isoline), component by component. That is the midpoint rule in u scaled by
/// strip / (du x line), a factor 1 + O(du^2): exact for an open strip, zero for a closed one, and
/// continuous in between (a speck on an isoline changes the result by a speck).
struct IsolineTable {
    int K = 0;
    double du = 0;                        ///< strip width 2/K
    double half_k = 0;                    ///< K / 2
    std::vector<Isoline> lines;
    std::vector<double> u;                ///< u of each isoline (the values every crossing test uses)
    std::vector<Moments> upper_strip;     ///< exact integral over strip i of the +z diamond (frame coordinates)
    std::vector<StripWeights> upper_weights;  ///< weights of the upper diamond's isoline integrals

    explicit IsolineTable(int resolution);

    /// First isoline with u >= value: a direct estimate from u_i = -1 + (i + 1/2) du, corrected
    /// against the stored values so the answer is exactly that of a search over u.
    int lower_bound(double value) const {
        const double estimate = (value + 1.0) * half_k + 0.5;  // about i + 1 where u_i is nearest
        int i = estimate <= 0.0 ? 0 : (estimate >= double(K) ? K : int(estimate));
        const double* line_u = u.data();
        while (i > 0 && line_u[i - 1] >= value) --i;
        while (i < K && line_u[i] < value) ++i;
        return i;
    }
};

}  // namespace sb
