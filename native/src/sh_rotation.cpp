#include "sh_rotation.h"

#include <cmath>
#include <cstdlib>

namespace sb {

Frame compose(const Frame& a, const Frame& b) {
    const Frame bt = transpose(b);  // columns of b as rows
    auto row = [&](Vec3 r) { return Vec3{dot(r, bt.row0), dot(r, bt.row1), dot(r, bt.row2)}; };
    return {row(a.row0), row(a.row1), row(a.row2)};
}

void ShRotation::set(const Frame& a, int bands) {
    bands_ = bands;
    offsets_.resize(size_t(bands) + 1);
    int total = 0;
    for (int l = 0; l < bands; ++l) {
        offsets_[size_t(l)] = total;
        total += (2 * l + 1) * (2 * l + 1);
    }
    offsets_[size_t(bands)] = total;
    matrices_.assign(size_t(total), 0.0);
    at(0, 0, 0) = 1.0;
    if (bands < 2) return;
    // Band 1 in Ivanic and Ruedenberg's convention (Y_1-1 ~ y, Y_10 ~ z, Y_11 ~ x): A in (y, z, x) order.
    const Vec3 rows[3] = {a.row0, a.row1, a.row2};
    const int axis[3] = {1, 2, 0};  // m = -1, 0, 1
    for (int m = -1; m <= 1; ++m)
        for (int n = -1; n <= 1; ++n) at(1, m, n) = rows[axis[m + 1]][axis[n + 1]];
    auto r1 = [&](int i, int j) { return entry(1, i, j); };
    for (int l = 2; l < bands; ++l) {
        // P(i, a, b) of the recursion: band l - 1's matrix combined with band 1's.
        auto p = [&](int i, int a_, int b) {
            if (b == l) return r1(i, 1) * entry(l - 1, a_, l - 1) - r1(i, -1) * entry(l - 1, a_, -l + 1);
            if (b == -l) return r1(i, 1) * entry(l - 1, a_, -l + 1) + r1(i, -1) * entry(l - 1, a_, l - 1);
            return r1(i, 0) * entry(l - 1, a_, b);
        };
        for (int m = -l; m <= l; ++m)
            for (int n = -l; n <= l; ++n) {
                const int d = m == 0 ? 1 : 0, am = std::abs(m);
                const double denominator = std::abs(n) < l ? double(l + n) * (l - n) : double(2 * l) * (2 * l - 1);
                const double u = std::sqrt((l + m) * (l - m) / denominator);
                const double v = 0.5 * std::sqrt((1 + d) * (l + am - 1.0) * (l + am) / denominator) * (1 - 2 * d);
                const double w = -0.5 * std::sqrt((l - am - 1.0) * (l - am) / denominator) * (1 - d);
                double value = 0.0;
                if (u != 0.0) value += u * p(0, m, n);
                if (v != 0.0) {
                    double big_v;
                    if (m == 0) big_v = p(1, 1, n) + p(-1, -1, n);
                    else if (m > 0) big_v = p(1, m - 1, n) * std::sqrt(1.0 + (m == 1)) - p(-1, -m + 1, n) * (m == 1 ? 0.0 : 1.0);
                    else big_v = p(1, m + 1, n) * (m == -1 ? 0.0 : 1.0) + p(-1, -m - 1, n) * std::sqrt(1.0 + (m == -1));
                    value += v * big_v;
                }
                if (w != 0.0) {
                    const double big_w = m > 0 ? p(1, m + 1, n) + p(-1, -m - 1, n) : p(1, m - 1, n) - p(-1, -m + 1, n);
                    value += w * big_w;
                }
                at(l, m, n) = value;
            }
    }
    // To the Condon-Shortley convention: (-1)^(|m| + |m'|).
    for (int l = 1; l < bands; ++l)
        for (int m = -l; m <= l; ++m)
            for (int n = -l; n <= l; ++n)
                if ((std::abs(m) + std::abs(n)) % 2) at(l, m, n) = -at(l, m, n);
}

void ShRotation::apply_add(const double* in, double* out, int first_band, double scale) const {
    const int offset = first_band * first_band;
    for (int l = first_band; l < bands_; ++l) {
        const int size = 2 * l + 1;
        const double* matrix = matrices_.data() + offsets_[size_t(l)];
        const double* x = in + (l * l - offset);
        double* y = out + (l * l - offset);
        for (int m = 0; m < size; ++m) {
            double sum = 0.0;
            for (int n = 0; n < size; ++n) sum += matrix[m * size + n] * x[n];
            y[m] += scale * sum;
        }
    }
}

}  // namespace sb
