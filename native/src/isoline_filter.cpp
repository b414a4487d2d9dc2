#include "isoline_filter.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>

#include "simd.h"

#ifdef SB_AVX2_DISPATCH
#include <immintrin.h>
#endif

namespace sb {
namespace {

// Unit roundoff of single precision.
constexpr float kRound = 1.0f / 16777216.0f;

// Bound on the error of a coordinate of frame * (a - p) computed in single precision from the
// rounded offsets, per unit of |a - centre|_1 + |p - centre|_1: about 7 roundings, doubled.
constexpr float kCoordinateError = 16.0f * kRound;

// Single-precision minimum and maximum (vec.h's are double precision).
SB_INLINE float min_f(float a, float b) { return b < a ? b : a; }
SB_INLINE float max_f(float a, float b) { return a < b ? b : a; }

// Classifies end points, seen from the point (single-precision frame coordinates of a - p and the
// bound on their error), into one code: whether each is safely off the planes y = 0 and z = 0 and
// on which side, and in which strip between isolines its octahedral u lies:
//   bits 0-1: z side, 2-3: y side (1 negative, 2 positive, 0 too close to tell);
//   bit 4: the strip is sure; bits 5-: the strip, floor of s = (u + 1) K / 2 + 1/2 (isoline i
//   sits at s = i + 1).
// Two end points with equal codes, sure and off both planes lie in one octant row and one strip.
constexpr uint32_t kSideMask = 3, kNegative = 1, kPositive = 2, kStripSure = 16;

SB_INLINE
void classify_end_points(size_t count, const float* __restrict px, const float* __restrict py,
                         const float* __restrict pz, const float rows[9], const float offset[3], float error,
                         float half_k, float strip_rounding, uint32_t* __restrict codes) {
    const float r00 = rows[0], r01 = rows[1], r02 = rows[2], r10 = rows[3], r11 = rows[4], r12 = rows[5];
    const float r20 = rows[6], r21 = rows[7], r22 = rows[8];
    const float dx = offset[0], dy = offset[1], dz = offset[2];
    // |u~ - u| <= 4 E / norm + 4 roundings (see the header; u = x * (1 / norm) rounds twice): in
    // units of s, a margin of (4 E / norm) K / 2 plus what does not depend on the end point.
    const float error_in_s = 4.0f * error * half_k;
    const float fixed_margin = 5.0f * kRound * half_k + strip_rounding;
    for (size_t i = 0; i < count; ++i) {
        const float x = r00 * px[i] + r01 * py[i] + r02 * pz[i] - dx;
        const float y = r10 * px[i] + r11 * py[i] + r12 * pz[i] - dy;
        const float z = r20 * px[i] + r21 * py[i] + r22 * pz[i] - dz;
        const uint32_t y_side = (y > error ? kPositive : 0u) | (y < -error ? kNegative : 0u);
        const uint32_t z_side = (z > error ? kPositive : 0u) | (z < -error ? kNegative : 0u);
        // Near the point the margin grows without bound (and at it becomes infinite), so an end
        // point there is never sure. |u~| may pass 1 by a rounding; s stays within [0, K + 1).
        const float inverse_norm = 1.0f / max_f(std::fabs(x) + std::fabs(y) + std::fabs(z), 1e-30f);
        const float margin = error_in_s * inverse_norm + fixed_margin;
        const float s = (x * inverse_norm + 1.0f) * half_k + 0.5f;
        const int strip = int(s);  // s > 0, so truncation is the floor
        const float fraction = s - float(strip);
        const bool sure = (fraction > margin) & (fraction < 1.0f - margin);
        codes[i] = (uint32_t(strip) << 5) | (sure ? kStripSure : 0u) | (y_side << 2) | z_side;
    }
}

// Flags the edges the exact projection must see, from their end points' codes.
SB_INLINE
void flag_edges(size_t count, const uint32_t* __restrict code_a, const uint32_t* __restrict code_b, bool tangent,
                uint8_t* __restrict flags) {
    // Quiet: both ends in one strip and octant row, and above the horizon in the tangent frame.
    const uint32_t wanted_z = tangent ? kPositive : 0u;
    for (size_t i = 0; i < count; ++i) {
        const uint32_t a = code_a[i], b = code_b[i];
        const uint32_t z = a & kSideMask, y = (a >> 2) & kSideMask;
        const bool quiet = (a == b) & ((a & kStripSure) != 0) & (y != 0) & (z != 0) & ((wanted_z == 0) | (z == wanted_z));
        // Wholly below the horizon (tangent frame): the exact projection drops it.
        const bool below = tangent & (z == kNegative) & ((b & kSideMask) == kNegative);
        flags[i] = uint8_t(!(quiet | below));
    }
}

// Eight bytes, the first in the lowest bits (whatever the machine's byte order).
SB_INLINE uint64_t load_word(const uint8_t* bytes) {
    uint64_t word;
    std::memcpy(&word, bytes, sizeof word);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
    word = __builtin_bswap64(word);
#endif
    return word;
}

// Whether any of the word's bytes equals `value`.
SB_INLINE bool has_byte(uint64_t word, uint8_t value) {
    constexpr uint64_t kLow7 = 0x7f7f7f7f7f7f7f7full, kHigh = 0x8080808080808080ull;
    const uint64_t x = word ^ (0x0101010101010101ull * value);  // zero bytes where equal
    return (~((((x & kLow7) + kLow7) | x)) & kHigh) != 0;
}

// The positions j < count with changes[j] != 0 and (without `quiet`, or) quiet[j] == 0, written to
// `out` (room for count + 8) in order; returns how many, and counts the nonzero changes.
size_t contour_positions_scalar(const int8_t* __restrict changes, const uint8_t* __restrict quiet, size_t count,
                                uint32_t* __restrict out, size_t& contours) {
    size_t kept = 0, nonzero = 0;
    for (size_t j = 0; j < count; ++j) {
        const bool contour = changes[j] != 0;
        nonzero += contour;
        out[kept] = uint32_t(j);
        kept += contour & !(quiet && quiet[j] != 0);
    }
    contours = nonzero;
    return kept;
}

#ifdef SB_AVX2_DISPATCH
// Lane indices of the set bits of each 8-bit mask, in order (for a permutation that packs them).
constexpr std::array<std::array<uint32_t, 8>, 256> make_pack_table() {
    std::array<std::array<uint32_t, 8>, 256> table{};
    for (uint32_t mask = 0; mask < 256; ++mask) {
        uint32_t k = 0;
        for (uint32_t lane = 0; lane < 8; ++lane)
            if (mask & (1u << lane)) table[mask][k++] = lane;
    }
    return table;
}
alignas(32) constexpr std::array<std::array<uint32_t, 8>, 256> kPackTable = make_pack_table();

// contour_positions_scalar() eight bytes at a time: a compare, a mask and a permutation that packs
// the kept positions, where the scalar loop spends a dependent step on each.
SB_TARGET_AVX2 size_t contour_positions_avx2(const int8_t* changes, const uint8_t* quiet,
                                                                      size_t count, uint32_t* out, size_t& contours) {
    const __m256i lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m128i zero = _mm_setzero_si128();
    size_t kept = 0, nonzero = 0, j = 0;
    for (; j + 8 <= count; j += 8) {
        const __m128i c = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(changes + j));
        const unsigned contour = ~unsigned(_mm_movemask_epi8(_mm_cmpeq_epi8(c, zero))) & 0xffu;
        nonzero += unsigned(_mm_popcnt_u32(contour));
        unsigned keep = contour;
        if (quiet) {
            const __m128i q = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(quiet + j));
            keep &= unsigned(_mm_movemask_epi8(_mm_cmpeq_epi8(q, zero))) & 0xffu;
        }
        const __m256i pack = _mm256_load_si256(reinterpret_cast<const __m256i*>(kPackTable[keep].data()));
        const __m256i positions = _mm256_add_epi32(_mm256_set1_epi32(int(j)), _mm256_permutevar8x32_epi32(lanes, pack));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + kept), positions);
        kept += unsigned(_mm_popcnt_u32(keep));
    }
    size_t tail_contours = 0;
    const size_t tail = contour_positions_scalar(changes + j, quiet ? quiet + j : nullptr, count - j, out + kept,
                                                 tail_contours);
    for (size_t k = 0; k < tail; ++k) out[kept + k] += uint32_t(j);
    contours = nonzero + tail_contours;
    return kept + tail;
}
#endif

