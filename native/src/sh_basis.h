#pragma once
/// \file sh_basis.h
/// The real spherical harmonics of any band, and the closed forms of their integrals along
/// meridians, which is all the higher SH bands need from the isolines and the lamps' lines.
///
/// Convention (Sloan's "Stupid SH tricks", the one band 1 already uses): bands l = 0 .. bands-1,
/// per band m = -l .. l at index l (l + 1) + m; orthonormal over the sphere;
///   Y_l0  = K_l0 P_l^0(z),  Y_lm = sqrt2 K_lm P_l^m(z) cos(m phi),  Y_l-m = sqrt2 K_lm P_l^m(z) sin(m phi)
/// for m > 0, with K_lm = sqrt((2l + 1) / (4 pi) (l - m)! / (l + m)!), phi = atan2(y, x) and the
/// associated Legendre functions P_l^m carrying the Condon-Shortley phase (-1)^m, so that
/// Y1-1 = -0.4886 y, Y10 = 0.4886 z, Y11 = -0.4886 x, Y2-2 = 1.0925 xy, Y21 = -1.0925 xz.
///
/// Meridians. Every isoline of an octant, and every line of a lamp's gnomonic plane, is an arc of
/// a great circle through one fixed pole; in a frame whose z axis is that pole the arc is a
/// meridian (fixed azimuth beta) and its solid-angle element is a constant times dz, z the sine
/// of the latitude lambda. So the integral of Y_lm along a stretch of it is
///   (sqrt2 cos(m beta) | sqrt2 sin(|m| beta) | 1) x integral of K_lm P_l^|m|(z) dz,
/// and K P_l^m(sin lambda) cos lambda is a trigonometric polynomial of degree l + 1 in lambda
/// (cos^(m+1) lambda times a polynomial in sin lambda): its integral is exact, a sum of
/// sin(j lambda), cos(j lambda) and lambda with fixed coefficients (LatitudeIntegrals), evaluated
/// from z and sqrt(1 - z^2) alone (plus one atan2 when an odd band is present).

#include <array>
#include <vector>

#include "vec.h"

namespace sb {

/// Most SH bands the core integrates (l = 0 .. 15).
constexpr int kMaxShBands = 16;

/// Index of the coefficient (l, m) in a band-major vector.
constexpr int sh_index(int l, int m) { return l * (l + 1) + m; }

/// Number of coefficients of bands [first_band, bands).
constexpr int sh_count(int first_band, int bands) { return bands * bands - first_band * first_band; }

/// K_lm = sqrt((2l + 1) / (4 pi) (l - m)! / (l + m)!), m >= 0.
double sh_normalisation(int l, int m);

/// The real SH of bands 0 .. bands-1 at a unit direction (out[bands * bands]).
void evaluate_sh(int bands, Vec3 unit_direction, double* out);

/// Funk-Hecke factor of the hemisphere: the integral of Y_lm over {omega : n . omega > 0} is
/// hemisphere_factor(l) * Y_lm(n), with hemisphere_factor(l) = 2 pi * integral_0^1 P_l(t) dt.
double sh_hemisphere_factor(int l);

/// Trigonometric functions of a latitude, the terms of LatitudeIntegrals' sums: value[0] = lambda
/// (only when wanted), value[2j-1] = sin(j lambda), value[2j] = cos(j lambda), j = 1 .. degree.
struct LatitudeTerms {
    static constexpr int kSize = 2 * kMaxShBands + 1;
    std::array<double, kSize> value;
    /// From the sine z and cosine c >= 0 of the latitude (Chebyshev recurrences; atan2 for lambda).
    void set(double z, double c, int degree, bool with_angle);
};

/// The fixed coefficients of the latitude integrals of bands [first_band, bands):
/// integral of K_lm P_l^m(z) dz from z0 to z1 (m >= 0; times sqrt2 for m > 0) =
/// sum over terms of coefficient(l, m, term) * (terms(z1) - terms(z0)).
class LatitudeIntegrals {
public:
    LatitudeIntegrals() = default;
    LatitudeIntegrals(int first_band, int bands);

    int first_band() const { return first_band_; }
    int bands() const { return bands_; }
    /// Highest frequency j among the terms (bands, the degree of band bands-1 plus one).
    int degree() const { return bands_; }
    /// Whether the terms need lambda itself (an odd band is present).
    bool needs_angle() const { return needs_angle_; }

    /// The integrals of (l, m >= 0) for a difference of terms: out[l (l + 1) / 2 + m - offset]
    /// for l in [first_band, bands), m in [0, l] (offset: the pairs of the bands below first_band).
    void integrate(const double* term_difference, double* out) const;

    /// Number of (l, m >= 0) pairs of the bands.
    int pairs() const { return int(rows_.size()); }

private:
    struct Row {
        int first_term, term_count;  // a contiguous run of terms (the others are zero)
        int coefficient;             // into coefficients_
    };
    int first_band_ = 0, bands_ = 0;
    bool needs_angle_ = false;
    std::vector<Row> rows_;
    std::vector<double> coefficients_;
};

/// Sums of the real SH of bands [first_band, bands) over stretches of meridians of one frame
/// (the frame's z axis is the pole), per channel: the frame's coefficients
/// coefficients()[channel * count + (sh_index(l, m) - first_band^2)].
class MeridianSums {
public:
    /// Clears the sums; `integrals` must outlive this object's use.
    void reset(const LatitudeIntegrals& integrals, int channels);

    /// Starts a meridian at azimuth beta (cos, sin); the previous one is finished first.
    void begin_line(double cos_beta, double sin_beta);

    /// Adds weight[c] * (integral from latitude sine z0 to z1) of every SH of the bands, per
    /// channel c, on the current meridian (c0, c1: the cosines sqrt(1 - z^2), >= 0).
    void add(const double* weight, double z0, double c0, double z1, double c1);

    /// As add, with the latitude terms at both ends already evaluated (LatitudeTerms::set with
    /// this object's integrals' degree and angle).
    void add_difference(const double* weight, const LatitudeTerms& at0, const LatitudeTerms& at1);

    /// As add, with weights of the terms already summed per channel (tables): terms[channel][term].
    void add_terms(const double* terms);

    /// Finishes the current meridian (its sums go into the coefficients).
    void end_line();

    /// The coefficients so far (end_line first).
    const std::vector<double>& coefficients() const { return coefficients_; }
    /// Coefficients per channel.
    int count() const { return count_; }
    bool empty() const { return !touched_; }

private:
    const LatitudeIntegrals* integrals_ = nullptr;
    int channels_ = 1, count_ = 0;
    bool open_ = false, touched_ = false;
    std::array<double, kMaxShBands> cos_m_, sin_m_;
    std::vector<double> line_terms_;   // [channel][term]: the current meridian's summed differences
    std::vector<double> pair_values_;  // scratch of integrate()
    std::vector<double> coefficients_;
    LatitudeTerms at0_, at1_;
};

}  // namespace sb
