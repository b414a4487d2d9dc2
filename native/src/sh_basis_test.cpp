// Unit tests of sh_basis.{h,cpp} and sh_rotation.{h,cpp}, against independent computations (not
// against the functions themselves): run by tests/test_native_units.py through the CMake target
// sh_basis_test.
//
// - evaluate_sh: Sloan's closed forms of bands 0-2, and orthonormality over the sphere by a product
//   rule (Gauss-Legendre in z times equally spaced azimuths, exact for these polynomials), every
//   band up to kMaxShBands - 1.
// - sh_hemisphere_factor: the integral of Y_lm over a hemisphere, by the same product rule.
// - ShRotation: Y_l(A x) = R_l Y_l(x) at random directions for random rotations, and
//   R(A B) = R(A) R(B).
// - LatitudeIntegrals / MeridianSums: the integral of every Y_lm along stretches of meridians,
//   against Gauss-Legendre in the latitude angle on sub-intervals (smooth integrands).

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "sh_basis.h"
#include "sh_rotation.h"
#include "unit_check.h"

using namespace sb;
using sb::unit::check;
using sb::unit::finish;

namespace {

constexpr double kPi = 3.14159265358979323846;

// n-point Gauss-Legendre on [-1, 1] by Newton's method on P_n.
void gauss_legendre_rule(int n, std::vector<double>& x, std::vector<double>& w) {
    x.resize(size_t(n));
    w.resize(size_t(n));
    for (int i = 0; i < n; ++i) {
        double z = std::cos(kPi * (i + 0.75) / (n + 0.5)), dp = 0.0;
        for (int iteration = 0; iteration < 100; ++iteration) {
            double p0 = 1.0, p1 = z;
            for (int k = 2; k <= n; ++k) {
                const double p2 = ((2.0 * k - 1.0) * z * p1 - (k - 1.0) * p0) / k;
                p0 = p1;
                p1 = p2;
            }
            dp = n * (z * p1 - p0) / (z * z - 1.0);
            const double step = p1 / dp;
            z -= step;
            if (std::fabs(step) < 1e-16) break;
        }
        x[size_t(i)] = z;
        w[size_t(i)] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
}

Vec3 random_unit(std::mt19937_64& rng) {
    std::normal_distribution<double> g;
    for (;;) {
        const Vec3 v = {g(rng), g(rng), g(rng)};
        if (length(v) > 1e-3) return normalize(v);
    }
}

Frame random_rotation(std::mt19937_64& rng) {
    const Vec3 a = random_unit(rng);
    Vec3 b = random_unit(rng);
    b = normalize(b - dot(a, b) * a);
    return {a, b, cross(a, b)};
}

void test_sloan_closed_forms(std::mt19937_64& rng) {
    std::vector<double> y(9);
    for (int trial = 0; trial < 1000; ++trial) {
        const Vec3 d = random_unit(rng);
        evaluate_sh(3, d, y.data());
        const double expected[9] = {0.28209479177387814, -0.48860251190291992 * d.y, 0.48860251190291992 * d.z,
                                    -0.48860251190291992 * d.x, 1.0925484305920792 * d.x * d.y,
                                    -1.0925484305920792 * d.y * d.z, 0.31539156525252005 * (3 * d.z * d.z - 1),
                                    -1.0925484305920792 * d.x * d.z, 0.54627421529603959 * (d.x * d.x - d.y * d.y)};
        for (int k = 0; k < 9; ++k) check(std::fabs(y[size_t(k)] - expected[k]) < 1e-14, "Sloan's bands 0-2", trial);
    }
}

// The product rule: n Gauss-Legendre nodes in z, 2n azimuths; exact for degree < 2n polynomials.
template <class F>
void for_sphere_nodes(int n, bool upper_only, F&& f) {
    std::vector<double> x, w;
    gauss_legendre_rule(n, x, w);
    for (int i = 0; i < n; ++i) {
        const double z = upper_only ? 0.5 * (x[size_t(i)] + 1.0) : x[size_t(i)];
        const double wz = upper_only ? 0.5 * w[size_t(i)] : w[size_t(i)];
        const double s = std::sqrt(1.0 - z * z);
        for (int k = 0; k < 2 * n; ++k) {
            const double phi = 2.0 * kPi * (k + 0.5) / (2 * n);
            f(Vec3{s * std::cos(phi), s * std::sin(phi), z}, wz * kPi / n);
        }
    }
}

void test_orthonormality() {
    const int bands = kMaxShBands, count = bands * bands;
    std::vector<double> gram(size_t(count) * count, 0.0), y(static_cast<size_t>(count));
    for_sphere_nodes(bands + 2, false, [&](Vec3 d, double weight) {
        evaluate_sh(bands, d, y.data());
        for (int a = 0; a < count; ++a)
            for (int b = 0; b < count; ++b) gram[size_t(a) * count + b] += weight * y[size_t(a)] * y[size_t(b)];
    });
    double worst = 0.0;
    for (int a = 0; a < count; ++a)
        for (int b = 0; b < count; ++b) worst = std::fmax(worst, std::fabs(gram[size_t(a) * count + b] - (a == b)));
    std::printf("orthonormality, bands 0-%d: max |G - I| = %.2e\n", bands - 1, worst);
    check(worst < 1e-12, "orthonormal basis", 0);
}

void test_hemisphere_factor(std::mt19937_64& rng) {
    // Hemisphere about z: the integral of Y_l0 is factor(l) * Y_l0(z); other m integrate to 0.
    const int bands = 12, count = bands * bands;
    std::vector<double> sums(size_t(count), 0.0), y(static_cast<size_t>(count)), at_pole(static_cast<size_t>(count));
    // Odd bands have a kink-free but odd integrand over [0, 1]: the rule on z in [0, 1] is exact.
    for_sphere_nodes(bands + 2, true, [&](Vec3 d, double weight) {
        evaluate_sh(bands, d, y.data());
        for (int k = 0; k < count; ++k) sums[size_t(k)] += weight * y[size_t(k)];
    });
    evaluate_sh(bands, {0, 0, 1}, at_pole.data());
    for (int l = 0; l < bands; ++l)
        for (int m = -l; m <= l; ++m) {
            const double expected = sh_hemisphere_factor(l) * at_pole[size_t(sh_index(l, m))];
            check(std::fabs(sums[size_t(sh_index(l, m))] - expected) < 1e-13, "hemisphere factor", l);
        }
    (void)rng;
}

void test_rotation(std::mt19937_64& rng) {
    const int bands = kMaxShBands, count = bands * bands;
    std::vector<double> y(static_cast<size_t>(count)), y_rotated(static_cast<size_t>(count)), applied(static_cast<size_t>(count));
    double worst = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
        const Frame a = random_rotation(rng);
        ShRotation rotation;
        rotation.set(a, bands);
        for (int k = 0; k < 5; ++k) {
            const Vec3 x = random_unit(rng);
            evaluate_sh(bands, x, y.data());
            evaluate_sh(bands, a.to_local(x), y_rotated.data());
            std::fill(applied.begin(), applied.end(), 0.0);
            rotation.apply_add(y.data(), applied.data(), 0);
            for (int c = 0; c < count; ++c) worst = std::fmax(worst, std::fabs(applied[size_t(c)] - y_rotated[size_t(c)]));
        }
        // R(A B) = R(A) R(B), on the coefficients of bands [2, bands).
        const Frame b = random_rotation(rng);
        ShRotation rb, rab;
        rb.set(b, bands);
        rab.set(compose(a, b), bands);
        std::vector<double> in(static_cast<size_t>(count - 4)), step(size_t(count - 4), 0.0), two(size_t(count - 4), 0.0),
            one(size_t(count - 4), 0.0);
        for (double& v : in) v = std::uniform_real_distribution<double>(-1, 1)(rng);
        rb.apply_add(in.data(), step.data(), 2);
        rotation.apply_add(step.data(), two.data(), 2);
        rab.apply_add(in.data(), one.data(), 2);
        for (size_t c = 0; c < in.size(); ++c) check(std::fabs(one[c] - two[c]) < 1e-11, "R(AB) = R(A) R(B)", trial);
    }
    std::printf("rotation, bands 0-%d: max |R Y(x) - Y(A x)| = %.2e\n", bands - 1, worst);
    check(worst < 1e-11, "rotation matrices", 0);
}

void test_meridian_integrals(std::mt19937_64& rng) {
    std::vector<double> x, w;
    gauss_legendre_rule(24, x, w);
    double worst = 0.0;
    for (int first : {0, 2}) {
        for (int bands : {3, 4, 9, kMaxShBands}) {
            if (first >= bands) continue;
            const LatitudeIntegrals integrals(first, bands);
            MeridianSums sums;
            sums.reset(integrals, 2);
            std::vector<double> expected(size_t(2 * sh_count(first, bands)), 0.0), y(static_cast<size_t>(bands * bands));
            for (int line = 0; line < 6; ++line) {
                const double beta = std::uniform_real_distribution<double>(-kPi, kPi)(rng);
                sums.begin_line(std::cos(beta), std::sin(beta));
                for (int stretch = 0; stretch < 3; ++stretch) {
                    std::uniform_real_distribution<double> lat(-0.5 * kPi, 0.5 * kPi);
                    const double l0 = lat(rng), l1 = lat(rng);
                    const double weight[2] = {std::uniform_real_distribution<double>(0.1, 2)(rng), -0.7};
                    sums.add(weight, std::sin(l0), std::cos(l0), std::sin(l1), std::cos(l1));
                    // Reference: Gauss-Legendre in lambda on 16 sub-intervals.
                    const int pieces = 16;
                    for (int piece = 0; piece < pieces; ++piece) {
                        const double a = l0 + (l1 - l0) * piece / pieces, b = l0 + (l1 - l0) * (piece + 1) / pieces;
                        for (size_t k = 0; k < x.size(); ++k) {
                            const double lambda = 0.5 * (a + b) + 0.5 * (b - a) * x[k];
                            const double dw = 0.5 * (b - a) * w[k] * std::cos(lambda);
                            evaluate_sh(bands, {std::cos(beta) * std::cos(lambda), std::sin(beta) * std::cos(lambda),
                                                std::sin(lambda)}, y.data());
                            for (int c = 0; c < 2; ++c)
                                for (int i = first * first; i < bands * bands; ++i)
                                    expected[size_t(c * sh_count(first, bands) + i - first * first)] +=
                                        weight[c] * dw * y[size_t(i)];
                        }
                    }
                }
            }
            sums.end_line();
            for (size_t i = 0; i < expected.size(); ++i)
                worst = std::fmax(worst, std::fabs(sums.coefficients()[i] - expected[i]));
        }
    }
    std::printf("meridian integrals: max error %.2e\n", worst);
    check(worst < 1e-12, "meridian integrals", 0);
}

}  // namespace

int main() {
    std::mt19937_64 rng(29);
    test_sloan_closed_forms(rng);
    test_orthonormality();
    test_hemisphere_factor(rng);
    test_rotation(rng);
    test_meridian_integrals(rng);
    return finish("sh_basis_test");
}