size_t contour_positions(const int8_t* changes, const uint8_t* quiet, size_t count, uint32_t* out, size_t& contours) {
#ifdef SB_AVX2_DISPATCH
    if (simd::cpu_has_avx2()) return contour_positions_avx2(changes, quiet, count, out, contours);
#endif
    return contour_positions_scalar(changes, quiet, count, out, contours);
}

// Indices of the nonzero flags, in order: `indices` resized to how many there are.
void indices_of_flags(const uint8_t* flags, size_t count, std::vector<uint32_t>& indices) {
    indices.resize(count + 8);
    size_t nonzero = 0;
    indices.resize(contour_positions(reinterpret_cast<const int8_t*>(flags), nullptr, count, indices.data(), nonzero));
}

// The end points (every a, then every b, of `from_count` edges) of the edges `picked`, in that
// order and the same layout.
void gather_end_points(const std::vector<float>* const from[3], size_t from_count, const std::vector<uint32_t>& picked,
                       std::vector<float>* const to[3]) {
    const size_t count = picked.size();
    for (int c = 0; c < 3; ++c) {
        const float* source = from[c]->data();
        to[c]->resize(2 * count);
        float* target = to[c]->data();
        for (size_t k = 0; k < count; ++k) {
            target[k] = source[picked[k]];
            target[count + k] = source[from_count + picked[k]];
        }
    }
}

