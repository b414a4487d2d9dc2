// Unit tests of bvh_builder.h: run by tests/test_native_units.py through the CMake target
// bvh_builder_test.
//
// - The tree is the same on 1, 2, 3 and 4 threads, node for node and in leaf order, on boxes of
//   each kind the core builds over (3D float boxes as the ray tree's, 6D 16-bit boxes with sampled
//   binning as the dual tree's), clustered so that splits are uneven, and on boxes whose centroids
//   all coincide (the median fallback). The one-thread build is the plain depth-first one; the
//   others split their upper levels side by side and their subtrees in parallel.
// - Every tree is well formed, checked from its nodes alone: the leaf order is a permutation, each
//   primitive lies in exactly one leaf of at most max_leaf_size, a node's children follow it and
//   split its range in two, and the leaves, in depth-first order, cover the positions in order.

#include <array>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "bvh_builder.h"
#include "thread_pool.h"
#include "unit_check.h"

using namespace sb;
using sb::unit::check;
using sb::unit::finish;

namespace {

// Checks the tree's shape from its nodes; returns false on the first defect.
bool well_formed(const std::vector<BvhNode>& nodes, const std::vector<uint32_t>& order, size_t count,
                 int max_leaf_size) {
    if (order.size() != count || nodes.empty()) return false;
    std::vector<bool> seen(count, false);
    for (uint32_t primitive : order) {
        if (primitive >= count || seen[primitive]) return false;
        seen[primitive] = true;
    }
    // Depth first from the root, left child first: each leaf must start where the previous ended.
    struct Visit { uint32_t node, begin, end; };
    std::vector<Visit> stack{{0, 0, uint32_t(count)}};
    uint32_t next_position = 0;
    size_t visited = 0;
    while (!stack.empty()) {
        const Visit visit = stack.back();
        stack.pop_back();
        ++visited;
        const BvhNode& node = nodes[visit.node];
        if (node.is_leaf()) {
            if (node.index != visit.begin || node.index + node.count != visit.end) return false;
            if (node.count > uint32_t(max_leaf_size) || node.index != next_position) return false;
            next_position = visit.end;
            continue;
        }
        if (node.index <= visit.node || size_t(node.index) + 1 >= nodes.size()) return false;
        // The left child's range ends where the right child's starts: the first position of the
        // right subtree's leftmost leaf.
        uint32_t right_first = node.index + 1;
        while (!nodes[right_first].is_leaf()) right_first = nodes[right_first].index;
        const uint32_t mid = nodes[right_first].index;
        if (mid <= visit.begin || mid >= visit.end) return false;
        stack.push_back({node.index + 1, mid, visit.end});
        stack.push_back({node.index, visit.begin, mid});
    }
    return next_position == count && visited == nodes.size();
}

template <int Dim, class T, class Cost>
void check_thread_counts(const std::vector<Box<Dim, T>>& boxes, int max_leaf_size, Cost cost, uint32_t sample_limit,
                         const std::string& what, int trial) {
    std::vector<uint32_t> one_order;
    ThreadPool one(1);
    const std::vector<BvhNode> one_nodes = build_bvh(boxes, one_order, max_leaf_size, cost, sample_limit, &one);
    check(well_formed(one_nodes, one_order, boxes.size(), max_leaf_size), (what + ": one thread, well formed").c_str(),
          trial);
    for (int threads : {2, 3, 4}) {
        ThreadPool pool(threads);
        std::vector<uint32_t> order;
        const std::vector<BvhNode> nodes = build_bvh(boxes, order, max_leaf_size, cost, sample_limit, &pool);
        bool same = nodes.size() == one_nodes.size() && order == one_order;
        for (size_t i = 0; same && i < nodes.size(); ++i)
            same = nodes[i].index == one_nodes[i].index && nodes[i].count == one_nodes[i].count;
        check(same, (what + ": same tree on " + std::to_string(threads) + " threads").c_str(), trial);
    }
}

// Centres in a few clusters of very different sizes (uneven splits), each box a small extent about
// its centre.
std::vector<Box<3, float>> clustered_float_boxes(std::mt19937_64& rng, size_t count) {
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<Box<3, float>> boxes(count);
    for (size_t i = 0; i < count; ++i) {
        const int cluster = int(rng() % 5);
        const double scale = cluster == 0 ? 1.0 : 0.01 * cluster;
        const double x = cluster * 0.2 + scale * unit(rng), y = scale * unit(rng), z = scale * unit(rng) * unit(rng);
        const double r = 1e-3 * unit(rng);
        boxes[i].extend_point(std::array<float, 3>{float(x - r), float(y - r), float(z - r)});
        boxes[i].extend_point(std::array<float, 3>{float(x + r), float(y + r), float(z)});
    }
    return boxes;
}

std::vector<Box<6, uint16_t>> clustered_key_boxes(std::mt19937_64& rng, size_t count) {
    std::vector<Box<6, uint16_t>> boxes(count);
    for (size_t i = 0; i < count; ++i) {
        const uint16_t base = uint16_t((rng() % 4) * 16000);
        std::array<uint16_t, 6> a, b;
        for (int k = 0; k < 6; ++k) {
            a[size_t(k)] = uint16_t(base + rng() % (k < 3 ? 8000 : 400));
            b[size_t(k)] = uint16_t(a[size_t(k)] + rng() % 64);
        }
        boxes[i].extend_point(a);
        boxes[i].extend_point(b);
    }
    return boxes;
}

}  // namespace

int main() {
    auto surface_area = [](const Box<3, float>& b) {
        const double x = b.extent(0), y = b.extent(1), z = b.extent(2);
        return x * y + y * z + z * x + 1e-12;
    };
    auto key_cost = [](const Box<6, uint16_t>& b) {
        return b.extent(0) + b.extent(1) + b.extent(2) + 4.0 * (b.extent(3) + b.extent(4) + b.extent(5)) + 1e-9;
    };
    std::mt19937_64 rng(20261225);
    // Sizes below and well above the size of a subtree built on one thread (2^16 or more).
    int trial = 0;
    for (size_t count : {size_t(1), size_t(5), size_t(3000), size_t(70000), size_t(400000)}) {
        check_thread_counts(clustered_float_boxes(rng, count), 4, surface_area, 0, "float boxes", trial);
        check_thread_counts(clustered_key_boxes(rng, count), 6, key_cost, 1024, "key boxes, sampled", trial);
        ++trial;
    }
    // Every centroid the same: splits fall back to the median.
    std::vector<Box<3, float>> same(200000);
    for (auto& box : same) {
        box.extend_point(std::array<float, 3>{0.f, 0.f, 0.f});
        box.extend_point(std::array<float, 3>{1.f, 1.f, 1.f});
    }
    check_thread_counts(same, 4, surface_area, 0, "coincident centroids", trial);
    return finish("bvh_builder_test");
}
