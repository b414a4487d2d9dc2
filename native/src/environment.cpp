#include "environment.h"

#include <algorithm>
#include <cmath>

namespace sb {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Octant signs from the octant index used by the tables.
inline int octant_sy(int octant) { return (octant & 1) ? -1 : 1; }
inline int octant_sz(int octant) { return (octant & 2) ? -1 : 1; }

// The four geometric moment differences of an octant between two primitive evaluations.
inline void octant_factors(const Isoline& line, int sy, int sz, const LinePrimitives& p0, const LinePrimitives& p1,
                           double f[4]) {
    const double dA = p1.A - p0.A, dB = p1.B - p0.B;
    f[0] = p1.P - p0.P;
    f[1] = line.u * dA;
    f[2] = sy * dB;
    f[3] = sz * (line.w * dA - dB);
}

}  // namespace

void EquirectMap::sample(Vec3 d, double out[3]) const {
    const double len = length(d);
    const double azimuth = std::atan2(d.y, d.x);
    const double polar = std::acos(std::clamp(d.z / len, -1.0, 1.0));
    // Continuous pixel coordinates with pixel centres at integer + 1/2.
    const double col = (0.5 - azimuth / (2.0 * kPi)) * width_ - 0.5;
    const double row = (polar / kPi) * height_ - 0.5;
    const double c0 = std::floor(col), r0 = std::floor(row);
    const double fc = col - c0, fr = row - r0;
    out[0] = out[1] = out[2] = 0.0;
    for (int dr = 0; dr < 2; ++dr) {
        const int r = std::clamp(int(r0) + dr, 0, height_ - 1);
        const double wr = dr ? fr : 1.0 - fr;
        for (int dc = 0; dc < 2; ++dc) {
            int c = (int(c0) + dc) % width_;
            if (c < 0) c += width_;
            const double wgt = wr * (dc ? fc : 1.0 - fc);
            const float* px = rgb_ + 3 * (size_t(r) * width_ + c);
            for (int k = 0; k < 3; ++k) out[k] += wgt * px[k];
        }
    }
}

EnvironmentTable::EnvironmentTable(const IsolineTable& isolines, const Frame& frame, const EquirectMap& map,
                                   int map_width, ThreadPool& pool)
    : isolines_(isolines), cells_(std::max(4, isolines.K / 2)) {
    const int K = isolines.K, M = cells_;
    // Sub-samples per cell and axis: a cell spans about pi/K radians, a map pixel 2 pi / width.
    const int sub = std::clamp((map_width + K - 1) / K, 2, 32);

    cell_width_.resize(size_t(K));
    boundary_prims_.resize(size_t(K) * (M + 1));
    cumulative_.assign(size_t(K) * 4 * (M + 1) * kRadianceMoments, 0.0);
    radiance_.resize(size_t(K) * 4 * M * 3);

    pool.parallel_for(0, K, 1, [&](int64_t line_begin, int64_t line_end, int) {
    for (int i = int(line_begin); i < int(line_end); ++i) {
        const Isoline& line = isolines.lines[i];
        cell_width_[i] = line.w / M;
        for (int m = 0; m <= M; ++m)
            boundary_prims_[size_t(i) * (M + 1) + m] = line_primitives(line, std::min(line.w, m * cell_width_[i]));
        for (int octant = 0; octant < 4; ++octant) {
            const int sy = octant_sy(octant), sz = octant_sz(octant);
            const size_t base = size_t(i) * 4 + octant;
            double* cum = &cumulative_[base * (M + 1) * kRadianceMoments];
            for (int m = 0; m < M; ++m) {
                // Box-filtered radiance of the cell: sub x sub samples over the strip width and the
                // cell's share of each sub-isoline (scaled so samples stay inside the diamond).
                double sum[3] = {0, 0, 0};
                for (int a = 0; a < sub; ++a) {
                    const double u = line.u + ((a + 0.5) / sub - 0.5) * isolines.du;
                    const double w = 1.0 - std::fabs(u);
                    for (int b = 0; b < sub; ++b) {
                        const double t = (m + (b + 0.5) / sub) * cell_width_[i] * (w / line.w);
                        const Vec3 local = {u, sy * t, sz * (w - t)};
                        double rgb[3];
                        map.sample(frame.to_world(local), rgb);
                        for (int k = 0; k < 3; ++k) sum[k] += rgb[k];
                    }
                }
                float* cell = &radiance_[(base * M + m) * 3];
                for (int k = 0; k < 3; ++k) cell[k] = float(sum[k] / (sub * sub));
                double f[4];
                octant_factors(line, sy, sz, boundary_prims_[size_t(i) * (M + 1) + m],
                               boundary_prims_[size_t(i) * (M + 1) + m + 1], f);
                for (int c = 0; c < 3; ++c)
                    for (int k = 0; k < 4; ++k)
                        cum[(m + 1) * kRadianceMoments + 4 * c + k] = cum[m * kRadianceMoments + 4 * c + k] + cell[c] * f[k];
            }
        }
    }
    });
}

void EnvironmentTable::cumulative(int line, int octant, double t, const LinePrimitives& at,
                                  double out[kRadianceMoments]) const {
    const int M = cells_;
    if (t >= isolines_.lines[line].w) {
        // The whole octant: the last table entry (the common case of an unoccluded stretch).
        const double* end = &cumulative_[((size_t(line) * 4 + octant) * (M + 1) + M) * kRadianceMoments];
        for (int k = 0; k < kRadianceMoments; ++k) out[k] = end[k];
        return;
    }
    const int m = std::clamp(int(t / cell_width_[line]), 0, M - 1);
    const size_t base = size_t(line) * 4 + octant;
    const double* cum = &cumulative_[(base * (M + 1) + m) * kRadianceMoments];
    const float* cell = &radiance_[(base * M + m) * 3];
    double f[4];
    octant_factors(isolines_.lines[line], octant_sy(octant), octant_sz(octant),
                   boundary_prims_[size_t(line) * (M + 1) + m], at, f);
    for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 4; ++k) out[4 * c + k] = cum[4 * c + k] + cell[c] * f[k];
}

void EnvironmentTable::add_octant_radiance(int line, int octant, double t0, const LinePrimitives& at0, double t1,
                                           const LinePrimitives& at1, double weight,
                                           double out[kRadianceMoments]) const {
    double c0[kRadianceMoments] = {}, c1[kRadianceMoments];
    if (t0 > 0.0) cumulative(line, octant, t0, at0, c0);  // the table starts at zero
    cumulative(line, octant, t1, at1, c1);
    for (int k = 0; k < kRadianceMoments; ++k) out[k] += weight * (c1[k] - c0[k]);
}

}  // namespace sb