// The same from separate arrays of a and b, where edge j sits at map[j] (map null: at j).
void gather_end_points(const std::vector<float>* const from_a, const std::vector<float>* const from_b,
                       const uint32_t* map, const std::vector<uint32_t>& picked, std::vector<float>* const to[3]) {
    const size_t count = picked.size();
    for (int c = 0; c < 3; ++c) {
        const float* source_a = from_a[c].data();
        const float* source_b = from_b[c].data();
        to[c]->resize(2 * count);
        float* target = to[c]->data();
        for (size_t k = 0; k < count; ++k) {
            const size_t at = map ? map[picked[k]] : picked[k];
            target[k] = source_a[at];
            target[count + k] = source_b[at];
        }
    }
}

// Copies of the values at `picked` (positions among the candidates; in `from` at map[j], or j).
void gather_values(const std::vector<float>& from, const uint32_t* map, const uint32_t* picked, size_t count,
                   std::vector<float>& to) {
    to.resize(count);
    const float* source = from.data();
    float* target = to.data();
    if (map) {
        if (picked) for (size_t k = 0; k < count; ++k) target[k] = source[map[picked[k]]];
        else for (size_t k = 0; k < count; ++k) target[k] = source[map[k]];
    } else {
        if (picked) for (size_t k = 0; k < count; ++k) target[k] = source[picked[k]];
        else std::copy(source, source + count, target);
    }
}

}  // namespace

