#pragma once
/// \file box.h
/// Axis-aligned boxes in any dimension (3D for primal geometry, 4D for the dual planes).

#include <algorithm>
#include <array>
#include <limits>

namespace sb {

/// An axis-aligned box in Dim dimensions, coordinates of type T (single precision or quantised
/// integers where a box only guides a build and holding millions of them matters); starts empty.
template <int Dim, class T = double>
struct Box {
    std::array<T, Dim> lo, hi;

    Box() {
        lo.fill(std::numeric_limits<T>::has_infinity ? std::numeric_limits<T>::infinity() : std::numeric_limits<T>::max());
        hi.fill(std::numeric_limits<T>::has_infinity ? -std::numeric_limits<T>::infinity() : std::numeric_limits<T>::lowest());
    }

    /// Grows the box to contain point p (anything indexable by 0..Dim-1).
    template <class P>
    void extend_point(const P& p) {
        for (int i = 0; i < Dim; ++i) {
            lo[i] = std::min(lo[i], T(p[i]));
            hi[i] = std::max(hi[i], T(p[i]));
        }
    }

    /// Grows the box to contain another box.
    void extend(const Box& b) {
        for (int i = 0; i < Dim; ++i) {
            lo[i] = std::min(lo[i], b.lo[i]);
            hi[i] = std::max(hi[i], b.hi[i]);
        }
    }

    bool empty() const { return lo[0] > hi[0]; }
    double center(int axis) const { return 0.5 * (double(lo[axis]) + double(hi[axis])); }
    double extent(int axis) const { return double(hi[axis]) - double(lo[axis]); }
};

}  // namespace sb
