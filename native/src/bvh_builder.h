#pragma once
/// \file bvh_builder.h
/// A binned top-down BVH builder for any dimension. The cost metric is a parameter: surface area
/// for ray queries in 3D, weighted mean width for hyperplane queries in the 4D dual space.

#include <algorithm>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

#include "box.h"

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
/// minimises sum(cost(child) * primitives(child)). Deterministic: the same input gives the same
/// tree. Beyond the boxes it holds 8 bytes per node and 4 per primitive.
template <int Dim, class T, class Cost>
std::vector<BvhNode> build_bvh(std::vector<Box<Dim, T>> boxes, std::vector<uint32_t>& order, int max_leaf_size,
                               Cost cost) {
    constexpr int kBins = 16;
    std::vector<BvhNode> nodes;
    order.resize(boxes.size());
    std::iota(order.begin(), order.end(), 0u);
    if (boxes.empty()) return nodes;
    auto centroid = [&](uint32_t position, int axis) { return boxes[position].center(axis); };
    auto swap_primitives = [&](uint32_t a, uint32_t b) {
        std::swap(boxes[a], boxes[b]);
        std::swap(order[a], order[b]);
    };

    // Below this depth splits fall back to the median, which bounds the depth (and so the fixed
    // traversal stacks) by kMedianDepth + log2(primitives).
    constexpr uint32_t kMedianDepth = 48;
    struct Task { uint32_t node, begin, end, depth; };
    std::vector<Task> stack;
    nodes.emplace_back();
    stack.push_back({0, 0, uint32_t(boxes.size()), 0});
    while (!stack.empty()) {
        const Task task = stack.back();
        stack.pop_back();
        Box<Dim> centroid_box;
        for (uint32_t i = task.begin; i < task.end; ++i) {
            std::array<double, Dim> c;
            for (int k = 0; k < Dim; ++k) c[k] = centroid(i, k);
            centroid_box.extend_point(c);
        }
        const uint32_t count = task.end - task.begin;
        if (count <= uint32_t(max_leaf_size)) {
            nodes[task.node].index = task.begin;
            nodes[task.node].count = count;
            continue;
        }

        // Binned search for the cheapest split plane over all axes, every axis binned in one pass.
        auto bin_of = [&](uint32_t position, int axis) {
            const double lo = centroid_box.lo[axis], extent = centroid_box.extent(axis);
            return std::min(kBins - 1, int(kBins * (centroid(position, axis) - lo) / extent));
        };
        Box<Dim, T> bin_box[Dim][kBins];
        uint32_t bin_count[Dim][kBins] = {};
        for (uint32_t i = task.begin; i < task.end; ++i)
            for (int axis = 0; axis < Dim; ++axis) {
                if (!(centroid_box.extent(axis) > 0.0)) continue;
                const int b = bin_of(i, axis);
                bin_box[axis][b].extend(boxes[i]);
                ++bin_count[axis][b];
            }
        double best_cost = std::numeric_limits<double>::infinity();
        int best_axis = -1, best_bin = 0;
        for (int axis = 0; axis < Dim; ++axis) {
            if (!(centroid_box.extent(axis) > 0.0)) continue;
            double right_cost[kBins];
            Box<Dim, T> acc;
            uint32_t acc_count = 0;
            for (int b = kBins - 1; b > 0; --b) {
                acc.extend(bin_box[axis][b]);
                acc_count += bin_count[axis][b];
                right_cost[b] = acc_count ? cost(acc) * acc_count : 0.0;
            }
            acc = Box<Dim, T>();
            acc_count = 0;
            for (int b = 0; b < kBins - 1; ++b) {
                acc.extend(bin_box[axis][b]);
                acc_count += bin_count[axis][b];
                if (acc_count == 0 || acc_count == count) continue;
                const double c = cost(acc) * acc_count + right_cost[b + 1];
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
                if (centroid_box.extent(k) > centroid_box.extent(axis)) axis = k;
            mid = task.begin + count / 2;
            select_nth(task.begin, mid, task.end, [&](uint32_t a, uint32_t b) { return centroid(a, axis) < centroid(b, axis); },
                       swap_primitives);
        } else {
            // Those in bins up to best_bin first (a two-sided partition).
            uint32_t left = task.begin, right = task.end;
            while (true) {
                while (left < right && bin_of(left, best_axis) <= best_bin) ++left;
                while (left < right && bin_of(right - 1, best_axis) > best_bin) --right;
                if (left >= right) break;
                swap_primitives(left, right - 1);
            }
            mid = left;
        }
        if (mid == task.begin || mid == task.end) mid = task.begin + count / 2;

        const uint32_t left = uint32_t(nodes.size());
        nodes.emplace_back();
        nodes.emplace_back();
        nodes[task.node].index = left;
        nodes[task.node].count = 0;
        stack.push_back({left + 1, mid, task.end, task.depth + 1});
        stack.push_back({left, task.begin, mid, task.depth + 1});
    }
    return nodes;
}

}  // namespace sb
