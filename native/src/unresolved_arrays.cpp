#include "unresolved_arrays.h"

#include <cmath>

#include "simd.h"

namespace sb {
namespace {

// Unit roundoff of single precision.
constexpr float kRound = 1.0f / 16777216.0f;

// Bound on the error of a single-precision plane value or horizon distance, per unit of the
// magnitudes it adds (coefficients, offsets and box all rounded once, then about four operations:
// some ten roundings, tripled).
constexpr float kBound = 32.0f * kRound;

// Side of a plane over the box, or 0 where it may pass through it or rounding could decide (see
// resolve_over_box).
SB_INLINE float side_of(float nx, float ny, float nz, float w, const float c[3], const float h[3], float c_norm,
                        float fixed) {
    const float value = nx * c[0] + ny * c[1] + nz * c[2] + w;
    const float reach = std::fabs(nx) * h[0] + std::fabs(ny) * h[1] + std::fabs(nz) * h[2];
    const float limit = reach + kBound * (std::fabs(w) + c_norm + reach) + fixed;
    return value > limit ? 1.0f : (value < -limit ? -1.0f : 0.0f);
}

// 1 where the end point x (minus the origin) lies below every point's tangent plane, with room
// for rounding; else 0.
SB_INLINE float below_of(float x, float y, float z, const float c[3], const float m[3], float spread, float reach,
                         float c_norm, float fixed) {
    const float dx = x - c[0], dy = y - c[1], dz = z - c[2];
    const float d1 = std::fabs(dx) + std::fabs(dy) + std::fabs(dz);
    const float height = m[0] * dx + m[1] * dy + m[2] * dz + reach + spread * d1;
    const float error = kBound * (std::fabs(x) + std::fabs(y) + std::fabs(z) + c_norm + reach + spread * d1) + fixed;
    return height < -error ? 1.0f : 0.0f;
}

// Written without branches (selects of values only), so that the loop vectorises.
SB_INLINE
void classify_kernel(size_t count, const float* const p1[4], const float* const p2[4], const float* const ea[3],
                     const float* const eb[3], const float* __restrict sigma1, const float* __restrict sigma2,
                     const float c[3], const float h[3], float c_norm, float fixed, float cull, const float m[3],
                     float spread, float reach, float* __restrict codes) {
    const float* __restrict n1x = p1[0], * __restrict n1y = p1[1], * __restrict n1z = p1[2], * __restrict w1 = p1[3];
    const float* __restrict n2x = p2[0], * __restrict n2y = p2[1], * __restrict n2z = p2[2], * __restrict w2 = p2[3];
    const float* __restrict ax = ea[0], * __restrict ay = ea[1], * __restrict az = ea[2];
    const float* __restrict bx = eb[0], * __restrict by = eb[1], * __restrict bz = eb[2];
    for (size_t i = 0; i < count; ++i) {
        const float side1 = side_of(n1x[i], n1y[i], n1z[i], w1[i], c, h, c_norm, fixed);
        const float plane2_side = side_of(n2x[i], n2y[i], n2z[i], w2[i], c, h, c_norm, fixed);
        const float side2 = sigma2[i] == 0.0f ? 1.0f : plane2_side;  // a boundary edge has no plane2
        const float change = -(sigma1[i] * side1 + sigma2[i] * side2);
        const float below = cull * below_of(ax[i], ay[i], az[i], c, m, spread, reach, c_norm, fixed) *
                            below_of(bx[i], by[i], bz[i], c, m, spread, reach, c_norm, fixed);
        const float kept = side1 * side2 == 0.0f ? float(kStillUnresolved) : change;
        codes[i] = below != 0.0f ? 0.0f : kept;
    }
}

// Side of a plane at the point (offset d from the origin), or 0 where rounding could decide.
SB_INLINE float plane_side(float nx, float ny, float nz, float w, const float d[3], float margin) {
    const float value = nx * d[0] + ny * d[1] + nz * d[2] + w;
    return value > margin ? 1.0f : (value < -margin ? -1.0f : 0.0f);
}

SB_INLINE
size_t changes_kernel(size_t count, const float* const plane1[4], const float* const plane2[4],
                      const float* __restrict sigma1, const float* __restrict sigma2, const float d[3], float margin,
                      int8_t* __restrict changes) {
    const float* __restrict a0 = plane1[0], * __restrict a1 = plane1[1], * __restrict a2 = plane1[2];
    const float* __restrict a3 = plane1[3];
    const float* __restrict b0 = plane2[0], * __restrict b1 = plane2[1], * __restrict b2 = plane2[2];
    const float* __restrict b3 = plane2[3];
    size_t unsure = 0;
    for (size_t i = 0; i < count; ++i) {
        const float side1 = plane_side(a0[i], a1[i], a2[i], a3[i], d, margin);
        const float plane2_side = plane_side(b0[i], b1[i], b2[i], b3[i], d, margin);
        const float side2 = sigma2[i] == 0.0f ? 1.0f : plane2_side;  // a boundary edge has no plane2
        const bool sure = side1 * side2 != 0.0f;
        const float change = -(sigma1[i] * side1 + sigma2[i] * side2);
        changes[i] = sure ? int8_t(change) : kUnsureChange;
        unsure += sure ? 0 : 1;
    }
    return unsure;
}

}  // namespace

size_t changes_at_point(size_t count, const float* const plane1[4], const float* const plane2[4],
                        const float* sigma1, const float* sigma2, Vec3 origin, float largest_offset, Vec3 p,
                        int8_t* changes) {
    if (count == 0) return 0;
    const Vec3 d = p - origin;
    const float d_f[3] = {float(d.x), float(d.y), float(d.z)};
    const float d_norm = std::fabs(d_f[0]) + std::fabs(d_f[1]) + std::fabs(d_f[2]);
    // The single-precision value (coefficients, offset and point each rounded once, then four
    // operations) is within 8 roundings of |w| + |d|_1 of the exact one: the margin is four times
    // that for the largest |w|, plus what the exact test's own rounding and the offsets' rounding
    // in double precision need (a few 1e-16 of |p|_1 + |origin|_1 + |w|).
    const float fixed = round_up_to_float(4e-12 * (std::fabs(p.x) + std::fabs(p.y) + std::fabs(p.z) + std::fabs(origin.x) +
                                          std::fabs(origin.y) + std::fabs(origin.z) + 2.0));
    const float margin = kBound * (largest_offset + d_norm) * 1.001f + fixed;
    return simd::dispatch<changes_kernel>(count, plane1, plane2, sigma1, sigma2, d_f, margin, changes);
}

void UnresolvedArrays::reset(Vec3 new_origin) {
    origin = new_origin;
    largest_offset = 0;
    largest_end_norm = 0;
    for (int k = 0; k < 4; ++k) {
        plane1[k].clear();
        plane2[k].clear();
    }
    for (int k = 0; k < 3; ++k) {
        a[k].clear();
        b[k].clear();
    }
    sigma1.clear();
    sigma2.clear();
}

void UnresolvedArrays::resize(size_t count) {
    for (int k = 0; k < 4; ++k) {
        plane1[k].resize(count);
        plane2[k].resize(count);
    }
    for (int k = 0; k < 3; ++k) {
        a[k].resize(count);
        b[k].resize(count);
    }
    sigma1.resize(count);
    sigma2.resize(count);
}

void UnresolvedArrays::set(size_t index, const Vec4& face_plane1, const Vec4& face_plane2, int face_sigma1,
                           int face_sigma2, Vec3 end_a, Vec3 end_b) {
    const Vec4* planes[2] = {&face_plane1, &face_plane2};
    std::vector<float>* targets[2] = {plane1, plane2};
    for (int j = 0; j < 2; ++j) {
        const Vec4& f = *planes[j];
        targets[j][0][index] = float(f.x);
        targets[j][1][index] = float(f.y);
        targets[j][2][index] = float(f.z);
        targets[j][3][index] = float(f.w + (f.x * origin.x + f.y * origin.y + f.z * origin.z));
        largest_offset = std::fmax(largest_offset, std::fabs(targets[j][3][index]));
    }
    const Vec3 da = end_a - origin, db = end_b - origin;
    for (int k = 0; k < 3; ++k) {
        a[k][index] = float(da[k]);
        b[k][index] = float(db[k]);
    }
    largest_end_norm = std::fmax(largest_end_norm, std::fabs(a[0][index]) + std::fabs(a[1][index]) + std::fabs(a[2][index]));
    largest_end_norm = std::fmax(largest_end_norm, std::fabs(b[0][index]) + std::fabs(b[1][index]) + std::fabs(b[2][index]));
    sigma1[index] = float(face_sigma1);
    sigma2[index] = float(face_sigma2);
}

void UnresolvedArrays::assign_picked(const UnresolvedArrays& other, const std::vector<uint32_t>& picked) {
    origin = other.origin;
    largest_offset = other.largest_offset;
    largest_end_norm = other.largest_end_norm;
    const size_t count = picked.size();
    auto gather = [&](const std::vector<float>& from, std::vector<float>& to) {
        to.resize(count);
        const float* source = from.data();
        float* target = to.data();
        for (size_t k = 0; k < count; ++k) target[k] = source[picked[k]];
    };
    for (int k = 0; k < 4; ++k) {
        gather(other.plane1[k], plane1[k]);
        gather(other.plane2[k], plane2[k]);
    }
    for (int k = 0; k < 3; ++k) {
        gather(other.a[k], a[k]);
        gather(other.b[k], b[k]);
    }
    gather(other.sigma1, sigma1);
    gather(other.sigma2, sigma2);
}

void resolve_over_box(const UnresolvedArrays& edges, const ArraysBox& box, std::vector<float>& codes) {
    const size_t count = edges.size();
    codes.resize(count);
    if (count == 0) return;
    const Vec3 centre = box.centre - edges.origin;
    const float c[3] = {float(centre.x), float(centre.y), float(centre.z)};
    const float h[3] = {round_up_to_float(box.half_extent.x), round_up_to_float(box.half_extent.y), round_up_to_float(box.half_extent.z)};
    const float c_norm = std::fabs(c[0]) + std::fabs(c[1]) + std::fabs(c[2]) + h[0] + h[1] + h[2];
    // The exact tests' own margins (1e-12 of the magnitudes, in absolute coordinates) and the
    // rounding of the origin's offset, with room to spare.
    const Vec3 o = edges.origin, bc = box.centre, bh = box.half_extent;
    const double absolute = std::fabs(o.x) + std::fabs(o.y) + std::fabs(o.z) + std::fabs(bc.x) + std::fabs(bc.y) +
                            std::fabs(bc.z) + bh.x + bh.y + bh.z + 2.0;
    const float fixed = round_up_to_float(4e-12 * absolute);
    const float m[3] = {float(box.mean_normal.x), float(box.mean_normal.y), float(box.mean_normal.z)};
    const float spread = box.cull_below ? round_up_to_float(box.normal_spread) : 0.0f;
    const float reach = box.cull_below ? round_up_to_float(box.below_reach) : 0.0f;
    const float* p1[4] = {edges.plane1[0].data(), edges.plane1[1].data(), edges.plane1[2].data(),
                          edges.plane1[3].data()};
    const float* p2[4] = {edges.plane2[0].data(), edges.plane2[1].data(), edges.plane2[2].data(),
                          edges.plane2[3].data()};
    const float* ea[3] = {edges.a[0].data(), edges.a[1].data(), edges.a[2].data()};
    const float* eb[3] = {edges.b[0].data(), edges.b[1].data(), edges.b[2].data()};
    simd::dispatch<classify_kernel>(count, p1, p2, ea, eb, edges.sigma1.data(), edges.sigma2.data(), c, h, c_norm,
                                    fixed, box.cull_below ? 1.0f : 0.0f, m, spread, reach, codes.data());
}

}  // namespace sb
