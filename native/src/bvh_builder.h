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

/// Builds a BVH over primitive boxes. On return `order` lists the primitives in leaf order, and
/// `node_boxes` (unless null) the bounds of each node. `cost(box)` estimates how often a query
/// visits a box; the build minimises sum(cost(child) * primitives(child)). Deterministic: the same
/// input gives the same tree. Beyond the boxes it holds 8 bytes per node and 4 per primitive.
template <int Dim, class T, class Cost>
std::vector<BvhNode> build_bvh(const std::vector<Box<Dim, T>>& boxes, std::vector<uint32_t>& order,
                               int max_leaf_size, Cost cost, std::vector<Box<Dim, T>>* node_boxes = nullptr) {
    constexpr int kBins = 16;
    std::vector<BvhNode> nodes;
    if (node_boxes) node_boxes->clear();
    order.resize(boxes.size());
    std::iota(order.begin(), order.end(), 0u);
    if (boxes.empty()) return nodes;
    // Centroids from the boxes as they are needed (a copy of them would double the build's memory).
    auto centroid = [&](uint32_t primitive, int axis) { return boxes[primitive].center(axis); };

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
        Box<Dim, T> box;
        Box<Dim> centroid_box;
        for (uint32_t i = task.begin; i < task.end; ++i) {
            box.extend(boxes[order[i]]);
            std::array<double, Dim> c;
            for (int k = 0; k < Dim; ++k) c[k] = centroid(order[i], k);
            centroid_box.extend_point(c);
        }
        if (node_boxes) {
            if (node_boxes->size() < nodes.size()) node_boxes->resize(nodes.size());
            (*node_boxes)[task.node] = box;
        }
        const uint32_t count = task.end - task.begin;
        if (count <= uint32_t(max_leaf_size)) {
            nodes[task.node].index = task.begin;
            nodes[task.node].count = count;
            continue;
        }

        // Binned search for the cheapest split plane over all axes.
        double best_cost = std::numeric_limits<double>::infinity();
        int best_axis = -1, best_bin = 0;
        for (int axis = 0; axis < Dim; ++axis) {
            const double lo = centroid_box.lo[axis], extent = centroid_box.extent(axis);
            if (!(extent > 0.0)) continue;
            Box<Dim, T> bin_box[kBins];
            uint32_t bin_count[kBins] = {};
            for (uint32_t i = task.begin; i < task.end; ++i) {
                const int b = std::min(kBins - 1, int(kBins * (centroid(order[i], axis) - lo) / extent));
                bin_box[b].extend(boxes[order[i]]);
                ++bin_count[b];
            }
            double right_cost[kBins];
            Box<Dim, T> acc;
            uint32_t acc_count = 0;
            for (int b = kBins - 1; b > 0; --b) {
                acc.extend(bin_box[b]);
                acc_count += bin_count[b];
                right_cost[b] = acc_count ? cost(acc) * acc_count : 0.0;
            }
            acc = Box<Dim, T>();
            acc_count = 0;
            for (int b = 0; b < kBins - 1; ++b) {
                acc.extend(bin_box[b]);
                acc_count += bin_count[b];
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
        if (task.depth >= kMedianDepth) {
            int axis = 0;
            for (int k = 1; k < Dim; ++k)
                if (centroid_box.extent(k) > centroid_box.extent(axis)) axis = k;
            mid = task.begin + count / 2;
            std::nth_element(order.begin() + task.begin, order.begin() + mid, order.begin() + task.end,
                             [&](uint32_t a, uint32_t b) { return centroid(a, axis) < centroid(b, axis); });
        } else if (best_axis >= 0) {
            const double lo = centroid_box.lo[best_axis], extent = centroid_box.extent(best_axis);
            mid = uint32_t(std::partition(order.begin() + task.begin, order.begin() + task.end,
                                          [&](uint32_t p) {
                                              const int b = std::min(kBins - 1, int(kBins * (centroid(p, best_axis) - lo) / extent));
                                              return b <= best_bin;
                                          }) - order.begin());
        } else {
            mid = task.begin + count / 2;  // all centroids coincide: split by count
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
