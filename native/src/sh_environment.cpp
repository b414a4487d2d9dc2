#include "sh_environment.h"

#include <algorithm>

namespace sb {

ShEnvironmentTable::ShEnvironmentTable(const ShIsolineTable& sh, const EnvironmentTable& environment, ThreadPool& pool)
    : sh_(sh), environment_(environment), cells_(environment.cells()), terms_(2 * sh.integrals().degree() + 1) {
    const IsolineTable& isolines = sh.isolines();
    const int K = isolines.K, M = cells_, T = terms_;
    const int degree = sh.integrals().degree();
    const bool angle = sh.integrals().needs_angle();
    boundary_terms_.assign(size_t(K) * 2 * (M + 1) * T, 0.0);
    cumulative_.assign(size_t(K) * 4 * (M + 1) * 3 * T, 0.0);
    pool.parallel_for(0, K, 1, [&](int64_t line_begin, int64_t line_end, int) {
        LatitudeTerms terms;
        for (int i = int(line_begin); i < int(line_end); ++i) {
            const double w = isolines.lines[size_t(i)].w;
            for (int orientation = 0; orientation < 2; ++orientation)
                for (int m = 0; m <= M; ++m) {
                    double z, c;
                    sh.latitude(i, orientation == 0 ? 1 : -1, 1, std::min(w, m * (w / M)), z, c);
                    terms.set(z, c, degree, angle);
                    std::copy_n(terms.value.data(), T, &boundary_terms_[((size_t(i) * 2 + orientation) * (M + 1) + m) * T]);
                }
            for (int octant = 0; octant < 4; ++octant) {
                const int orientation = ((octant & 1) != 0) == ((octant & 2) != 0) ? 0 : 1;  // sy sz = +1 or -1
                const double* boundary = &boundary_terms_[(size_t(i) * 2 + orientation) * (M + 1) * T];
                double* cum = &cumulative_[(size_t(i) * 4 + octant) * (M + 1) * 3 * T];
                for (int m = 0; m < M; ++m) {
                    const float* radiance = environment.cell_radiance(i, octant, m);
                    for (int channel = 0; channel < 3; ++channel)
                        for (int k = 0; k < T; ++k)
                            cum[((m + 1) * 3 + channel) * T + k] =
                                cum[(m * 3 + channel) * T + k] +
                                radiance[channel] * (boundary[(m + 1) * T + k] - boundary[m * T + k]);
                }
            }
        }
    });
}

void ShEnvironmentTable::cumulative(int line, int octant, double t, const LatitudeTerms& at, double* out) const {
    const int M = cells_, T = terms_;
    const size_t base = (size_t(line) * 4 + octant) * (M + 1) * 3 * T;
    const double w = sh_.isolines().lines[size_t(line)].w;
    if (t >= w) {
        for (int channel = 0; channel < 3; ++channel)
            std::copy_n(&cumulative_[base + (size_t(M) * 3 + channel) * T], T, out + channel * LatitudeTerms::kSize);
        return;
    }
    const int m = std::clamp(int(t / (w / M)), 0, M - 1);
    const int orientation = ((octant & 1) != 0) == ((octant & 2) != 0) ? 0 : 1;
    const double* start = &boundary_terms_[((size_t(line) * 2 + orientation) * (M + 1) + m) * T];
    const float* radiance = environment_.cell_radiance(line, octant, m);
    for (int channel = 0; channel < 3; ++channel) {
        const double* cum = &cumulative_[base + (size_t(m) * 3 + channel) * T];
        for (int k = 0; k < T; ++k)
            out[channel * LatitudeTerms::kSize + k] = cum[k] + radiance[channel] * (at.value[size_t(k)] - start[k]);
    }
}

}  // namespace sb
