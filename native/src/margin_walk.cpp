// Blender's margin walk (margin_walk.h), with the C++ standard library's heap written out so that
// equal distances come out in libstdc++'s order on every platform.

#include "margin_walk.h"

#include <utility>
#include <vector>

namespace sb {
namespace {

constexpr int kDx[8] = {-1, -1, 0, 1, 1, 1, 0, -1};
constexpr int kDy[8] = {0, -1, -1, -1, 0, 1, 1, 1};
constexpr int kLength[8] = {2, 3, 2, 3, 2, 3, 2, 3};

/// libstdc++'s push_heap / pop_heap on a vector with Blender's comparator (the larger distance is
/// "less", so the top holds the smallest); the vector need not start as a heap.
class BlenderHeap {
public:
    struct Entry {
        int32_t distance;
        uint32_t texel;
    };

    explicit BlenderHeap(std::vector<Entry> entries) : entries_(std::move(entries)) {}

    bool empty() const { return entries_.empty(); }

    void push(Entry entry) {
        entries_.push_back(entry);
        sift_up(static_cast<int64_t>(entries_.size()) - 1, entry);
    }

    Entry pop() {
        const int64_t last = static_cast<int64_t>(entries_.size()) - 1;
        if (last > 0) {
            const Entry value = entries_[last];
            entries_[last] = entries_[0];
            // __adjust_heap(first, 0, last, value)
            int64_t hole = 0, child = 0;
            const int64_t length = last;
            while (child < (length - 1) / 2) {
                child = 2 * (child + 1);
                if (entries_[child].distance > entries_[child - 1].distance) --child;
                entries_[hole] = entries_[child];
                hole = child;
            }
            if (length % 2 == 0 && child == (length - 2) / 2) {
                child = 2 * (child + 1);
                entries_[hole] = entries_[child - 1];
                hole = child - 1;
            }
            sift_up(hole, value);
        }
        const Entry top = entries_.back();
        entries_.pop_back();
        return top;
    }

private:
    void sift_up(int64_t hole, Entry value) {
        while (hole > 0) {
            const int64_t parent = (hole - 1) / 2;
            if (!(entries_[parent].distance > value.distance)) break;
            entries_[hole] = entries_[parent];
            hole = parent;
        }
        entries_[hole] = value;
    }

    std::vector<Entry> entries_;
};

template <class Distance>
void walk(const uint8_t* covered, const int32_t* owner, int32_t width, int32_t height, int32_t margin,
          uint8_t* direction) {
    const int64_t size = int64_t(width) * height;
    const Distance unreached = static_cast<Distance>(~Distance(0));
    std::vector<Distance> distance(size, unreached);
    std::vector<BlenderHeap::Entry> seeds;
    const int32_t row_bound = width < height ? width : height;  // Blender bounds the row by the width
    for (int32_t y = 0; y < height; ++y) {
        for (int32_t x = 0; x < width; ++x) {
            const int64_t texel = int64_t(y) * width + x;
            direction[texel] = kMarginUnreached;
            if (covered[texel]) continue;
            for (int d = 0; d < 8; ++d) {
                const int32_t nx = x - kDx[d], ny = y - kDy[d];
                if (nx < 0 || nx >= width || ny < 0 || ny >= row_bound) continue;
                const int64_t behind = int64_t(ny) * width + nx;
                if (!covered[behind] || owner[behind] < 0) continue;
                distance[texel] = static_cast<Distance>(kLength[d]);
                direction[texel] = static_cast<uint8_t>(d);
                seeds.push_back({kLength[d], static_cast<uint32_t>(texel)});
                break;
            }
        }
    }
    BlenderHeap heap(std::move(seeds));
    const int32_t limit = 2 * (margin + 1);
    while (!heap.empty()) {
        const BlenderHeap::Entry entry = heap.pop();
        if (entry.distance >= limit) continue;
        const int32_t x = static_cast<int32_t>(entry.texel % uint32_t(width));
        const int32_t y = static_cast<int32_t>(entry.texel / uint32_t(width));
        for (int d = 0; d < 8; ++d) {
            const int32_t tx = x + kDx[d], ty = y + kDy[d];
            if (tx < 0 || tx >= width || ty < 0 || ty >= height) continue;
            const int64_t target = int64_t(ty) * width + tx;
            const int32_t reach = entry.distance + kLength[d];
            if (covered[target] || int32_t(distance[target]) <= reach) continue;
            distance[target] = static_cast<Distance>(reach);
            direction[target] = static_cast<uint8_t>(d);
            heap.push({reach, static_cast<uint32_t>(target)});
        }
    }
}

}  // namespace

void margin_walk(const uint8_t* covered, const int32_t* owner, int32_t width, int32_t height, int32_t margin,
                 uint8_t* direction_out) {
    // Distances stay below 2 (margin + 1) + 3: one byte a texel holds them up to a margin of 124.
    if (2 * (int64_t(margin) + 1) + 3 < 255)
        walk<uint8_t>(covered, owner, width, height, margin, direction_out);
    else
        walk<uint16_t>(covered, owner, width, height, margin, direction_out);
}

}  // namespace sb
