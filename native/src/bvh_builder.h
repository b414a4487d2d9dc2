#pragma once
/// \file bvh_builder.h
/// A binned top-down BVH builder for any dimension. The cost metric is a parameter: surface area
/// for ray queries in 3D, weighted mean width for hyperplane queries in the 4D dual space.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numeric>
#include <type_traits>
#include <utility>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "box.h"
#include "thread_pool.h"

namespace sb {

/// A BVH node. Inner nodes have count == 0 and children at index and index + 1; leaves hold
/// primitives order[index .. index + count).
struct BvhNode {
    uint32_t index = 0;
    uint32_t count = 0;

    bool is_leaf() const { return count != 0; }
};

/// Reorders positions [begin, end) so that the one at `nth` is where a sort by `less` would put it,
/// none before it greater and none after it smaller (Hoare's selection), moving elements only
/// through `swap` (so that parallel arrays move together). Deterministic.
template <class Less, class Swap>
void select_nth(uint32_t begin, uint32_t nth, uint32_t end, Less less, Swap swap) {
    while (end - begin > 1) {
        // Median of three as the pivot, moved to the front.
        const uint32_t middle = begin + (end - begin) / 2, last = end - 1;
        if (less(middle, begin)) swap(middle, begin);
        if (less(last, begin)) swap(last, begin);
        if (less(last, middle)) swap(last, middle);
        swap(begin, middle);  // pivot (the median) at begin
        uint32_t i = begin + 1, j = end - 1;
        while (true) {
            while (i <= j && less(i, begin)) ++i;
            while (i <= j && less(begin, j)) --j;
            if (i >= j) break;
            swap(i, j);
            ++i;
            --j;
        }
        swap(begin, j);  // the pivot to its place
        if (j == nth) return;
        if (nth < j) end = j;
        else begin = j + 1;
    }
}

/// Builds a BVH over primitive boxes (taken over: the build reorders them with the primitives, so
/// that each pass over a node's primitives reads memory in order). On return `order` lists the
/// primitives in leaf order. `cost(box)` estimates how often a query visits a box; the build
/// minimises sum(cost(child) * primitives(child)). With a `sample_limit`, a node of more than twice
/// that many primitives estimates the costs from every k-th of them (about sample_limit), which
/// saves most of the binning of the upper levels. Deterministic: the same input gives the same
/// tree, on any number of threads. Beyond the boxes it holds 8 bytes per node and 4 per primitive
/// (5 on several threads).
///
/// With a `pool` of several threads the upper levels split one level at a time, the nodes of a
/// level side by side, down to subtrees of at most 1/16 of a thread's share of the primitives (and
/// at least 2^16), which then split in parallel; the nodes are numbered afterwards, by the
/// one-thread build's depth-first walk, from the splits recorded by position. Every split depends
/// only on its own range of primitives and its depth, so the tree is the same as one thread's,
/// node for node.
template <int Dim, class T, class Cost>
std::vector<BvhNode> build_bvh(std::vector<Box<Dim, T>> boxes, std::vector<uint32_t>& order, int max_leaf_size,
                               Cost cost, uint32_t sample_limit = 0, ThreadPool* pool = nullptr) {
    constexpr int kBins = 16;
    // Centroids as the sum lo + hi (twice the centroid): exact in integers for integer boxes, and
    // for float boxes the same double the halved form rounds to, so every comparison and bin below
    // is the one the centroid itself would give.
    using Sum = typename std::conditional<std::is_integral<T>::value, int64_t, double>::type;
    order.resize(boxes.size());
    std::iota(order.begin(), order.end(), 0u);
    if (boxes.empty()) return {};
    auto centroid = [&](uint32_t position, int axis) { return Sum(boxes[position].lo[axis]) + Sum(boxes[position].hi[axis]); };
    // Each primitive's bins along every axis, written by the binning pass and read by the partition
    // (computing a bin takes a division), for nodes of up to kKeptBins primitives: larger ones
    // bin again in the partition, so that this scratch does not grow with the mesh.
    constexpr uint32_t kKeptBins = 1u << 16;
    const size_t bins_size = std::min<size_t>(boxes.size(), kKeptBins) * Dim;
    auto swap_primitives = [&](uint32_t a, uint32_t b) {
        std::swap(boxes[a], boxes[b]);
        std::swap(order[a], order[b]);
    };
    // A box as 2 Dim minima: lo, then hi flipped (max - hi for integers, -hi for floats; both exact),
    // padded with neutral lanes to whole 16-byte vectors. Unsigned lanes are kept with their top bit
    // flipped, as signed integers of the same order: x86's baseline (SSE2) has a vector minimum of
    // signed 16-bit lanes but none of unsigned ones, which it emulates lane by lane.
    constexpr int kLaneCount = (2 * Dim * int(sizeof(T)) + 15) / 16 * 16 / int(sizeof(T));
    static_assert(std::is_floating_point<T>::value || std::is_unsigned<T>::value, "boxes of floats or unsigned integers");
    using Lane = typename std::conditional<std::is_integral<T>::value, std::make_signed<T>, std::common_type<T>>::type::type;
    auto to_lane = [](T x) {
        if constexpr (std::is_integral<T>::value) return Lane(T(x ^ (T(1) << (8 * sizeof(T) - 1))));
        else return x;
    };
    auto from_lane = [](Lane x) {
        if constexpr (std::is_integral<T>::value) return T(T(x) ^ (T(1) << (8 * sizeof(T) - 1)));
        else return x;
    };
    constexpr Lane kNeutral = std::numeric_limits<Lane>::has_infinity ? std::numeric_limits<Lane>::infinity()
                                                                       : std::numeric_limits<Lane>::max();
    auto flip = [](T x) {
        if constexpr (std::is_integral<T>::value) return T(std::numeric_limits<T>::max() - x);
        else return T(-x);
    };
    struct alignas(16) MinForm {
        Lane lane[kLaneCount];
        static MinForm empty() {
            MinForm form;
            for (Lane& x : form.lane) x = kNeutral;
            return form;
        }
        void include(const MinForm& other) {
#if defined(__SSE2__)
            // The compiler leaves the lane loop scalar (its key is built lane by lane), so SSE2's
            // minima by hand: min_ps(a, b) is a < b ? a : b, the loop's own rule, lane for lane.
            if constexpr (std::is_same<Lane, int16_t>::value) {
                for (int j = 0; j < kLaneCount; j += 8) {
                    const __m128i a = _mm_load_si128(reinterpret_cast<const __m128i*>(&other.lane[j]));
                    const __m128i b = _mm_load_si128(reinterpret_cast<const __m128i*>(&lane[j]));
                    _mm_store_si128(reinterpret_cast<__m128i*>(&lane[j]), _mm_min_epi16(a, b));
                }
                return;
            } else if constexpr (std::is_same<Lane, float>::value) {
                for (int j = 0; j < kLaneCount; j += 4)
                    _mm_store_ps(&lane[j], _mm_min_ps(_mm_load_ps(&other.lane[j]), _mm_load_ps(&lane[j])));
                return;
            }
#endif
            for (int j = 0; j < kLaneCount; ++j) lane[j] = other.lane[j] < lane[j] ? other.lane[j] : lane[j];
        }
    };
    auto to_min_form = [&](const Box<Dim, T>& box) {
        MinForm form = MinForm::empty();
        for (int k = 0; k < Dim; ++k) {
            form.lane[k] = to_lane(box.lo[k]);
            form.lane[Dim + k] = to_lane(flip(box.hi[k]));
        }
        return form;
    };
    auto from_min_form = [&](const MinForm& form) {
        Box<Dim, T> box;
        if (form.lane[0] == kNeutral && form.lane[Dim] == kNeutral) return box;  // empty
        for (int k = 0; k < Dim; ++k) {
            box.lo[k] = from_lane(form.lane[k]);
            box.hi[k] = flip(from_lane(form.lane[Dim + k]));
        }
        return box;
    };

    // Below this depth splits fall back to the median, which bounds the depth (and so the fixed
    // traversal stacks) by kMedianDepth + log2(primitives).
    constexpr uint32_t kMedianDepth = 48;
    struct Task { uint32_t begin, end, depth; };
    // Chooses the split of a node of more than max_leaf_size primitives and partitions them; returns
    // the first position of the right child. `bins` is scratch for nodes of up to kKeptBins.
    auto split = [&](const Task task, uint8_t* bins) -> uint32_t {
        const uint32_t count = task.end - task.begin;
        Sum lo[Dim], hi[Dim];
        for (int k = 0; k < Dim; ++k) lo[k] = hi[k] = centroid(task.begin, k);
        for (uint32_t i = task.begin + 1; i < task.end; ++i)
            for (int k = 0; k < Dim; ++k) {
                const Sum c = centroid(i, k);
                lo[k] = c < lo[k] ? c : lo[k];
                hi[k] = c > hi[k] ? c : hi[k];
            }
        Sum extent[Dim];
        for (int k = 0; k < Dim; ++k) extent[k] = hi[k] - lo[k];

        // Binned search for the cheapest split plane over all axes, every axis binned in one pass.
        // The bin is floor(kBins (c - lo) / extent) (at most kBins - 1), rounded as that division
        // rounds, but mostly computed by a reciprocal.
        double reciprocal[Dim];
        for (int k = 0; k < Dim; ++k) reciprocal[k] = extent[k] > 0 ? 1.0 / double(extent[k]) : 0.0;
        // Keys of at most 16 bits: the quotient by one multiply and shift. With m = ceil(2^40 / extent)
        // = (2^40 + e) / extent, 0 <= e < extent, the product scaled m / 2^40 exceeds scaled / extent
        // by scaled e / (extent 2^40) < 1 / extent (scaled < 2^21, e < 2^17), too little to reach the
        // next integer: its floor is the exact quotient. (scaled m < 2^61 fits.)
        constexpr bool kMagicQuotient = std::is_integral<T>::value && sizeof(T) <= 2;
        constexpr int kMagicShift = 40;
        uint64_t magic[Dim];
        for (int k = 0; k < Dim; ++k) {
            const uint64_t divisor = uint64_t(extent[k]);
            magic[k] = extent[k] > 0 ? ((uint64_t(1) << kMagicShift) + divisor - 1) / divisor : 0;
        }
        auto bin_of = [&](Sum c, int axis) {
            if constexpr (kMagicQuotient) {
                const uint64_t q = (uint64_t(kBins * (c - lo[axis])) * magic[axis]) >> kMagicShift;
                return int(q < kBins - 1 ? q : kBins - 1);
            } else if constexpr (std::is_integral<T>::value) {
                const Sum scaled = kBins * (c - lo[axis]);
                Sum q = Sum(double(scaled) * reciprocal[axis]);
                if ((q + 1) * extent[axis] <= scaled) ++q;
                else if (q * extent[axis] > scaled) --q;
                return int(q < kBins - 1 ? q : kBins - 1);
            } else {
                // By the reciprocal unless that lands within rounding of a bin's edge, where only the
                // quotient itself tells (it is within a few 1e-16 of the product). The product is
                // in [0, kBins], so truncation is its floor (std::floor is a longer sequence on SSE2).
                const double scaled = kBins * (c - lo[axis]), approximate = scaled * reciprocal[axis];
                const double nearest = double(int(approximate + 0.5));
                const int q = std::fabs(approximate - nearest) > 1e-9 * (nearest + 1.0) ? int(approximate)
                                                                                       : int(scaled / extent[axis]);
                return std::min(kBins - 1, q);
            }
        };
        // Bin bounds in the form of minima only (lo, then hi flipped), so that growing one is a
        // lane-wise minimum the compiler vectorises; a bin is set by its first primitive (most nodes
        // are small, and clearing every bin of every axis would cost them more than their binning).
        MinForm bin_min[Dim][kBins];
        uint32_t bin_count[Dim][kBins] = {};
        // A large node bins every stride-th primitive only (the split is then placed by the sample;
        // the partition bins every primitive of the chosen axis).
        const uint32_t stride = sample_limit != 0 && count > 2 * sample_limit ? count / sample_limit : 1;
        const uint32_t binned = stride == 1 ? count : (count + stride - 1) / stride;
        const bool keep_bins = stride == 1 && count <= kKeptBins;
        uint8_t unused_bins[Dim];
        for (uint32_t i = task.begin; i < task.end; i += stride) {
            uint8_t* bin = keep_bins ? &bins[size_t(i - task.begin) * Dim] : unused_bins;
            const MinForm key = to_min_form(boxes[i]);
            for (int axis = 0; axis < Dim; ++axis) {
                if (!(extent[axis] > 0)) continue;
                const int b = bin_of(centroid(i, axis), axis);
                bin[axis] = uint8_t(b);
                if (bin_count[axis][b]++ == 0) bin_min[axis][b] = key;
                else bin_min[axis][b].include(key);
            }
        }
        double best_cost = std::numeric_limits<double>::infinity();
        int best_axis = -1, best_bin = 0;
        for (int axis = 0; axis < Dim; ++axis) {
            if (!(extent[axis] > 0)) continue;
            double right_cost[kBins];
            MinForm acc = MinForm::empty();
            uint32_t acc_count = 0;
            for (int b = kBins - 1; b > 0; --b) {
                if (bin_count[axis][b] != 0) acc.include(bin_min[axis][b]);
                acc_count += bin_count[axis][b];
                right_cost[b] = acc_count ? cost(from_min_form(acc)) * acc_count : 0.0;
            }
            acc = MinForm::empty();
            acc_count = 0;
            for (int b = 0; b < kBins - 1; ++b) {
                if (bin_count[axis][b] != 0) acc.include(bin_min[axis][b]);
                acc_count += bin_count[axis][b];
                if (acc_count == 0 || acc_count == binned) continue;
                const double c = cost(from_min_form(acc)) * acc_count + right_cost[b + 1];
                if (c < best_cost) {
                    best_cost = c;
                    best_axis = axis;
                    best_bin = b;
                }
            }
        }

        uint32_t mid;
        if (task.depth >= kMedianDepth || best_axis < 0) {
            // Deep (or all centroids coincide): the median along the widest axis, by selection.
            int axis = 0;
            for (int k = 1; k < Dim; ++k)
                if (extent[k] > extent[axis]) axis = k;
            mid = task.begin + count / 2;
            select_nth(task.begin, mid, task.end, [&](uint32_t a, uint32_t b) { return centroid(a, axis) < centroid(b, axis); },
                       swap_primitives);
        } else {
            // Those in bins up to best_bin first (a two-sided partition); the bins move with them.
            auto bin_at = [&](uint32_t position) -> uint8_t& {
                return bins[size_t(position - task.begin) * Dim + best_axis];
            };
            auto on_left = [&](uint32_t position) {
                return (keep_bins ? int(bin_at(position)) : bin_of(centroid(position, best_axis), best_axis)) <= best_bin;
            };
            uint32_t left = task.begin, right = task.end;
            while (true) {
                while (left < right && on_left(left)) ++left;
                while (left < right && !on_left(right - 1)) --right;
                if (left >= right) break;
                swap_primitives(left, right - 1);
                if (keep_bins) std::swap(bin_at(left), bin_at(right - 1));
            }
            mid = left;
        }
        if (mid == task.begin || mid == task.end) mid = task.begin + count / 2;
        return mid;
    };
    // The nodes over all primitives, numbered depth first from the root, the two children of a node
    // next to each other; `split_of(task)` gives the first position of the right child of an inner
    // node.
    auto build_nodes = [&](auto split_of, size_t node_count) {
        std::vector<BvhNode> nodes(1);
        nodes.reserve(node_count);
        std::vector<std::pair<uint32_t, Task>> stack{{0, Task{0, uint32_t(boxes.size()), 0}}};
        while (!stack.empty()) {
            const auto [node, task] = stack.back();
            stack.pop_back();
            const uint32_t count = task.end - task.begin;
            if (count <= uint32_t(max_leaf_size)) {
                nodes[node].index = task.begin;
                nodes[node].count = count;
                continue;
            }
            const uint32_t mid = split_of(task);
            const uint32_t left = uint32_t(nodes.size());
            nodes.emplace_back();
            nodes.emplace_back();
            nodes[node].index = left;
            nodes[node].count = 0;
            stack.push_back({left + 1, {mid, task.end, task.depth + 1}});
            stack.push_back({left, {task.begin, mid, task.depth + 1}});
        }
        return nodes;
    };
    const uint32_t primitive_count = uint32_t(boxes.size());
    const int threads = pool ? pool->size() : 1;
    // Subtrees of at most this many primitives split on one thread (at least kKeptBins, so that the
    // upper levels, whose nodes split side by side, never keep bins).
    const uint32_t subtree_limit = std::max(kKeptBins, primitive_count / (16 * uint32_t(threads)));
    if (threads == 1 || primitive_count <= subtree_limit) {
        std::vector<uint8_t> bins(bins_size);
        return build_nodes([&](const Task& task) { return split(task, bins.data()); }, 1);
    }

    // On several threads the splits are made first and recorded by position: the split of an inner
    // node lies strictly inside its range and outside the ranges' interiors of all nodes not below it,
    // so the position of an inner node's split holds the node's depth, and the one position of its
    // range past the first that holds its depth is its split.
    constexpr uint8_t kNoSplit = 0xff;
    static_assert(kMedianDepth + 32 < kNoSplit, "depths fit a byte");
    std::vector<uint8_t> split_depth(primitive_count, kNoSplit);
    auto record_split = [&](const Task& task, uint8_t* bins) {
        const uint32_t mid = split(task, bins);
        split_depth[mid] = uint8_t(task.depth);
        return mid;
    };
    // The upper levels one level at a time, the nodes of a level side by side.
    std::vector<Task> level{{0, primitive_count, 0}}, splitting, subtrees;
    while (!level.empty()) {
        splitting.clear();
        for (const Task& task : level) {
            if (task.end - task.begin <= uint32_t(max_leaf_size)) continue;
            (task.end - task.begin <= subtree_limit ? subtrees : splitting).push_back(task);
        }
        std::vector<uint32_t> mids(splitting.size());
        pool->parallel_for(0, int64_t(splitting.size()), 1, [&](int64_t begin, int64_t end, int) {
            for (int64_t i = begin; i < end; ++i) mids[size_t(i)] = record_split(splitting[size_t(i)], nullptr);
        });
        level.clear();
        for (size_t i = 0; i < splitting.size(); ++i) {
            const Task& task = splitting[i];
            level.push_back({task.begin, mids[i], task.depth + 1});
            level.push_back({mids[i], task.end, task.depth + 1});
        }
    }
    // Then the subtrees side by side, each depth first (scratch bins per thread).
    std::vector<std::vector<uint8_t>> bins(static_cast<size_t>(threads));
    pool->parallel_for(0, int64_t(subtrees.size()), 1, [&](int64_t begin, int64_t end, int worker) {
        if (bins[size_t(worker)].empty()) bins[size_t(worker)].resize(bins_size);
        for (int64_t i = begin; i < end; ++i) {
            std::vector<Task> stack{subtrees[size_t(i)]};
            while (!stack.empty()) {
                const Task task = stack.back();
                stack.pop_back();
                if (task.end - task.begin <= uint32_t(max_leaf_size)) continue;
                const uint32_t mid = record_split(task, bins[size_t(worker)].data());
                stack.push_back({mid, task.end, task.depth + 1});
                stack.push_back({task.begin, mid, task.depth + 1});
            }
        }
    });
    bins = {};
    // Every inner node has two children (reserved exactly: no copy of the nodes as they grow).
    const size_t inner_nodes = primitive_count - size_t(std::count(split_depth.begin(), split_depth.end(), kNoSplit));
    return build_nodes([&](const Task& task) {
        const void* mid = std::memchr(&split_depth[task.begin + 1], int(task.depth), task.end - task.begin - 1);
        return uint32_t(static_cast<const uint8_t*>(mid) - split_depth.data());
    }, 1 + 2 * inner_nodes);
}

}  // namespace sb
