#pragma once
/// \file vec.h
/// Small fixed-size double-precision vectors: the only arithmetic types the core uses for geometry.

#include <cmath>

namespace sb {

/// Minimum and maximum of two non-NaN values. Note: std::fmin/fmax handle NaN and compile to
/// library calls unless NaNs are ruled out for the whole build; these compile to minsd/maxsd.
constexpr double min_of(double a, double b) { return b < a ? b : a; }
constexpr double max_of(double a, double b) { return a < b ? b : a; }

/// The smallest float >= x: a bound in single precision that rounding never makes smaller.
inline float round_up_to_float(double x) {
    const float f = float(x);
    return double(f) >= x ? f : std::nextafter(f, INFINITY);
}

/// The largest float <= x (round_up_to_float's twin for lower bounds).
inline float round_down_to_float(double x) { return -round_up_to_float(-x); }

/// A 3D vector or point in double precision.
struct Vec3 {
    double x = 0, y = 0, z = 0;

    constexpr Vec3() = default;
    constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}

    constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
    double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
};

constexpr Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
constexpr Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
constexpr Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
constexpr Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
constexpr Vec3 operator*(Vec3 a, double s) { return {s * a.x, s * a.y, s * a.z}; }
constexpr Vec3 operator/(Vec3 a, double s) { return {a.x / s, a.y / s, a.z / s}; }
inline Vec3& operator+=(Vec3& a, Vec3 b) { a.x += b.x; a.y += b.y; a.z += b.z; return a; }

constexpr double dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 cross(Vec3 a, Vec3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double length(Vec3 a) { return std::sqrt(dot(a, a)); }
inline Vec3 normalize(Vec3 a) { return a / length(a); }
inline Vec3 abs(Vec3 a) { return {std::fabs(a.x), std::fabs(a.y), std::fabs(a.z)}; }
inline double max_abs_component(Vec3 a) { return max_of(std::fabs(a.x), max_of(std::fabs(a.y), std::fabs(a.z))); }
inline bool is_finite(Vec3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

/// A plane (or any homogeneous 4-vector): points q with dot(plane, (q, 1)) = 0.
struct Vec4 {
    double x = 0, y = 0, z = 0, w = 0;

    constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : (i == 2 ? z : w)); }
    double& operator[](int i) { return i == 0 ? x : (i == 1 ? y : (i == 2 ? z : w)); }
};

constexpr Vec4 operator-(Vec4 a) { return {-a.x, -a.y, -a.z, -a.w}; }
constexpr Vec4 operator*(double s, Vec4 a) { return {s * a.x, s * a.y, s * a.z, s * a.w}; }

/// Signed value of a plane at point p, i.e. dot(plane, (p, 1)).
// Note: every sign decision about a face goes through this one function, so that the same face
// gets the same sign wherever it is tested (see mesh.h on consistency).
inline double plane_value(const Vec4& plane, Vec3 p) {
    return plane.x * p.x + plane.y * p.y + plane.z * p.z + plane.w;
}

/// A 3x3 rotation stored as its rows: frame coordinates are (dot(row0, v), dot(row1, v), dot(row2, v)).
struct Frame {
    Vec3 row0, row1, row2;

    Vec3 to_local(Vec3 v) const { return {dot(row0, v), dot(row1, v), dot(row2, v)}; }
    Vec3 to_world(Vec3 v) const { return v.x * row0 + v.y * row1 + v.z * row2; }
};

/// An orthonormal frame with row2 = n (unit length): Duff et al. 2017, "Building an orthonormal
/// basis, revisited", turned about n by `turn` radians (an irrational angle keeps mesh-aligned
/// edges from lining up with the frame's lines).
inline Frame frame_about(Vec3 n, double turn) {
    const double sign = std::copysign(1.0, n.z);
    const double a = -1.0 / (sign + n.z);
    const double b = n.x * n.y * a;
    const Vec3 t = {1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x};
    const Vec3 bt = {b, sign + n.y * n.y * a, -n.y};
    const double c = std::cos(turn), s = std::sin(turn);
    return {c * t + s * bt, c * bt - s * t, n};
}

}  // namespace sb
