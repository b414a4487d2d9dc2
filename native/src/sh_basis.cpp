#include "sh_basis.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace sb {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kSqrt2 = 1.41421356237309504880;

// The polynomial part of P_l^m (Condon-Shortley phase included): P_l^m(z) = (1 - z^2)^(m/2) times
// this, by the three-term recurrence in l from P_m^m = (-1)^m (2m - 1)!!.
double legendre_polynomial_part(int l, int m, double z) {
    double pmm = 1.0;
    for (int k = 1; k <= m; ++k) pmm *= -(2.0 * k - 1.0);
    if (l == m) return pmm;
    double below = pmm, current = (2.0 * m + 1.0) * z * pmm;
    for (int k = m + 2; k <= l; ++k) {
        const double next = ((2.0 * k - 1.0) * z * current - (k + m - 1.0) * below) / (k - m);
        below = current;
        current = next;
    }
    return current;
}

}  // namespace

double sh_normalisation(int l, int m) {
    double ratio = 1.0;  // (l - m)! / (l + m)!
    for (int k = l - m + 1; k <= l + m; ++k) ratio /= k;
    return std::sqrt((2.0 * l + 1.0) / (4.0 * kPi) * ratio);
}

void evaluate_sh(int bands, Vec3 d, double* out) {
    // Y_lm = sqrt2 K_lm P~_l^m(z) Re/Im (x + i y)^m, P~ the polynomial part of P_l^m: on the unit
    // sphere sin^m(theta) cos(m phi) = Re (x + i y)^m.
    double re = 1.0, im = 0.0, pmm = 1.0, kmm2 = 1.0 / (4.0 * kPi);  // K_mm^2 for m = 0
    for (int m = 0; m < bands; ++m) {
        if (m > 0) {
            const double next = d.x * re - d.y * im;
            im = d.x * im + d.y * re;
            re = next;
            pmm *= -(2.0 * m - 1.0);
            kmm2 *= (2.0 * m + 1.0) / ((2.0 * m - 1.0) * (2.0 * m) * (2.0 * m - 1.0));
        }
        double below = 0.0, current = pmm, k2 = kmm2;
        for (int l = m; l < bands; ++l) {
            if (l == m + 1) {
                below = current;
                current = (2.0 * m + 1.0) * d.z * pmm;
            } else if (l > m + 1) {
                const double next = ((2.0 * l - 1.0) * d.z * current - (l + m - 1.0) * below) / (l - m);
                below = current;
                current = next;
            }
            if (l > m) k2 *= (2.0 * l + 1.0) / (2.0 * l - 1.0) * (l - m) / double(l + m);
            const double k = std::sqrt(k2);
            if (m == 0) {
                out[sh_index(l, 0)] = k * current;
            } else {
                out[sh_index(l, m)] = kSqrt2 * k * current * re;
                out[sh_index(l, -m)] = kSqrt2 * k * current * im;
            }
        }
    }
}

double sh_hemisphere_factor(int l) {
    if (l == 0) return 2.0 * kPi;
    // integral_0^1 P_l = (P_{l-1}(0) - P_{l+1}(0)) / (2l + 1); P_n(0) = -(n - 1) / n P_{n-2}(0).
    auto legendre_at_zero = [](int n) {
        if (n % 2) return 0.0;
        double value = 1.0;
        for (int k = 2; k <= n; k += 2) value *= -(k - 1.0) / k;
        return value;
    };
    return 2.0 * kPi * (legendre_at_zero(l - 1) - legendre_at_zero(l + 1)) / (2.0 * l + 1.0);
}

void LatitudeTerms::set(double z, double c, int degree, bool with_angle) {
    value[0] = with_angle ? std::atan2(z, c) : 0.0;
    double sin_below = 0.0, cos_below = 1.0, sin_j = z, cos_j = c;
    for (int j = 1; j <= degree; ++j) {
        value[size_t(2 * j - 1)] = sin_j;
        value[size_t(2 * j)] = cos_j;
        const double sin_next = 2.0 * c * sin_j - sin_below, cos_next = 2.0 * c * cos_j - cos_below;
        sin_below = sin_j;
        cos_below = cos_j;
        sin_j = sin_next;
        cos_j = cos_next;
    }
}