void IsolineFilter::assign(const ContourCandidates& candidates) {
    candidates_ = &candidates;
    // Refined candidates leave their unresolved edges in the parent's arrays (most are never
    // refined again): the filter reads them there rather than copying them all.
    source_ = candidates.parent_arrays ? candidates.parent_arrays : &candidates.arrays;
    map_ = candidates.parent_arrays ? candidates.picked.data() : nullptr;
    all_planes_ready_ = false;
    centre_ = source_->origin;
    left_out_ = false;
    const size_t resolved = candidates.resolved.size(), unresolved = candidates.unresolved.size();
    float reach = 0;
    // The resolved edges' end points relative to the centre in single precision: every a, then every b.
    for (auto* v : {&x_, &y_, &z_}) v->resize(2 * resolved);
    for (size_t i = 0; i < resolved; ++i) {
        const ContourEdge& edge = *candidates.resolved[i];
        for (size_t end = 0; end < 2; ++end) {
            const Vec3 v = (end == 0 ? edge.a : edge.b) - centre_;
            const size_t k = end * resolved + i;
            x_[k] = float(v.x), y_[k] = float(v.y), z_[k] = float(v.z);
            reach = max_f(reach, std::fabs(x_[k]) + std::fabs(y_[k]) + std::fabs(z_[k]));
        }
    }
    // The unresolved ones' are the arrays' (rounded from the same differences), within their bound.
    if (unresolved != 0) reach = max_f(reach, source_->largest_end_norm);
    end_point_reach_ = reach * (1.0f + 4.0f * kRound);
}

void IsolineFilter::gather_planes(const UnresolvedArrays& arrays, const uint32_t* picked, size_t count,
                                  Planes& to) const {
    for (int k = 0; k < 4; ++k) {
        gather_values(arrays.plane1[k], map_, picked, count, to.plane1[k]);
        gather_values(arrays.plane2[k], map_, picked, count, to.plane2[k]);
    }
    gather_values(arrays.sigma1, map_, picked, count, to.sigma1);
    gather_values(arrays.sigma2, map_, picked, count, to.sigma2);
}

namespace {

SB_INLINE float distance_from_zero(float lo, float hi) { return lo > 0 ? lo : (hi < 0 ? -hi : 0.0f); }

// Classifies end points as classify_end_points() does, but for every point whose frame offset
// from the centre lies in [offset_lo, offset_hi]: a code that classify_end_points() is sure to
// give the end point at each of them (with their error bound, at most `error`), or one that is
// not sure. Exact coordinates at those points lie in [X - offset_hi, X - offset_lo] (X: the end
// point in the frame, here within 2 error of the exact value); a side is sure where they stay 3
// error off the plane, the strip where s stays 3 margins inside it (select()'s value is within
// one margin of the exact one, which must be more than one margin inside the strip).
SB_INLINE
void classify_over_box(size_t count, const float* __restrict px, const float* __restrict py,
                       const float* __restrict pz, const float rows[9], const float offset_lo[3],
                       const float offset_hi[3], float error, float half_k, float fixed_margin,
                       uint32_t* __restrict codes) {
    const float r00 = rows[0], r01 = rows[1], r02 = rows[2], r10 = rows[3], r11 = rows[4], r12 = rows[5];
    const float r20 = rows[6], r21 = rows[7], r22 = rows[8];
    const float box_error = 2.0f * error, side = 3.0f * error;
    for (size_t i = 0; i < count; ++i) {
        const float x = r00 * px[i] + r01 * py[i] + r02 * pz[i];
        const float y = r10 * px[i] + r11 * py[i] + r12 * pz[i];
        const float z = r20 * px[i] + r21 * py[i] + r22 * pz[i];
        const float x_lo = x - offset_hi[0] - box_error, x_hi = x - offset_lo[0] + box_error;
        const float y_lo = y - offset_hi[1] - box_error, y_hi = y - offset_lo[1] + box_error;
        const float z_lo = z - offset_hi[2] - box_error, z_hi = z - offset_lo[2] + box_error;
        const uint32_t y_side = (y_lo >= side ? kPositive : 0u) | (y_hi <= -side ? kNegative : 0u);
        const uint32_t z_side = (z_lo >= side ? kPositive : 0u) | (z_hi <= -side ? kNegative : 0u);
        const float m_min = distance_from_zero(y_lo, y_hi) + distance_from_zero(z_lo, z_hi);
        const float n_min = distance_from_zero(x_lo, x_hi) + m_min;
        const float m_max = max_f(std::fabs(y_lo), std::fabs(y_hi)) + max_f(std::fabs(z_lo), std::fabs(z_hi));
        // u = x / (|x| + m) grows with x; it falls with m where x > 0 and grows with it where x < 0.
        const float u_lo = x_lo / max_f(std::fabs(x_lo) + (x_lo > 0 ? m_max : m_min), 1e-30f);
        const float u_hi = x_hi / max_f(std::fabs(x_hi) + (x_hi > 0 ? m_min : m_max), 1e-30f);
        const float margin = 4.0f * error * half_k / max_f(n_min - side, 1e-30f) * 1.001f + fixed_margin;
        const float s_lo = (u_lo + 1.0f) * half_k + 0.5f - 3.0f * margin;
        const float s_hi = (u_hi + 1.0f) * half_k + 0.5f + 3.0f * margin;
        const int strip = int(max_f(s_lo, 0.0f));
        const bool sure = (n_min > 8.0f * error) & (s_lo > 0.0f) & (s_hi < float(strip + 1));
        codes[i] = (uint32_t(strip) << 5) | (sure ? kStripSure : 0u) | (y_side << 2) | z_side;
    }
}

bool same_frame(const Frame& a, const Frame& b) {
    return a.row0.x == b.row0.x && a.row0.y == b.row0.y && a.row0.z == b.row0.z && a.row1.x == b.row1.x &&
           a.row1.y == b.row1.y && a.row1.z == b.row1.z && a.row2.x == b.row2.x && a.row2.y == b.row2.y &&
           a.row2.z == b.row2.z;
}

}  // namespace

void IsolineFilter::leave_out_quiet(const Frame& frame, bool tangent, const IsolineTable& isolines, Vec3 offset_lo,
                                    Vec3 offset_hi, double offset_norm) {
    const ContourCandidates& candidates = *candidates_;
    const size_t resolved = candidates.resolved.size(), unresolved = candidates.unresolved.size();
    const float rows[9] = {float(frame.row0.x), float(frame.row0.y), float(frame.row0.z),
                           float(frame.row1.x), float(frame.row1.y), float(frame.row1.z),
                           float(frame.row2.x), float(frame.row2.y), float(frame.row2.z)};
    // The offsets' box widened by their rounding to single precision.
    const float widen = float(offset_norm) * 4.0f * kRound;
    const float lo[3] = {float(offset_lo.x) - widen, float(offset_lo.y) - widen, float(offset_lo.z) - widen};
    const float hi[3] = {float(offset_hi.x) + widen, float(offset_hi.y) + widen, float(offset_hi.z) + widen};
    // select()'s error bound at its largest over the points (its own is computed in single
    // precision from a norm rounded up; 1.001 covers those roundings).
    const float half_k = 0.5f * float(isolines.K);
    const float error = kCoordinateError * (end_point_reach_ + float(offset_norm) * 1.001f) * 1.001f;
    // select()'s fixed margin, plus the rounding of s's bounds here.
    const float fixed_margin = 5.0f * kRound * half_k + 8.0f * kRound * (float(isolines.K) + 2.0f);
    codes_.resize(2 * (resolved + unresolved));
    flags_.resize(resolved + unresolved);
    uint32_t* resolved_codes = codes_.data();
    uint32_t* unresolved_codes = codes_.data() + 2 * resolved;
    simd::dispatch<classify_over_box>(2 * resolved, x_.data(), y_.data(), z_.data(), rows, lo, hi, error, half_k,
                                      fixed_margin, resolved_codes);
    const UnresolvedArrays& arrays = *source_;
    const float* ends[6];
    for (int k = 0; k < 3; ++k) {
        if (map_) {
            gather_values(arrays.a[k], map_, nullptr, unresolved, box_ends_[k]);
            gather_values(arrays.b[k], map_, nullptr, unresolved, box_ends_[3 + k]);
            ends[k] = box_ends_[k].data(), ends[3 + k] = box_ends_[3 + k].data();
        } else {
            ends[k] = arrays.a[k].data(), ends[3 + k] = arrays.b[k].data();
        }
    }
    simd::dispatch<classify_over_box>(unresolved, ends[0], ends[1], ends[2], rows, lo, hi, error, half_k,
                                      fixed_margin, unresolved_codes);
    simd::dispatch<classify_over_box>(unresolved, ends[3], ends[4], ends[5], rows, lo, hi, error, half_k,
                                      fixed_margin, unresolved_codes + unresolved);
    // flag_edges() on these codes: 0 where the edge is quiet at every point.
    simd::dispatch<flag_edges>(resolved, resolved_codes, resolved_codes + resolved, tangent, flags_.data());
    simd::dispatch<flag_edges>(unresolved, unresolved_codes, unresolved_codes + unresolved, tangent,
                               flags_.data() + resolved);
    indices_of_flags(flags_.data(), resolved, kept_resolved_);
    const std::vector<float>* const all[3] = {&x_, &y_, &z_};
    std::vector<float>* const kept[3] = {&kept_x_, &kept_y_, &kept_z_};
    gather_end_points(all, resolved, kept_resolved_, kept);
    quiet_unresolved_.resize(unresolved);
    for (size_t j = 0; j < unresolved; ++j) quiet_unresolved_[j] = uint8_t(flags_[resolved + j] == 0);
    // The planes of those not left out, for select() to test only them.
    indices_of_flags(flags_.data() + resolved, unresolved, kept_unresolved_);
    gather_planes(arrays, kept_unresolved_.data(), kept_unresolved_.size(), kept_planes_);
    left_out_ = true;
    left_out_frame_ = frame;
    left_out_tangent_ = tangent;
    left_out_k_ = isolines.K;
}