LatitudeIntegrals::LatitudeIntegrals(int first_band, int bands) : first_band_(first_band), bands_(bands) {
    if (first_band < 0 || bands > kMaxShBands || first_band >= bands)
        throw std::invalid_argument("SH bands out of range");
    // g(lambda) = s K_lm cos^(m+1)(lambda) P~_l^m(sin lambda) (s = sqrt2 for m > 0) is a
    // trigonometric polynomial of degree l + 1 on the whole circle: its Fourier series from
    // `samples` equally spaced values is exact. Its parity in lambda is (-1)^(l - m) and its
    // frequencies have the parity of l + 1; the antiderivative of a0 + sum a_j cos + b_j sin is
    // a0 lambda + sum (a_j sin(j lambda) - b_j cos(j lambda)) / j.
    const int samples = 4 * bands + 4;
    std::vector<double> g(static_cast<size_t>(samples));
    for (int l = first_band; l < bands; ++l) {
        if (l % 2) needs_angle_ = true;
        for (int m = 0; m <= l; ++m) {
            const double scale = (m > 0 ? kSqrt2 : 1.0) * sh_normalisation(l, m);
            for (int k = 0; k < samples; ++k) {
                const double lambda = 2.0 * kPi * k / samples;
                const double c = std::cos(lambda), s = std::sin(lambda);
                g[size_t(k)] = scale * std::pow(c, m + 1) * legendre_polynomial_part(l, m, s);
            }
            const bool even = (l - m) % 2 == 0;  // g even in lambda: cosines only
            Row row;
            row.coefficient = int(coefficients_.size());
            if (even) {
                // Terms lambda (if l + 1 is even) and sin(j lambda) for j of the parity of l + 1.
                row.first_term = (l + 1) % 2 == 0 ? 0 : 1;
                row.term_count = 2 * l + 2 - row.first_term;  // up to sin((l+1) lambda)
            } else {
                row.first_term = 2;  // cos(j lambda)
                row.term_count = 2 * (l + 1) - 1;
            }
            for (int term = row.first_term; term < row.first_term + row.term_count; ++term) {
                double value = 0.0;
                const int j = term == 0 ? 0 : (term + 1) / 2;
                const bool sine_term = term % 2 == 1, wanted_parity = (j % 2) == ((l + 1) % 2);
                if (term == 0 || (wanted_parity && sine_term == even)) {
                    double sum = 0.0;
                    for (int k = 0; k < samples; ++k) {
                        const double lambda = 2.0 * kPi * k / samples;
                        sum += g[size_t(k)] * (term == 0 ? 1.0 : even ? std::cos(j * lambda) : std::sin(j * lambda));
                    }
                    if (term == 0) value = sum / samples;
                    else value = (even ? 2.0 : -2.0) * sum / (samples * double(j));
                }
                coefficients_.push_back(value);
            }
            rows_.push_back(row);
        }
    }
}

void LatitudeIntegrals::integrate(const double* term_difference, double* out) const {
    for (size_t r = 0; r < rows_.size(); ++r) {
        const Row& row = rows_[r];
        const double* c = coefficients_.data() + row.coefficient;
        const double* t = term_difference + row.first_term;
        double sum = 0.0;
        for (int k = 0; k < row.term_count; ++k) sum += c[k] * t[k];
        out[r] = sum;
    }
}

void MeridianSums::reset(const LatitudeIntegrals& integrals, int channels) {
    integrals_ = &integrals;
    channels_ = channels;
    count_ = sh_count(integrals.first_band(), integrals.bands());
    coefficients_.assign(size_t(channels) * size_t(count_), 0.0);
    line_terms_.assign(size_t(channels) * LatitudeTerms::kSize, 0.0);
    pair_values_.resize(size_t(integrals.pairs()));
    open_ = touched_ = false;
}

void MeridianSums::begin_line(double cos_beta, double sin_beta) {
    if (open_) end_line();
    cos_m_[0] = 1.0;
    sin_m_[0] = 0.0;
    for (int m = 1; m < integrals_->bands(); ++m) {
        cos_m_[size_t(m)] = cos_m_[size_t(m - 1)] * cos_beta - sin_m_[size_t(m - 1)] * sin_beta;
        sin_m_[size_t(m)] = sin_m_[size_t(m - 1)] * cos_beta + cos_m_[size_t(m - 1)] * sin_beta;
    }
    std::fill(line_terms_.begin(), line_terms_.end(), 0.0);
    open_ = true;
}

void MeridianSums::add(const double* weight, double z0, double c0, double z1, double c1) {
    at0_.set(z0, c0, integrals_->degree(), integrals_->needs_angle());
    at1_.set(z1, c1, integrals_->degree(), integrals_->needs_angle());
    add_difference(weight, at0_, at1_);
}

void MeridianSums::add_difference(const double* weight, const LatitudeTerms& at0, const LatitudeTerms& at1) {
    const int terms = 2 * integrals_->degree() + 1;
    for (int channel = 0; channel < channels_; ++channel) {
        double* sums = line_terms_.data() + size_t(channel) * LatitudeTerms::kSize;
        const double w = weight[channel];
        for (int k = 0; k < terms; ++k) sums[k] += w * (at1.value[size_t(k)] - at0.value[size_t(k)]);
    }
}

void MeridianSums::add_terms(const double* terms) {
    const int count = 2 * integrals_->degree() + 1;
    for (int channel = 0; channel < channels_; ++channel)
        for (int k = 0; k < count; ++k)
            line_terms_[size_t(channel) * LatitudeTerms::kSize + size_t(k)] += terms[size_t(channel) * LatitudeTerms::kSize + size_t(k)];
}

void MeridianSums::end_line() {
    if (!open_) return;
    open_ = false;
    touched_ = true;
    const int first = integrals_->first_band(), offset = first * first;
    for (int channel = 0; channel < channels_; ++channel) {
        integrals_->integrate(line_terms_.data() + size_t(channel) * LatitudeTerms::kSize, pair_values_.data());
        double* out = coefficients_.data() + size_t(channel) * size_t(count_);
        size_t pair = 0;
        for (int l = first; l < integrals_->bands(); ++l)
            for (int m = 0; m <= l; ++m, ++pair) {
                const double value = pair_values_[pair];
                if (m == 0) {
                    out[sh_index(l, 0) - offset] += value;
                } else {
                    out[sh_index(l, m) - offset] += cos_m_[size_t(m)] * value;
                    out[sh_index(l, -m) - offset] += sin_m_[size_t(m)] * value;
                }
            }
    }
}

}  // namespace sb