size_t IsolineFilter::select(Vec3 p, const Frame& frame, bool tangent, const IsolineTable& isolines, bool every_piece,
                             bool count_contours, std::vector<ContourEdge>& out) {
    const ContourCandidates& candidates = *candidates_;
    const size_t resolved = candidates.resolved.size(), unresolved = candidates.unresolved.size();
    // The candidates left out as quiet at every point of this frame, K and offset (leave_out_quiet).
    const bool leave_out = left_out_ && !every_piece && tangent == left_out_tangent_ && isolines.K == left_out_k_ &&
                           same_frame(frame, left_out_frame_);
    // The unresolved edges that are contour edges of p (most are not: the two planes of an edge
    // that pass through the box usually give p the same side): only those not left out, unless
    // every contour edge is to be counted.
    const bool only_kept = leave_out && !count_contours;
    const UnresolvedArrays& arrays = *source_;
    const size_t tested = only_kept ? kept_unresolved_.size() : unresolved;
    if (!only_kept && map_ && !all_planes_ready_) {
        // Every unresolved edge's planes, gathered from the parent's arrays once for the points.
        gather_planes(arrays, nullptr, unresolved, all_planes_);
        all_planes_ready_ = true;
    }
    const Planes* planes = only_kept ? &kept_planes_ : (map_ ? &all_planes_ : nullptr);
    const std::vector<float>* planes1 = planes ? planes->plane1 : arrays.plane1;
    const std::vector<float>* planes2 = planes ? planes->plane2 : arrays.plane2;
    const float* plane1[4] = {planes1[0].data(), planes1[1].data(), planes1[2].data(), planes1[3].data()};
    const float* plane2[4] = {planes2[0].data(), planes2[1].data(), planes2[2].data(), planes2[3].data()};
    const float* sigma1 = planes ? planes->sigma1.data() : arrays.sigma1.data();
    const float* sigma2 = planes ? planes->sigma2.data() : arrays.sigma2.data();
    changes_.resize(tested);
    const size_t unsure = changes_at_point(tested, plane1, plane2, sigma1, sigma2, arrays.origin,
                                           arrays.largest_offset, p, changes_.data());
    // Those single precision could not tell, exactly (few, but at nearly every point of a flat
    // patch: its own faces' planes), found eight bytes at a time.
    if (unsure != 0) {
        const uint8_t* bytes = reinterpret_cast<const uint8_t*>(changes_.data());
        for (size_t w = 0; w < tested; w += 8) {
            if (w + 8 <= tested && !has_byte(load_word(bytes + w), uint8_t(kUnsureChange))) continue;
            for (size_t j = w; j < w + 8 && j < tested; ++j)
                if (changes_[j] == kUnsureChange)
                    changes_[j] = int8_t(depth_change_at(*candidates.unresolved[only_kept ? kept_unresolved_[j] : j], p));
        }
    }
    // The contour edges among them, less those left out as quiet.
    const bool skip_quiet = leave_out && !only_kept;
    size_t unresolved_contours = 0;
    active_.resize(tested + 8);
    active_.resize(contour_positions(changes_.data(), skip_quiet ? quiet_unresolved_.data() : nullptr, tested,
                                     active_.data(), unresolved_contours));
    // From positions among those tested to indices among the unresolved edges, with their changes.
    active_changes_.resize(active_.size());
    for (size_t k = 0; k < active_.size(); ++k) {
        active_changes_[k] = changes_[active_[k]];
        if (only_kept) active_[k] = kept_unresolved_[active_[k]];
    }
    const size_t active = active_.size();
    const size_t filtered = leave_out ? kept_resolved_.size() : resolved;
    const float* resolved_x = leave_out ? kept_x_.data() : x_.data();
    const float* resolved_y = leave_out ? kept_y_.data() : y_.data();
    const float* resolved_z = leave_out ? kept_z_.data() : z_.data();
    // Their end points beside the resolved edges' (every a, then every b).
    std::vector<float>* const active_ends[3] = {&active_x_, &active_y_, &active_z_};
    gather_end_points(arrays.a, arrays.b, map_, active_, active_ends);
    const size_t count = filtered + active;
    flags_.resize(count);
    if (every_piece) {
        std::fill(flags_.begin(), flags_.end(), uint8_t(1));
    } else {
        const Vec3 d = p - centre_;
        const Vec3 offset = frame.to_local(d);
        const float offset_f[3] = {float(offset.x), float(offset.y), float(offset.z)};
        const float offset_norm = float(std::fabs(d.x) + std::fabs(d.y) + std::fabs(d.z)) * (1.0f + 4.0f * kRound);
        const float rows[9] = {float(frame.row0.x), float(frame.row0.y), float(frame.row0.z),
                               float(frame.row1.x), float(frame.row1.y), float(frame.row1.z),
                               float(frame.row2.x), float(frame.row2.y), float(frame.row2.z)};
        const float half_k = 0.5f * float(isolines.K);
        // Rounding of s = (u + 1) K / 2 + 1/2 itself (three operations on values up to K + 1).
        const float strip_rounding = 4.0f * kRound * (float(isolines.K) + 2.0f);
        // One bound on the rounding for all end points: the largest |a - centre|_1 among them.
        const float error = kCoordinateError * (end_point_reach_ + offset_norm);
        codes_.resize(2 * count);
        uint32_t* resolved_codes = codes_.data();
        uint32_t* active_codes = codes_.data() + 2 * filtered;
        simd::dispatch<classify_end_points>(2 * filtered, resolved_x, resolved_y, resolved_z, rows, offset_f, error,
                                            half_k, strip_rounding, resolved_codes);
        simd::dispatch<classify_end_points>(2 * active, active_x_.data(), active_y_.data(), active_z_.data(), rows,
                                            offset_f, error, half_k, strip_rounding, active_codes);
        simd::dispatch<flag_edges>(filtered, resolved_codes, resolved_codes + filtered, tangent, flags_.data());
        simd::dispatch<flag_edges>(active, active_codes, active_codes + active, tangent, flags_.data() + filtered);
    }
    indices_of_flags(flags_.data(), count, selected_);
    out.reserve(out.size() + selected_.size());
    for (size_t k = 0; k < selected_.size(); ++k) {
        const size_t i = selected_[k];
        if (i < filtered) {
            out.push_back(*candidates.resolved[leave_out ? kept_resolved_[i] : i]);
        } else {
            out.push_back(candidates.unresolved[active_[i - filtered]]->edge);
            out.back().depth_change = active_changes_[i - filtered];
        }
    }
    return resolved + unresolved_contours;
}

}  // namespace sb
