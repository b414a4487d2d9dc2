#include "lights.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace sb {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A region piece spans at most this angle from its centre (tan 50 deg = 1.19 in its gnomonic
// plane); larger regions are split into spherical triangles.
constexpr double kMaxPieceCos = 0.6427876096865394;  // cos 50 deg
constexpr int kMaxSplitDepth = 5;
// A piece that still spans more than this after splitting is dropped (a point within a thousandth
// of a lamp's size from its edge): its gnomonic plane would not hold it.
constexpr double kMinPieceCos = 0.0348994967025;  // cos 88 deg
// The clipping plane sits this fraction of its distance towards the point, so that geometry in the
// lamp's own plane (a lamp on a ceiling, an emissive face) does not occlude it: far beyond the
// relative 1e-9 within which a bounded ray's count calls a crossing at its end ambiguous.
constexpr double kPlaneOffset = 1e-7;
// Vertices of the polygons that bound a cap or an ellipse.
constexpr int kBoundSides = 8;
// Gauss-Legendre points along a line where the radiance is not constant (spot blend, spread).
constexpr int kAttenuationPoints = 8;
// The rule sizes the lines of a stretch use (a count is rounded up to the next one): a few rules,
// computed once per integrator, rather than one for every count up to the lines of a piece.
constexpr int kRuleSizes[] = {4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256, 384, 512, 768, 1024};

int rule_size(int count) {
    for (int size : kRuleSizes)
        if (size >= count) return size;
    return kRuleSizes[sizeof(kRuleSizes) / sizeof(kRuleSizes[0]) - 1];
}

// A constraint of a region in local coordinates: {w : s . w >= 0} and, if quadric, w^T M w >= 0.
struct Cone {
    bool quadric = false;
    double M[3][3] = {};
    Vec3 s;
};

Cone half_space(Vec3 s) {
    Cone c;
    c.s = s;
    return c;
}

// The cap of directions within `angle` (at most pi/2) of the unit axis.
Cone cap_cone(Vec3 axis, double cos_angle) {
    Cone c;
    c.s = axis;
    if (cos_angle <= 0.0) return c;  // a hemisphere: the half-space alone
    c.quadric = true;
    const double c2 = cos_angle * cos_angle;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) c.M[i][j] = axis[i] * axis[j] - (i == j ? c2 : 0.0);
    return c;
}

// {w : (R w).z >= cos |R w|} for a linear map R (a spot's cone, stretched by the lamp's scale).
Cone spot_cone(const Frame& R, double cos_half) {
    Cone c;
    const Vec3 g = R.row2;
    c.s = g;
    if (cos_half <= 0.0) return c;
    c.quadric = true;
    const double c2 = cos_half * cos_half;
    const Vec3 rows[3] = {R.row0, R.row1, R.row2};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            double rtr = 0.0;  // (R^T R)_ij
            for (int k = 0; k < 3; ++k) rtr += rows[k][i] * rows[k][j];
            c.M[i][j] = g[i] * g[j] - c2 * rtr;
        }
    return c;
}

// The cone from the point (origin) over the ellipse o + a cos t + b sin t (a, b orthogonal).
Cone ellipse_cone(Vec3 o, Vec3 a, Vec3 b) {
    const Vec3 m = normalize(cross(a, b));
    const double k = dot(m, o);
    const Vec3 alpha = (k * a - dot(o, a) * m) / dot(a, a);
    const Vec3 beta = (k * b - dot(o, b) * m) / dot(b, b);
    Cone c;
    c.quadric = true;
    c.s = k > 0 ? m : -m;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) c.M[i][j] = m[i] * m[j] - alpha[i] * alpha[j] - beta[i] * beta[j];
    return c;
}

// An orthonormal frame with row2 = c, turned about c by an irrational angle (so that mesh-aligned
// edges do not line up with the lines).
Frame centred_frame(Vec3 c) {
    return frame_about(c, 0.6180339887498949);  // the golden ratio's fractional part, in radians
}

// The smallest cap about the normalised mean that holds every direction of a polygon.
void bounding_cap(const Vec3* v, int count, Vec3& axis, double& cos_angle) {
    Vec3 sum;
    for (int i = 0; i < count; ++i) sum += normalize(v[i]);
    const double len = length(sum);
    if (!(len > 1e-9 * count)) {  // corners on a great circle: their mean is rounding noise
        axis = {0, 0, 1};
        cos_angle = -1.0;
        return;
    }
    axis = sum / len;
    cos_angle = 1.0;
    for (int i = 0; i < count; ++i) cos_angle = min_of(cos_angle, dot(axis, normalize(v[i])));
}

// Whether direction d lies strictly inside the convex spherical polygon (any winding): on the same
// side of every edge's great circle by more than rounding (edges of no length aside).
bool inside_polygon(const std::vector<Vec3>& v, Vec3 d) {
    int positive = 0, negative = 0, edges = 0;
    for (size_t i = 0; i < v.size(); ++i) {
        const Vec3 edge = cross(v[i], v[(i + 1) % v.size()]);
        const double size = length(edge);
        if (!(size > 1e-12 * length(v[i]) * length(v[(i + 1) % v.size()]))) continue;
        ++edges;
        const double side = dot(edge, d), scale = 1e-9 * size * length(d);
        if (side > scale) ++positive;
        else if (side < -scale) ++negative;
    }
    return edges >= 3 && (positive == edges || negative == edges);
}

// Clips a convex spherical polygon (directions) to the half-space s . w >= 0.
void clip_polygon(const std::vector<Vec3>& in, Vec3 s, std::vector<Vec3>& out) {
    out.clear();
    const size_t n = in.size();
    for (size_t i = 0; i < n; ++i) {
        const Vec3 a = in[i], b = in[(i + 1) % n];
        const double fa = dot(s, a), fb = dot(s, b);
        if (fa >= 0.0) out.push_back(a);
        if ((fa >= 0.0) != (fb >= 0.0)) {
            const Vec3 x = a + (fa / (fa - fb)) * (b - a);
            out.push_back(x);
        }
    }
}

double smoothstep(double x) { return x <= 0.0 ? 0.0 : x >= 1.0 ? 1.0 : x * x * (3.0 - 2.0 * x); }

// Attenuation of a spot lamp for the direction w from the point towards the lamp.
double spot_attenuation(const Light& light, Vec3 w) {
    const Vec3 v = light.spot_rows.to_local(w);
    const double len = length(v);
    if (!(len > 0.0)) return 0.0;
    const double z = v.z / len;
    if (light.spot_smooth <= 0.0) return z > light.spot_cos_half ? 1.0 : 0.0;
    return smoothstep((z - light.spot_cos_half) * light.spot_smooth);
}

// Attenuation of an area lamp's spread for the direction w from the point towards the lamp.
double spread_attenuation(const Light& light, Vec3 w) {
    const double c = -dot(normalize(w), light.direction);
    if (!(c > 0.0)) return 0.0;
    const double tan_angle = std::sqrt(max_of(0.0, 1.0 - c * c)) / c;
    return max_of((light.spread_tan_half - tan_angle) * light.spread_normalisation, 0.0);
}

// The point where the segment a-b crosses the plane m . x = h (both relative to the shade point).
// Note: contour edges and face crossings call this with the same canonically ordered end points,
// so a contour cut at the plane and the face crossings that continue it meet exactly.
Vec3 plane_crossing(Vec3 a, Vec3 b, Vec3 m, double h) {
    const double ma = dot(m, a), mb = dot(m, b);
    return a + ((h - ma) / (mb - ma)) * (b - a);
}

inline double orient(double px, double py, double qx, double qy, double x, double y) {
    return (qx - px) * (y - py) - (qy - py) * (x - px);
}

}  // namespace

// --------------------------------------------------------------------------- scratch types

// A constraint in a piece's frame: sigma = s . (x, y, 1) >= 0 and, if quadric,
// q = (x, y, 1) M (x, y, 1)^T >= 0, M as (xx, yy, zz, xy, xz, yz).
struct LightScratch::Constraint {
    bool quadric;
    double m[6];
    double s[3];
};

struct LightScratch::Piece {
    int light;
    Frame frame;                   // rows e1, e2, c: gnomonic (x, y) = (e1 . w, e2 . w) / (c . w)
    int first_constraint, constraint_count;
    int inner;                     // a spot's inner (unattenuated) cone in frame coordinates, or -1
    Vec3 bound_axis;               // a cap holding the piece
    double bound_cos;
    Vec3 corners[kBoundSides + 8]; // a spherical polygon holding the piece (directions)
    int corner_count;
    bool clipped;                  // visibility stops at the plane clip_normal . x = clip_h (p at 0)
    Vec3 clip_normal;
    double clip_h;
};

struct LightScratch::Line {
    double x, weight, y0, y1;
};

struct LightScratch::Feature {
    double x0, y0, x1, y1;
    int32_t change;  // change of W' when crossing to the left of (x0, y0) -> (x1, y1)
};

struct LightScratch::Crossing {
    double y;
    int32_t line;
    int32_t change;  // change of W' moving towards +y
};

LightScratch::LightScratch() = default;
LightScratch::~LightScratch() = default;
LightScratch::LightScratch(LightScratch&&) noexcept = default;
LightScratch& LightScratch::operator=(LightScratch&&) noexcept = default;

// --------------------------------------------------------------------------- quadrature

void gauss_legendre(int n, std::vector<double>& nodes, std::vector<double>& weights) {
    nodes.assign(size_t(n), 0.0);
    weights.assign(size_t(n), 0.0);
    for (int i = 0; i < (n + 1) / 2; ++i) {
        double x = std::cos(kPi * (i + 0.75) / (n + 0.5));
        double derivative = 1.0;
        for (int iteration = 0; iteration < 100; ++iteration) {
            double p0 = 1.0, p1 = x;
            for (int k = 2; k <= n; ++k) {
                const double p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
                p0 = p1;
                p1 = p2;
            }
            if (n == 1) p1 = x, p0 = 1.0;
            derivative = n * (x * p1 - p0) / (x * x - 1.0);
            const double step = p1 / derivative;
            x -= step;
            if (std::fabs(step) < 1e-16) break;
        }
        nodes[size_t(i)] = -x;
        nodes[size_t(n - 1 - i)] = x;
        weights[size_t(i)] = weights[size_t(n - 1 - i)] = 2.0 / ((1.0 - x * x) * derivative * derivative);
    }
}

// --------------------------------------------------------------------------- the lamp kinds

namespace {

// Everything that describes a lamp's region at one point, before it is cut into pieces.
struct Region {
    Cone cones[8];
    int cone_count = 0;
    std::vector<Vec3>* polygon;  // a convex spherical polygon holding the region
    bool has_inner = false;
    Cone inner;
    bool clipped = false;
    Vec3 clip_normal;
    double clip_h = 0;
    Vec3 centre_hint;            // the lamp's own centre direction: where a fan of pieces starts
    void add(const Cone& c) { cones[cone_count++] = c; }
};

// The polygon of kBoundSides directions around a cap (axis, angle), circumscribing it.
void cap_polygon(Vec3 axis, double cos_angle, std::vector<Vec3>& out) {
    out.clear();
    const Frame f = centred_frame(axis);
    const double sin_angle = std::sqrt(max_of(0.0, 1.0 - cos_angle * cos_angle));
    // Tangent great circles at the cap's boundary meet at an angle atan(tan a / cos(pi / m)).
    const double stretch = 1.0 / std::cos(kPi / kBoundSides);
    for (int k = 0; k < kBoundSides; ++k) {
        const double phi = 2.0 * kPi * (k + 0.5) / kBoundSides;
        const Vec3 side = std::cos(phi) * f.row0 + std::sin(phi) * f.row1;
        // Direction cos_angle * axis + stretch * sin_angle * side (not normalised: any length works).
        out.push_back(cos_angle * axis + (stretch * sin_angle) * side);
    }
}

// How the light of a lamp with no extent reaches a point: along w (unit, towards the lamp), its
// radiance times `scale`, unless the shadow ray p + t ray, 0 < t <= t_max, meets a face.
struct DeltaPath {
    Vec3 w;
    double scale = 1;
    Vec3 ray;
    double t_max = INFINITY;
};

// What a lamp with no extent gives a point: nothing, a path, or (inside a sphere lamp) the whole
// hemisphere, unattenuated and unshadowed.
enum class Delta { None, Path, Hemisphere };

// -- suns: a cap of angular radius `radius` around `direction` (towards the lamp)

bool sun_has_extent(const Light& light) { return light.radius > 0.0; }

bool sun_region(const Light& light, Vec3 p, Vec3 n, Region& region) {
    const double cos_angle = std::cos(min_of(light.radius, 0.5 * kPi));
    const double sin_angle = std::sin(min_of(light.radius, 0.5 * kPi));
    if (dot(n, light.direction) <= -sin_angle) return false;  // below the horizon
    region.add(cap_cone(light.direction, cos_angle));
    cap_polygon(light.direction, cos_angle, *region.polygon);
    region.centre_hint = light.direction;
    return true;
}

Delta sun_delta(const Light& light, Vec3 p, DeltaPath& path) {
    if (light.radius > 0.0) return Delta::None;  // a region: add_pieces
    path.w = light.direction;
    path.ray = path.w;
    return Delta::Path;
}

LampShaft sun_shaft(const Light& light) {
    LampShaft shaft;
    shaft.directional = true;
    shaft.centre = light.direction;
    shaft.tan_angle = light.radius < 89.0 * kPi / 180.0 ? std::tan(light.radius) : INFINITY;
    return shaft;
}

bool no_bounds(const Light&, Vec3&, Vec3&) { return false; }

// -- sphere and disk lamps: a ball of `radius` at `position`; a disk of `radius` that faces the
// point (Cycles' point lamp with soft falloff); a point of no radius

bool round_has_extent(const Light& light) { return light.radius > 0.0; }

// The cap the ball or disk covers from p; `cos_angle` of its angular radius, `h` the distance of
// its clipping plane, and the sine of the angle below the horizon beyond which it is hidden.
bool round_region(const Light& light, Vec3 p, Vec3 n, Region& region, bool sphere) {
    const Vec3 to = light.position - p;
    const double d = length(to);
    if (!(d > 0.0)) return false;
    const Vec3 c = to / d;
    const double r = light.radius;
    if (sphere && d <= r) return false;  // inside: integrate() adds it unshadowed
    double cos_angle, h;
    if (sphere) {
        const double sin_angle = r / d;
        cos_angle = std::sqrt(max_of(0.0, 1.0 - sin_angle * sin_angle));
        h = (d * d - r * r) / d;  // the plane of the circle where the point's view grazes the ball
        if (dot(n, c) <= -sin_angle) return false;
    } else {
        cos_angle = d / std::sqrt(d * d + r * r);
        h = d;
        if (dot(n, c) <= -r / std::sqrt(d * d + r * r)) return false;
    }
    region.add(cap_cone(c, cos_angle));
    cap_polygon(c, cos_angle, *region.polygon);
    region.centre_hint = c;
    region.clipped = true;
    region.clip_normal = c;
    region.clip_h = h * (1.0 - kPlaneOffset);
    return true;
}

bool sphere_region(const Light& light, Vec3 p, Vec3 n, Region& region) { return round_region(light, p, n, region, true); }
bool disk_region(const Light& light, Vec3 p, Vec3 n, Region& region) { return round_region(light, p, n, region, false); }

Delta round_delta(const Light& light, Vec3 p, DeltaPath& path, bool sphere) {
    const Vec3 to = light.position - p;
    const double d2 = dot(to, to);
    if (!(d2 > 0.0)) return Delta::None;
    path.w = to / std::sqrt(d2);
    if (light.radius > 0.0) {
        // Inside a sphere lamp: it fills the hemisphere, unattenuated and (as an approximation)
        // unshadowed, as Cycles samples it from inside.
        return sphere && d2 <= light.radius * light.radius ? Delta::Hemisphere : Delta::None;
    }
    path.scale = 1.0 / d2;
    if (light.spot) path.scale *= spot_attenuation(light, path.w);
    path.ray = to;
    path.t_max = 1.0;
    return Delta::Path;
}

Delta sphere_delta(const Light& light, Vec3 p, DeltaPath& path) { return round_delta(light, p, path, true); }
Delta disk_delta(const Light& light, Vec3 p, DeltaPath& path) { return round_delta(light, p, path, false); }

// The shaft of a lamp whose emitting shape lies in the ball (centre, radius).
LampShaft ball_shaft(Vec3 centre, double radius) {
    LampShaft shaft;
    shaft.centre = centre;
    shaft.radius = radius;
    return shaft;
}

LampShaft round_shaft(const Light& light) { return ball_shaft(light.position, light.radius); }

bool round_bounds(const Light& light, Vec3& lo, Vec3& hi) {
    if (!(light.radius > 0.0)) return false;
    const Vec3 r = {light.radius, light.radius, light.radius};
    lo = light.position - r;
    hi = light.position + r;
    return true;
}

// -- area lamps: a rectangle or an ellipse at `position` with half extents `axis_u`, `axis_v`,
// emitting towards `direction`; a spread of tangent 0 is a collimated beam (a single direction)

bool collimated(const Light& light) { return light.spread && light.spread_tan_half == 0.0; }

bool planar_has_extent(const Light& light) { return !collimated(light); }

bool planar_region(const Light& light, Vec3 p, Region& region, bool rectangle) {
    const Vec3 o = light.position - p;
    const double height = -dot(light.direction, o);  // the point's height over the emitting side
    if (!(height > 0.0)) return false;
    std::vector<Vec3>& polygon = *region.polygon;
    if (rectangle) {
        polygon = {o - light.axis_u - light.axis_v, o + light.axis_u - light.axis_v, o + light.axis_u + light.axis_v,
                   o - light.axis_u + light.axis_v};
    } else {
        region.add(ellipse_cone(o, light.axis_u, light.axis_v));
        polygon.clear();
        const double stretch = 1.0 / std::cos(kPi / kBoundSides);
        for (int k = 0; k < kBoundSides; ++k) {
            const double phi = 2.0 * kPi * (k + 0.5) / kBoundSides;
            polygon.push_back(o + stretch * (std::cos(phi) * light.axis_u + std::sin(phi) * light.axis_v));
        }
    }
    region.centre_hint = o;
    region.clipped = true;
    region.clip_normal = -light.direction;
    region.clip_h = height * (1.0 - kPlaneOffset);
    return true;
}

bool rectangle_region(const Light& light, Vec3 p, Vec3, Region& region) { return planar_region(light, p, region, true); }
bool ellipse_region(const Light& light, Vec3 p, Vec3, Region& region) { return planar_region(light, p, region, false); }

Delta planar_delta(const Light& light, Vec3 p, DeltaPath& path, bool rectangle) {
    if (!collimated(light)) return Delta::None;
    // Collimated: light arrives only along the lamp's normal, from where it covers the point.
    path.w = -light.direction;
    const Vec3 o = light.position - p;
    const double t = dot(o, path.w);
    if (!(t > 0.0)) return Delta::None;
    const Vec3 local = t * path.w - o;
    const double su = dot(local, light.axis_u) / dot(light.axis_u, light.axis_u);
    const double sv = dot(local, light.axis_v) / dot(light.axis_v, light.axis_v);
    const bool inside = rectangle ? std::fabs(su) <= 1.0 && std::fabs(sv) <= 1.0 : su * su + sv * sv <= 1.0;
    if (!inside) return Delta::None;
    path.ray = path.w;
    path.t_max = t * (1.0 - kPlaneOffset);
    return Delta::Path;
}

Delta rectangle_delta(const Light& light, Vec3 p, DeltaPath& path) { return planar_delta(light, p, path, true); }
Delta ellipse_delta(const Light& light, Vec3 p, DeltaPath& path) { return planar_delta(light, p, path, false); }

LampShaft planar_shaft(const Light& light) {
    return ball_shaft(light.position, length(light.axis_u) + length(light.axis_v));
}

bool planar_bounds(const Light& light, Vec3& lo, Vec3& hi) {
    const Vec3 r = abs(light.axis_u) + abs(light.axis_v);
    lo = light.position - r;
    hi = light.position + r;
    return true;
}

// -- emissive polygons: convex, planar, emitting along the normal of their winding (or both sides)

bool polygon_has_extent(const Light& light) { return !collimated(light); }

bool polygon_region(const Light& light, Vec3 p, Vec3, Region& region) {
    const size_t count = light.vertices.size();
    if (count < 3) return false;
    std::vector<Vec3>& polygon = *region.polygon;
    polygon.clear();
    for (Vec3 v : light.vertices) polygon.push_back(v - p);
    Vec3 normal;  // Newell's normal, along the winding
    for (size_t i = 0; i < count; ++i) normal += cross(polygon[i], polygon[(i + 1) % count]);
    const double len = length(normal);
    if (!(len > 0.0)) return false;
    normal = normal / len;
    const double side = -dot(normal, polygon[0]);  // the point's height over the winding's front
    if (side == 0.0 || (!light.two_sided && side < 0.0)) return false;
    for (Vec3 v : polygon) region.centre_hint += v;
    region.clipped = true;
    region.clip_normal = side > 0.0 ? -normal : normal;
    region.clip_h = std::fabs(side) * (1.0 - kPlaneOffset);
    return true;
}

Delta no_delta(const Light&, Vec3, DeltaPath&) { return Delta::None; }

LampShaft polygon_shaft(const Light& light) {
    LampShaft shaft;
    for (Vec3 v : light.vertices) shaft.centre += v;
    if (!light.vertices.empty()) shaft.centre = shaft.centre / double(light.vertices.size());
    for (Vec3 v : light.vertices) shaft.radius = max_of(shaft.radius, length(v - shaft.centre));
    return shaft;
}

bool polygon_bounds(const Light& light, Vec3& lo, Vec3& hi) {
    if (light.vertices.empty()) return false;
    lo = hi = light.vertices[0];
    for (Vec3 v : light.vertices)
        for (int k = 0; k < 3; ++k) lo[k] = min_of(lo[k], v[k]), hi[k] = max_of(hi[k], v[k]);
    return true;
}

// What each kind of lamp is: the one place that maps a Light::Kind to its region, its single
// direction (with no extent), its shaft for the edge filter and the box its faces may cross in.
struct LampKind {
    bool point_like;           ///< radius is a length (scaled with the scene); no radius: an intensity
    bool unit_direction;       ///< `direction` is normalised
    bool exact_polygon;        ///< the region is its polygon (its edges bound it), not a cap or conic inside it
    bool (*has_extent)(const Light&);                           ///< a region of its own, else one direction
    bool (*region)(const Light&, Vec3 p, Vec3 n, Region&);     ///< false: it covers nothing seen from p
    Delta (*delta)(const Light&, Vec3 p, DeltaPath&);          ///< with no extent
    LampShaft (*shaft)(const Light&);                           ///< with an extent, casting shadows
    bool (*bounds)(const Light&, Vec3& lo, Vec3& hi);           ///< a box holding its emitting shape
};

constexpr LampKind kLampKinds[] = {
    /* Distant   */ {false, true, false, sun_has_extent, sun_region, sun_delta, sun_shaft, no_bounds},
    /* Sphere    */ {true, false, false, round_has_extent, sphere_region, sphere_delta, round_shaft, round_bounds},
    /* Disk      */ {true, false, false, round_has_extent, disk_region, disk_delta, round_shaft, round_bounds},
    /* Rectangle */ {false, true, true, planar_has_extent, rectangle_region, rectangle_delta, planar_shaft, planar_bounds},
    /* Ellipse   */ {false, true, false, planar_has_extent, ellipse_region, ellipse_delta, planar_shaft, planar_bounds},
    /* Polygon   */ {false, false, true, polygon_has_extent, polygon_region, no_delta, polygon_shaft, polygon_bounds},
};

const LampKind& lamp_kind(Light::Kind kind) { return kLampKinds[int(kind)]; }

// The bands [2, bands) of a lamp with no extent seen in direction d (radiance x scale x Y_lm(d)),
// or of a uniform radiance over the whole hemisphere of d (the Funk-Hecke factor of a hemisphere).
void add_delta_sh(int bands, Vec3 d, const double radiance[3], double scale, bool hemisphere, double* out) {
    double values[kMaxShBands * kMaxShBands];
    evaluate_sh(bands, d, values);
    const int count = sh_count(2, bands);
    for (int l = 2; l < bands; ++l) {
        const double factor = scale * (hemisphere ? sh_hemisphere_factor(l) : 1.0);
        for (int m = -l; m <= l; ++m)
            for (int c = 0; c < 3; ++c) out[c * count + sh_index(l, m) - 4] += radiance[c] * factor * values[sh_index(l, m)];
    }
}

}  // namespace

// --------------------------------------------------------------------------- set-up

LightIntegrator::LightIntegrator(const Scene& scene, std::vector<Light> lights, int lines, int sh_bands)
    : scene_(scene), lights_(std::move(lights)), lines_(max_of(4, lines)), sh_bands_(sh_bands) {
    if (sh_bands > 2) sh_integrals_ = LatitudeIntegrals(2, sh_bands);
    const Mesh& mesh = scene.mesh();
    const double inverse_scale = 1.0 / mesh.scale;
    const int largest = rule_size(max_of(lines_, kAttenuationPoints));
    gauss_nodes_.resize(size_t(largest) + 1);
    gauss_weights_.resize(size_t(largest) + 1);
    for (int n : kRuleSizes)
        if (n <= largest) gauss_legendre(n, gauss_nodes_[size_t(n)], gauss_weights_[size_t(n)]);
    for (Light& light : lights_) {
        const LampKind& kind = lamp_kind(light.kind);
        // World -> normalised coordinates: positions move, lengths scale; radiance over a region is
        // scale-free, an intensity (W/sr at distance d) is not: I / d^2 keeps its value with d / scale.
        light.position = mesh.to_local(light.position);
        light.axis_u = light.axis_u * inverse_scale;
        light.axis_v = light.axis_v * inverse_scale;
        for (Vec3& v : light.vertices) v = mesh.to_local(v);
        if (kind.point_like) {
            light.radius *= inverse_scale;
            if (light.radius == 0.0)
                for (double& c : light.radiance) c *= inverse_scale * inverse_scale;
        }
        if (kind.unit_direction) light.direction = normalize(light.direction);
        // Faces that may cross the clipping plane inside the lamp: those reaching its ball or its shape.
        light.crossing_faces.clear();
        if (!light.cast_shadow) continue;
        // A region of its own (anything but a sun of no angle, a point or spot of no radius and a
        // collimated area lamp), whose shadow needs the points' contour edges: its shaft.
        if (kind.has_extent(light)) shafts_.push_back(kind.shaft(light));
        Vec3 lo, hi;
        if (!kind.bounds(light, lo, hi)) continue;
        const double pad = 1e-7 * (1.0 + max_abs_component(hi - lo));
        scene.ray_bvh().faces_in_box(lo - Vec3{pad, pad, pad}, hi + Vec3{pad, pad, pad}, light.crossing_faces);
    }
}

bool LightIntegrator::needs_contours(const LightScratch& s) const {
    for (const auto& piece : s.pieces)
        if (lights_[size_t(piece.light)].cast_shadow) return true;
    return false;
}

void LightIntegrator::prepare(Vec3 p, Vec3 n, LightScratch& s) const {
    s.constraints.clear();
    s.pieces.clear();
    s.keep_cones.clear();
    for (size_t i = 0; i < lights_.size(); ++i) add_pieces(int(i), p, n, s);
    for (const auto& piece : s.pieces)
        if (lights_[size_t(piece.light)].cast_shadow) {
            const double c = piece.bound_cos;
            s.keep_cones.push_back({piece.bound_axis, c, std::sqrt(max_of(0.0, 1.0 - c * c))});
        }
}

namespace {

// Adds a cone constraint, in the piece's frame, to the scratch list.
void push_constraint(const Cone& cone, const Frame& f, std::vector<LightScratch::Constraint>& out) {
    LightScratch::Constraint k;
    k.quadric = cone.quadric;
    const Vec3 sf = f.to_local(cone.s);
    k.s[0] = sf.x;
    k.s[1] = sf.y;
    k.s[2] = sf.z;
    if (cone.quadric) {
        const Vec3 rows[3] = {f.row0, f.row1, f.row2};
        double mf[3][3];
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) {
                double v = 0.0;
                for (int a = 0; a < 3; ++a)
                    for (int b = 0; b < 3; ++b) v += rows[i][a] * cone.M[a][b] * rows[j][b];
                mf[i][j] = v;
            }
        k.m[0] = mf[0][0];
        k.m[1] = mf[1][1];
        k.m[2] = mf[2][2];
        k.m[3] = 0.5 * (mf[0][1] + mf[1][0]);
        k.m[4] = 0.5 * (mf[0][2] + mf[2][0]);
        k.m[5] = 0.5 * (mf[1][2] + mf[2][1]);
    } else {
        for (double& v : k.m) v = 0.0;
    }
    out.push_back(k);
}

}  // namespace

void LightIntegrator::add_pieces(int index, Vec3 p, Vec3 n, LightScratch& s) const {
    const Light& light = lights_[size_t(index)];
    const LampKind& kind = lamp_kind(light.kind);
    Region region;
    region.polygon = &s.polygon;
    std::vector<Vec3>& polygon = s.polygon;
    // A delta (no extent): integrate() casts its ray. Else the region it covers, if any.
    if (!kind.has_extent(light) || !kind.region(light, p, n, region)) return;
    const Vec3 centre_hint = region.centre_hint;
    // Polygon edges as half-spaces, oriented inwards (the polygon is convex).
    std::vector<Cone> edges;
    if (kind.exact_polygon) {
        const size_t count = polygon.size();
        Vec3 inside;
        for (Vec3 v : polygon) inside += normalize(v);
        for (size_t i = 0; i < count; ++i) {
            Vec3 s_edge = cross(polygon[i], polygon[(i + 1) % count]);
            if (dot(s_edge, inside) < 0.0) s_edge = -s_edge;
            edges.push_back(half_space(s_edge));
        }
    }
    region.add(half_space(n));  // the hemisphere
    if (light.spot) {
        region.add(spot_cone(light.spot_rows, light.spot_cos_half));
        if (light.spot_smooth > 0.0) {
            const double cos_full = light.spot_cos_half + 1.0 / light.spot_smooth;
            if (cos_full < 1.0) {
                region.has_inner = true;
                region.inner = spot_cone(light.spot_rows, cos_full);
            }
        }
    }
    if (light.spread && light.spread_tan_half > 0.0 && std::isfinite(light.spread_tan_half)) {
        const double half = std::atan(light.spread_tan_half);
        region.add(cap_cone(-light.direction, std::cos(half)));
    }

    // The bounding polygon inside the hemisphere; nothing left: the lamp is below the horizon.
    clip_polygon(polygon, n, s.clipped);
    if (s.clipped.size() < 3) return;
    Vec3 axis;
    double cos_bound;
    bounding_cap(s.clipped.data(), int(s.clipped.size()), axis, cos_bound);

    // Emits one piece with the region's cones plus the extra half-spaces of a spherical triangle.
    auto emit = [&](const Vec3* corners, int corner_count, Vec3 bound_axis, double bound_cos, const Vec3* cut,
                    int cut_count) {
        if (bound_cos < kMinPieceCos) return;
        LightScratch::Piece piece;
        piece.light = index;
        piece.frame = centred_frame(bound_axis);
        piece.first_constraint = int(s.constraints.size());
        for (int k = 0; k < region.cone_count; ++k) push_constraint(region.cones[k], piece.frame, s.constraints);
        for (const Cone& e : edges) push_constraint(e, piece.frame, s.constraints);
        for (int k = 0; k < cut_count; ++k) push_constraint(half_space(cut[k]), piece.frame, s.constraints);
        piece.constraint_count = int(s.constraints.size()) - piece.first_constraint;
        piece.inner = -1;
        if (region.has_inner) {
            piece.inner = int(s.constraints.size());
            push_constraint(region.inner, piece.frame, s.constraints);
        }
        piece.bound_axis = bound_axis;
        piece.bound_cos = bound_cos;
        piece.corner_count = min_of(corner_count, int(sizeof(piece.corners) / sizeof(piece.corners[0])));
        for (int k = 0; k < piece.corner_count; ++k) piece.corners[k] = corners[k];
        piece.clipped = region.clipped;
        piece.clip_normal = region.clip_normal;
        piece.clip_h = region.clip_h;
        s.pieces.push_back(piece);
    };

    if (cos_bound >= kMaxPieceCos && s.clipped.size() <= size_t(kBoundSides + 8)) {
        emit(s.clipped.data(), int(s.clipped.size()), axis, cos_bound, nullptr, 0);
        return;
    }
    // Too wide: a fan of spherical triangles from the centre, each split until it is small enough.
    struct Triangle {
        Vec3 a, b, c;
        int depth;
    };
    std::vector<Triangle> stack;
    // The fan starts at the mean of the corners, or where they have none inside the polygon (a sun
    // of 180 degrees along the normal: its corners lie on a great circle) at the lamp's own centre.
    const bool mean_inside = cos_bound > -1.0 && inside_polygon(s.clipped, axis);
    const Vec3 centre = !mean_inside && length(centre_hint) > 0.0 && inside_polygon(s.clipped, centre_hint)
                            ? normalize(centre_hint)
                            : axis;
    const size_t count = s.clipped.size();
    for (size_t i = 0; i < count; ++i) stack.push_back({centre, normalize(s.clipped[i]), normalize(s.clipped[(i + 1) % count]), 0});
    while (!stack.empty()) {
        const Triangle t = stack.back();
        stack.pop_back();
        const Vec3 corners[3] = {t.a, t.b, t.c};
        Vec3 tri_axis;
        double tri_cos;
        bounding_cap(corners, 3, tri_axis, tri_cos);
        if (tri_cos < kMaxPieceCos && t.depth < kMaxSplitDepth) {
            const Vec3 ab = normalize(t.a + t.b), bc = normalize(t.b + t.c), ca = normalize(t.c + t.a);
            stack.push_back({t.a, ab, ca, t.depth + 1});
            stack.push_back({ab, t.b, bc, t.depth + 1});
            stack.push_back({ca, bc, t.c, t.depth + 1});
            stack.push_back({ab, bc, ca, t.depth + 1});
            continue;
        }
        Vec3 cut[3] = {cross(t.a, t.b), cross(t.b, t.c), cross(t.c, t.a)};
        if (dot(cut[0], t.c) < 0.0)
            for (Vec3& c : cut) c = -c;
        emit(corners, 3, tri_axis, tri_cos, cut, 3);
    }
}

namespace {

// Intersects [lo, hi] with the y where constraint k holds on the line x; false if nothing is left.
bool clip_line(const LightScratch::Constraint& k, double x, double& lo, double& hi) {
    const double s0 = k.s[0] * x + k.s[2], s1 = k.s[1];
    if (s1 > 0.0) lo = max_of(lo, -s0 / s1);
    else if (s1 < 0.0) hi = min_of(hi, -s0 / s1);
    else if (s0 < 0.0) return false;
    if (!(lo < hi)) return false;
    if (!k.quadric) return true;
    // q(y) = A y^2 + 2 B y + C on the line.
    const double A = k.m[1], B = k.m[3] * x + k.m[5], C = (k.m[0] * x + 2.0 * k.m[4]) * x + k.m[2];
    const double scale = std::fabs(k.m[0]) + std::fabs(k.m[1]) + std::fabs(k.m[2]) + std::fabs(k.m[3]) +
                         std::fabs(k.m[4]) + std::fabs(k.m[5]);
    if (std::fabs(A) <= 1e-14 * scale) {
        // Linear: 2 B y + C >= 0.
        if (B > 0.0) lo = max_of(lo, -C / (2.0 * B));
        else if (B < 0.0) hi = min_of(hi, -C / (2.0 * B));
        else if (C < 0.0) return false;
        return lo < hi;
    }
    const double disc = B * B - A * C;
    if (disc <= 0.0) {
        if (A < 0.0) return false;  // q < 0 except at one point
        return true;                // q >= 0 everywhere
    }
    const double root = std::sqrt(disc);
    const double t = -(B + std::copysign(root, B));
    double r1 = t / A, r2 = t != 0.0 ? C / t : -r1;
    if (r1 > r2) std::swap(r1, r2);
    if (A < 0.0) {
        lo = max_of(lo, r1);
        hi = min_of(hi, r2);
        return lo < hi;
    }
    // q >= 0 outside (r1, r2): one ray belongs to the sheet that sigma >= 0 selects.
    const bool left = lo < r1, right = hi > r2;
    if (left && right) {
        const double sigma1 = s0 + s1 * r1, sigma2 = s0 + s1 * r2;
        if (sigma1 >= sigma2) hi = r1;
        else lo = r2;
    } else if (left) {
        hi = min_of(hi, r1);
    } else if (right) {
        lo = max_of(lo, r2);
    } else {
        return false;
    }
    return lo < hi;
}

// Whether (x, y) satisfies constraint k up to a relative tolerance.
bool holds_near(const LightScratch::Constraint& k, double x, double y, double tolerance) {
    const double sigma = k.s[0] * x + k.s[1] * y + k.s[2];
    const double sigma_scale = std::fabs(k.s[0] * x) + std::fabs(k.s[1] * y) + std::fabs(k.s[2]);
    if (sigma < -tolerance * sigma_scale) return false;
    if (!k.quadric) return true;
    const double terms[6] = {k.m[0] * x * x, k.m[1] * y * y, k.m[2], 2 * k.m[3] * x * y, 2 * k.m[4] * x, 2 * k.m[5] * y};
    double q = 0, scale = 0;
    for (double t : terms) q += t, scale += std::fabs(t);
    return q >= -tolerance * scale;
}

// Real roots of a x^2 + b x + c = 0 (a, b, c finite), appended to out.
void quadratic_roots(double a, double b, double c, double out[2], int& count) {
    count = 0;
    const double scale = std::fabs(a) + std::fabs(b) + std::fabs(c);
    if (std::fabs(a) <= 1e-14 * scale) {
        if (b != 0.0) out[count++] = -c / b;
        return;
    }
    const double disc = b * b - 4.0 * a * c;
    if (disc < 0.0) return;
    const double t = -0.5 * (b + std::copysign(std::sqrt(disc), b));
    out[count++] = t / a;
    if (t != 0.0) out[count++] = c / t;
}

}  // namespace

void LightIntegrator::integrate(Vec3 p, Vec3 n, const std::vector<ContourEdge>& contours, LightScratch& s,
                                double out[], LightStats& stats, double* sh_out) const {
    if (sh_bands_ <= 2) sh_out = nullptr;
    const int sh_values = sh_out ? sh_count(2, sh_bands_) : 0;
    for (const Light& light : lights_) add_delta(light, p, n, out, stats, sh_out);
    for (size_t i = 0; i < s.pieces.size(); ++i) {
        double moments[4] = {0, 0, 0, 0};
        if (sh_out) s.sh.begin_piece(sh_integrals_);
        integrate_piece(int(i), p, contours, s, moments, stats, sh_out ? &s.sh : nullptr);
        const LightScratch::Piece& piece = s.pieces[i];
        const Light& light = lights_[size_t(piece.light)];
        const Vec3 first = piece.frame.to_world({moments[1], moments[2], moments[3]});
        for (int c = 0; c < 3; ++c) {
            out[4 * c] += light.radiance[c] * moments[0];
            out[4 * c + 1] += light.radiance[c] * first.x;
            out[4 * c + 2] += light.radiance[c] * first.y;
            out[4 * c + 3] += light.radiance[c] * first.z;
        }
        if (!sh_out) continue;
        s.sh_piece.assign(size_t(sh_values), 0.0);
        s.sh.finish_piece(piece.frame, s.sh_piece.data());
        for (int c = 0; c < 3; ++c)
            for (int k = 0; k < sh_values; ++k) sh_out[c * sh_values + k] += light.radiance[c] * s.sh_piece[size_t(k)];
    }
}

void LightIntegrator::add_delta(const Light& light, Vec3 p, Vec3 n, double out[], LightStats& stats,
                                double* sh_out) const {
    DeltaPath path;
    const Delta delta = lamp_kind(light.kind).delta(light, p, path);
    if (delta == Delta::None) return;
    if (delta == Delta::Hemisphere) {
        for (int c = 0; c < 3; ++c) {
            out[4 * c] += light.radiance[c] * 2.0 * kPi;
            out[4 * c + 1] += light.radiance[c] * kPi * n.x;
            out[4 * c + 2] += light.radiance[c] * kPi * n.y;
            out[4 * c + 3] += light.radiance[c] * kPi * n.z;
        }
        if (sh_out) add_delta_sh(sh_bands_, n, light.radiance, 1.0, true, sh_out);
        return;
    }
    const Vec3 w = path.w, ray = path.ray;
    const double scale = path.scale, t_max = path.t_max;
    const bool shadow = light.cast_shadow;
    if (!(dot(n, w) > 0.0) || scale == 0.0) return;
    if (shadow) {
        // A ray through an edge or vertex (a quad's diagonal) is ambiguous: turn it by a tiny,
        // fixed angle until it is not. Only a point exactly on a shadow's edge can tell the difference.
        const Frame around = centred_frame(normalize(ray));
        const double length_ray = length(ray);
        int crossings = 0;
        for (int attempt = 0; attempt < 7; ++attempt) {
            Vec3 d = ray;
            if (attempt > 0) {
                const double angle = 2.0 * kPi * attempt / 7.0, tilt = 1e-9 * attempt;
                d = ray + (tilt * length_ray) * (std::cos(angle) * around.row0 + std::sin(angle) * around.row1);
            }
            ++stats.rays;
            const RayCount count = scene_.ray_bvh().count_crossings(p, d, t_max);
            crossings = count.crossings;
            if (!count.ambiguous) break;
        }
        if (crossings != 0) return;
    }
    for (int c = 0; c < 3; ++c) {
        const double e = light.radiance[c] * scale;
        out[4 * c] += e;
        out[4 * c + 1] += e * w.x;
        out[4 * c + 2] += e * w.y;
        out[4 * c + 3] += e * w.z;
    }
    if (sh_out) add_delta_sh(sh_bands_, w, light.radiance, scale, false, sh_out);
}

namespace {

// --------------------------------------------------------------------------- a piece, stage by stage

// A piece's region in its gnomonic plane: the constraints that bound it, inside the box of its
// bounding polygon.
struct PlaneRegion {
    const LightScratch::Constraint* k = nullptr;
    int count = 0;
    double x0 = 0, x1 = 0, y0 = 0, y1 = 0;  // the bounding polygon's box, with a margin
    bool any_quadric = false;

    // The chord [lo, hi] of the line at x inside the region; false where the line misses it.
    bool chord(double x, double& lo, double& hi) const {
        lo = y0;
        hi = y1;
        for (int i = 0; i < count; ++i)
            if (!clip_line(k[i], x, lo, hi)) return false;
        return true;
    }
};

// Stage 1: the piece's bounding polygon in the gnomonic plane (where to look for the region);
// false where a corner lies behind the plane.
bool bound_region(const LightScratch::Piece& piece, const LightScratch::Constraint* k, PlaneRegion& region) {
    const Frame& f = piece.frame;
    double X0 = INFINITY, X1 = -INFINITY, Y0 = INFINITY, Y1 = -INFINITY;
    for (int i = 0; i < piece.corner_count; ++i) {
        const Vec3 v = f.to_local(piece.corners[i]);
        if (!(v.z > 0.0)) return false;
        X0 = min_of(X0, v.x / v.z), X1 = max_of(X1, v.x / v.z);
        Y0 = min_of(Y0, v.y / v.z), Y1 = max_of(Y1, v.y / v.z);
    }
    const double margin = 1e-6 * (X1 - X0 + Y1 - Y0) + 1e-300;
    region.k = k;
    region.count = piece.constraint_count;
    region.x0 = X0 - margin, region.x1 = X1 + margin, region.y0 = Y0 - margin, region.y1 = Y1 + margin;
    region.any_quadric = false;
    for (int i = 0; i < region.count; ++i) region.any_quadric |= k[i].quadric;
    return true;
}

// Stage 2: the corners of the region (pairwise crossings of its boundaries), where its chord
// length kinks: their x into `breaks`.
void region_corners(const PlaneRegion& region, std::vector<double>& breaks) {
    const LightScratch::Constraint* k = region.k;
    const int kc = region.count;
    breaks.clear();
    constexpr double kTolerance = 1e-9;
    auto add_if_inside = [&](double x, double y, int a, int b) {
        if (!(std::isfinite(x) && std::isfinite(y))) return;
        for (int i = 0; i < kc; ++i)
            if (i != a && i != b && !holds_near(k[i], x, y, kTolerance)) return;
        if (!holds_near(k[a], x, y, kTolerance) || !holds_near(k[b], x, y, kTolerance)) return;
        breaks.push_back(x);
    };
    for (int a = 0; a < kc; ++a)
        for (int b = a + 1; b < kc; ++b) {
            if (k[a].quadric && k[b].quadric) continue;  // two conics: a quartic; their corner stays a kink
            const auto& line = k[a].quadric ? k[b] : k[a];
            if (!k[a].quadric && !k[b].quadric) {
                const double det = k[a].s[0] * k[b].s[1] - k[a].s[1] * k[b].s[0];
                if (det == 0.0) continue;
                const double x = (-k[a].s[2] * k[b].s[1] + k[a].s[1] * k[b].s[2]) / det;
                const double y = (-k[a].s[0] * k[b].s[2] + k[a].s[2] * k[b].s[0]) / det;
                add_if_inside(x, y, a, b);
                continue;
            }
            const auto& conic = k[a].quadric ? k[a] : k[b];
            const double* m = conic.m;
            double roots[2];
            int count;
            if (std::fabs(line.s[1]) >= std::fabs(line.s[0])) {
                // y = al x + be on the line.
                const double al = -line.s[0] / line.s[1], be = -line.s[2] / line.s[1];
                quadratic_roots(m[0] + m[1] * al * al + 2 * m[3] * al, 2 * (m[1] * al * be + m[3] * be + m[4] + m[5] * al),
                                m[1] * be * be + m[2] + 2 * m[5] * be, roots, count);
                for (int r = 0; r < count; ++r) add_if_inside(roots[r], al * roots[r] + be, a, b);
            } else {
                // x = ga y + de on the line.
                const double ga = -line.s[1] / line.s[0], de = -line.s[2] / line.s[0];
                quadratic_roots(m[0] * ga * ga + m[1] + 2 * m[3] * ga, 2 * (m[0] * ga * de + m[3] * de + m[4] * ga + m[5]),
                                m[0] * de * de + 2 * m[4] * de + m[2], roots, count);
                for (int r = 0; r < count; ++r) add_if_inside(ga * roots[r] + de, roots[r], a, b);
            }
        }
}

// Stage 3: the region's extent [x_lo, x_hi] in x: exact from its corners when its sides are all
// straight, else by bisection on whether a line meets it (the set of such x is an interval: the
// region is convex). False where it is empty.
bool region_extent(const PlaneRegion& region, const std::vector<double>& breaks, double& x_lo, double& x_hi) {
    if (!region.any_quadric) {
        if (breaks.empty()) return false;
        x_lo = *std::min_element(breaks.begin(), breaks.end());
        x_hi = *std::max_element(breaks.begin(), breaks.end());
        return x_hi > x_lo;
    }
    const double X0 = region.x0, X1 = region.x1;
    double inside = NAN, best = 0.0;
    constexpr int kProbes = 17;
    for (int i = 0; i < kProbes; ++i) {
        const double x = X0 + (X1 - X0) * (i + 0.5) / kProbes;
        double lo, hi;
        if (region.chord(x, lo, hi) && hi - lo > best) best = hi - lo, inside = x;
    }
    for (double x : breaks) {
        double lo, hi;
        if (region.chord(x, lo, hi) && hi - lo > best) best = hi - lo, inside = x;
    }
    if (std::isnan(inside)) return false;  // empty (or a sliver thinner than 1/17 of the bound)
    auto bisect = [&](double empty, double full) {
        for (int i = 0; i < 200 && std::fabs(full - empty) > 1e-14 * (X1 - X0); ++i) {
            const double mid = 0.5 * (empty + full);
            double lo, hi;
            (region.chord(mid, lo, hi) ? full : empty) = mid;
        }
        return full;
    };
    x_lo = bisect(X0, inside);
    x_hi = bisect(X1, inside);
    return x_hi > x_lo;
}

// The Gauss-Legendre rules of an integrator (index n: the n-point rule on [-1, 1]).
struct Rules {
    const std::vector<std::vector<double>>& nodes;
    const std::vector<std::vector<double>>& weights;
};

// Stage 4: the lines, in x order: Gauss-Legendre in each stretch between corners (`breaks`, with
// the spread's kink), in the cosine substitution at a conic's tangent (where the chord closes as
// a square root, which x = a + (b - a)(1 - cos t) makes smooth). `lines` per piece in all.
void place_lines(const PlaneRegion& region, double x_lo, double x_hi, std::vector<double>& breaks,
                 std::vector<double>& ends, int lines, const Rules& rules, std::vector<LightScratch::Line>& out) {
    const double width = x_hi - x_lo;
    // A range end is a corner (the chord closes linearly) or a tangent of a conic.
    auto is_corner = [&](double x) {
        for (double b : breaks)
            if (std::fabs(b - x) <= 1e-9 * width) return true;
        return false;
    };
    const bool tangent_lo = region.any_quadric && !is_corner(x_lo), tangent_hi = region.any_quadric && !is_corner(x_hi);
    ends.assign(1, x_lo);
    std::sort(breaks.begin(), breaks.end());
    for (double b : breaks)
        if (b > ends.back() + 1e-9 * width && b < x_hi - 1e-9 * width) ends.push_back(b);
    ends.push_back(x_hi);

    out.clear();
    for (size_t r = 0; r + 1 < ends.size(); ++r) {
        const double a = ends[r], b = ends[r + 1];
        const int count = min_of(int(rules.nodes.size()) - 1, rule_size(max_of(4, int(std::lround(lines * (b - a) / width)))));
        const bool ta = r == 0 && tangent_lo, tb = r + 2 == ends.size() && tangent_hi;
        const std::vector<double>& gx = rules.nodes[size_t(count)];
        const std::vector<double>& gw = rules.weights[size_t(count)];
        for (int j = 0; j < count; ++j) {
            double x, weight;
            if (ta && tb) {
                const double theta = 0.5 * kPi * (1.0 + gx[j]);
                x = 0.5 * (a + b) - 0.5 * (b - a) * std::cos(theta);
                weight = 0.5 * (b - a) * std::sin(theta) * 0.5 * kPi * gw[j];
            } else if (ta || tb) {
                const double theta = 0.25 * kPi * (1.0 + gx[j]);
                const double along = (b - a) * (1.0 - std::cos(theta));
                x = ta ? a + along : b - along;
                weight = (b - a) * std::sin(theta) * 0.25 * kPi * gw[j];
            } else {
                x = 0.5 * (a + b) + 0.5 * (b - a) * gx[j];
                weight = 0.5 * (b - a) * gw[j];
            }
            double lo, hi;
            if (!region.chord(x, lo, hi)) continue;
            out.push_back({x, weight, lo, hi});
        }
    }
    // (The cosine substitution at an upper tangent end runs downwards in x: keep the lines in order.)
    std::sort(out.begin(), out.end(), [](const LightScratch::Line& a, const LightScratch::Line& b) { return a.x < b.x; });
}

// The lamp's light along a line's visible stretches, summed into the piece's moments (the solid
// angle and the first moment, frame coordinates): constant where the radiance is (closed forms),
// by Gauss-Legendre where a spot's blend or an area lamp's spread attenuates it.
class LineIntegrand {
public:
    LineIntegrand(const Light& light, const LightScratch::Piece& piece, const LightScratch& s, const Rules& rules,
                  double moments[4], ShLampSums* sh)
        : light_(light), piece_(piece), s_(s), rules_(rules), moments_(moments), sh_(sh) {
        // A spread's attenuation depends on tan of the angle from the lamp's normal, which has a
        // cone's kink along the normal itself: split the lines there (in x: place_lines; along each
        // line: add_attenuated).
        spread_varies_ = light.spread && light.spread_tan_half > 0.0 && std::isfinite(light.spread_tan_half);
        kink_ = piece.frame.to_local(-light.direction);
        kink_inside_ = spread_varies_ && kink_.z > 0.0;
        spot_varies_ = light.spot && light.spot_smooth > 0.0;
    }

    /// The x of the spread's kink where it lies strictly between x_lo and x_hi (else NAN).
    double kink_between(double x_lo, double x_hi) const {
        return kink_inside_ && x_lo < kink_.x / kink_.z && kink_.x / kink_.z < x_hi ? kink_.x / kink_.z : NAN;
    }

    /// A visible stretch [y0, y1] of a line: constant where the radiance is, attenuated elsewhere.
    void add_visible(const LightScratch::Line& line, double y0, double y1) const {
        if (!(y1 > y0)) return;
        if (spread_varies_) return add_attenuated(line, y0, y1);
        if (!spot_varies_) return add_constant(line, y0, y1, 1.0);
        double lo = y0, hi = y1;
        if (piece_.inner >= 0 && clip_line(s_.constraints[size_t(piece_.inner)], line.x, lo, hi)) {
            add_constant(line, lo, hi, 1.0);
            add_attenuated(line, y0, lo);
            add_attenuated(line, hi, y1);
        } else {
            add_attenuated(line, y0, y1);
        }
    }

private:
    // Integrals along a line of (1, x, y, 1) / R^4 and 1 / R^3 (R^2 = 1 + x^2 + y^2): the solid angle
    // and the first moment (frame coordinates) of [y0, y1] x dx.
    void add_constant(const LightScratch::Line& line, double y0, double y1, double factor) const {
        const double a2 = 1.0 + line.x * line.x, a = std::sqrt(a2);
        auto F = [&](double y, double& f0, double& f1, double& f2) {
            const double r2 = a2 + y * y;
            f0 = y / (a2 * std::sqrt(r2));
            f1 = y / (2.0 * a2 * r2) + std::atan(y / a) / (2.0 * a2 * a);
            f2 = -0.5 / r2;
        };
        double a0, a1, a2_, b0, b1, b2;
        F(y0, a0, a1, a2_);
        F(y1, b0, b1, b2);
        const double w = line.weight * factor;
        moments_[0] += w * (b0 - a0);
        moments_[1] += w * line.x * (b1 - a1);
        moments_[2] += w * (b2 - a2_);
        moments_[3] += w * (b1 - a1);
        if (sh_) sh_->add_stretch(line.x, w, y0, y1);
    }

    void add_attenuated_part(const LightScratch::Line& line, double y0, double y1) const {
        const std::vector<double>& gx = rules_.nodes[kAttenuationPoints];
        const std::vector<double>& gw = rules_.weights[kAttenuationPoints];
        const double a2 = 1.0 + line.x * line.x, half = 0.5 * (y1 - y0), mid = 0.5 * (y0 + y1);
        for (int j = 0; j < kAttenuationPoints; ++j) {
            const double y = mid + half * gx[j];
            const Vec3 w = piece_.frame.to_world({line.x, y, 1.0});
            double att = 1.0;
            if (spot_varies_) att *= spot_attenuation(light_, w);
            if (spread_varies_) att *= spread_attenuation(light_, w);
            const double r2 = a2 + y * y, inv_r4 = 1.0 / (r2 * r2);
            const double g = line.weight * half * gw[j] * att;
            moments_[0] += g * inv_r4 * std::sqrt(r2);
            moments_[1] += g * line.x * inv_r4;
            moments_[2] += g * y * inv_r4;
            moments_[3] += g * inv_r4;
            if (sh_) sh_->add_node(w / std::sqrt(r2), g * inv_r4 * std::sqrt(r2));
        }
    }

    void add_attenuated(const LightScratch::Line& line, double y0, double y1) const {
        if (kink_inside_) {
            // The point of the line nearest to the normal's direction: where (x, y, 1) . kink / R peaks.
            const double denominator = line.x * kink_.x + kink_.z;
            const double nearest = denominator > 0.0 ? kink_.y * (1.0 + line.x * line.x) / denominator : NAN;
            if (y0 < nearest && nearest < y1) {
                add_attenuated_part(line, y0, nearest);
                add_attenuated_part(line, nearest, y1);
                return;
            }
        }
        add_attenuated_part(line, y0, y1);
    }

    const Light& light_;
    const LightScratch::Piece& piece_;
    const LightScratch& s_;
    const Rules& rules_;
    double* moments_;
    ShLampSums* sh_;  // the SH bands beyond 1, or null
    bool spread_varies_ = false, kink_inside_ = false, spot_varies_ = false;
    Vec3 kink_;
};

// Stage 5: what changes W' (faces in front of the clipping plane) inside the box the lines span,
// projected into the piece's plane: the contour edges (cut at the clipping plane) and, where the
// piece is clipped, the faces that cross the clipping plane inside the lamp (W' changes by one
// across the crossing).
void collect_features(const LightScratch::Piece& piece, const Light& light, const Mesh& mesh, Vec3 p,
                      const std::vector<ContourEdge>& contours, double x_lo, double x_hi,
                      const std::vector<LightScratch::Line>& lines, std::vector<LightScratch::Feature>& features) {
    const Frame& f = piece.frame;
    double bx0 = x_lo, bx1 = x_hi, by0 = INFINITY, by1 = -INFINITY;
    for (const auto& line : lines) by0 = min_of(by0, line.y0), by1 = max_of(by1, line.y1);
    {
        const double pad = 1e-7 * (bx1 - bx0 + by1 - by0);
        bx0 -= pad, bx1 += pad, by0 -= pad, by1 += pad;
    }
    // Planes through p bounding the box (normals point inwards), and the clipping plane.
    const Vec3 box_planes[4] = {f.row0 - bx0 * f.row2, bx1 * f.row2 - f.row0, f.row1 - by0 * f.row2, by1 * f.row2 - f.row1};
    const Vec3 m = piece.clip_normal;
    const double h = piece.clip_h;
    // Cuts the segment a-b (relative to p) to the box and appends it, projected, with its change.
    auto add_feature = [&](Vec3 a, Vec3 b, int change) {
        double t0 = 0.0, t1 = 1.0;
        for (const Vec3& g : box_planes) {
            const double fa = dot(g, a), fb = dot(g, b);
            if (fa < 0.0 && fb < 0.0) return;
            if (fa < 0.0) t0 = max_of(t0, fa / (fa - fb));
            else if (fb < 0.0) t1 = min_of(t1, fa / (fa - fb));
        }
        if (!(t1 > t0)) return;
        const Vec3 a1 = t0 > 0.0 ? a + t0 * (b - a) : a, b1 = t1 < 1.0 ? a + t1 * (b - a) : b;
        const double za = dot(f.row2, a1), zb = dot(f.row2, b1);
        if (!(za > 0.0 && zb > 0.0)) return;
        features.push_back({dot(f.row0, a1) / za, dot(f.row1, a1) / za, dot(f.row0, b1) / zb, dot(f.row1, b1) / zb,
                            int32_t(change)});
    };
    features.clear();
    const double cos_keep = piece.bound_cos, sin_keep = std::sqrt(max_of(0.0, 1.0 - cos_keep * cos_keep));
    for (const ContourEdge& e : contours) {
        Vec3 a = e.a - p, b = e.b - p;
        // Quick rejection: the edge's bounding sphere entirely outside the piece's cap.
        const Vec3 mid = 0.5 * (a + b);
        const double radius = 0.5 * length(b - a) * (1 + 1e-9), distance = length(mid);
        if (distance > radius) {
            const double sin_d = radius / distance, cos_d = std::sqrt(max_of(0.0, 1.0 - sin_d * sin_d));
            if (dot(mid, piece.bound_axis) < (cos_keep * cos_d - sin_keep * sin_d - 1e-9) * distance) continue;
        }
        if (piece.clipped) {
            const bool front_a = dot(m, a) < h, front_b = dot(m, b) < h;
            if (!front_a && !front_b) continue;
            if (!front_a) a = plane_crossing(a, b, m, h);
            else if (!front_b) b = plane_crossing(a, b, m, h);
        }
        add_feature(a, b, e.depth_change);
    }
    if (!piece.clipped) return;
    for (uint32_t face : light.crossing_faces) {
        const auto& idx = mesh.faces[face];
        Vec3 v[3];
        bool front[3];
        int fronts = 0;
        for (int i = 0; i < 3; ++i) {
            v[i] = mesh.positions[idx[i]] - p;
            front[i] = dot(m, v[i]) < h;
            fronts += front[i];
        }
        if (fronts == 0 || fronts == 3) continue;
        Vec3 ends[2];
        int count = 0;
        for (int i = 0; i < 3; ++i) {
            const int j = (i + 1) % 3;
            if (front[i] == front[j]) continue;
            // Canonical order (lower welded index first), as the contour edges are cut.
            const bool ordered = idx[i] < idx[j];
            ends[count++] = ordered ? plane_crossing(v[i], v[j], m, h) : plane_crossing(v[j], v[i], m, h);
        }
        if (count != 2) continue;
        int lone = 0;  // a vertex on the front side: the face's part that counts
        while (!front[lone]) ++lone;
        const double side = dot(cross(ends[0], ends[1]), v[lone]);
        if (side == 0.0) continue;
        add_feature(ends[0], ends[1], side > 0.0 ? 1 : -1);
    }
}

// Stage 6: W' at the middle of a central line's chord, from one ray that stops at the clipping
// plane (the next lines out from the centre where a ray is ambiguous). (line, W').
std::pair<size_t, int> anchor_depth(const LightScratch::Piece& piece, const RayBvh& rays, Vec3 p,
                                    const std::vector<LightScratch::Line>& lines, LightStats& stats) {
    const Frame& f = piece.frame;
    const size_t centre = lines.size() / 2;
    size_t anchor_line = centre;
    int depth = 0;
    bool found = false;
    for (size_t attempt = 0; attempt < min_of(8.0, double(lines.size())) && !found; ++attempt) {
        const size_t j = (attempt % 2 == 0) ? centre + attempt / 2 : centre - (attempt + 1) / 2;
        if (j >= lines.size()) continue;
        const auto& line = lines[j];
        const Vec3 d = f.to_world({line.x, 0.5 * (line.y0 + line.y1), 1.0});
        double t_max = INFINITY;
        if (piece.clipped) {
            const double md = dot(piece.clip_normal, d);
            if (!(md > 0.0)) continue;
            t_max = piece.clip_h / md;
        }
        ++stats.rays;
        const RayCount count = rays.count_crossings(p, d, t_max);
        if (attempt == 0 || !count.ambiguous) {
            anchor_line = j;
            depth = count.crossings;
        }
        found = !count.ambiguous;
    }
    return {anchor_line, depth};
}

// Stage 7: W' at each chord's middle M_j, carried along the chain M_anchor -> M_j through the
// middles of the lines between (inside the region: it is convex), and the crossings of each line;
// then each line's stretches where W' = 0, integrated. Each feature is tested only against the
// lines and chain links its x range spans.
void integrate_visible(LightScratch& s, size_t anchor_line, int anchor_depth, const LineIntegrand& integrand) {
    const size_t count = s.lines.size();
    s.link_change.assign(count, 0);  // [j]: change of W' from M_{j-1} to M_j
    s.crossings.clear();
    auto first_line_at_or_after = [&](double x) {
        return size_t(std::lower_bound(s.lines.begin(), s.lines.end(), x,
                                       [](const LightScratch::Line& l, double v) { return l.x < v; }) -
                      s.lines.begin());
    };
    for (const auto& e : s.features) {
        const double lo = min_of(e.x0, e.x1), hi = max_of(e.x0, e.x1);
        const size_t i0 = first_line_at_or_after(lo), i1 = first_line_at_or_after(hi);
        // Lines with lo <= x < hi (half-open: a vertex on a line counts once along a chain of features).
        for (size_t j = i0; j < i1; ++j) {
            const auto& line = s.lines[j];
            const double y = line.x == e.x0 ? e.y0 : line.x == e.x1 ? e.y1 : e.y0 + (line.x - e.x0) * (e.y1 - e.y0) / (e.x1 - e.x0);
            if (y < line.y0 || y > line.y1) continue;
            s.crossings.push_back({y, int32_t(j), e.x1 > e.x0 ? e.change : -e.change});
        }
        // Links from M_{j-1} to M_j whose x span meets the feature's.
        for (size_t j = max_of(1.0, double(i0)); j <= min_of(double(count - 1), double(i1)); ++j) {
            const auto& a = s.lines[j - 1];
            const auto& b = s.lines[j];
            const double ax = a.x, ay = 0.5 * (a.y0 + a.y1), bx = b.x, by = 0.5 * (b.y0 + b.y1);
            const bool p_side = orient(ax, ay, bx, by, e.x0, e.y0) >= 0.0;
            const bool q_side = orient(ax, ay, bx, by, e.x1, e.y1) >= 0.0;
            if (p_side == q_side) continue;
            const bool a_side = orient(e.x0, e.y0, e.x1, e.y1, ax, ay) >= 0.0;
            const bool b_side = orient(e.x0, e.y0, e.x1, e.y1, bx, by) >= 0.0;
            if (a_side == b_side) continue;
            s.link_change[j] += b_side ? e.change : -e.change;
        }
    }
    std::sort(s.crossings.begin(), s.crossings.end(), [](const LightScratch::Crossing& u, const LightScratch::Crossing& v) {
        return u.line != v.line ? u.line < v.line : u.y < v.y;
    });
    s.middle_depth.assign(count, 0);
    s.middle_depth[anchor_line] = anchor_depth;
    for (size_t j = anchor_line + 1; j < count; ++j) s.middle_depth[j] = s.middle_depth[j - 1] + s.link_change[j];
    for (size_t j = anchor_line; j-- > 0;) s.middle_depth[j] = s.middle_depth[j + 1] - s.link_change[j + 1];
    auto crossing = s.crossings.begin();
    for (size_t j = 0; j < count; ++j) {
        const auto& line = s.lines[j];
        const auto first = crossing;
        while (crossing != s.crossings.end() && crossing->line == int32_t(j)) ++crossing;
        const auto last = crossing;
        const double my = 0.5 * (line.y0 + line.y1);
        const int depth = s.middle_depth[j];
        if (first == last) {
            if (depth == 0) integrand.add_visible(line, line.y0, line.y1);
            continue;
        }
        const auto split = std::upper_bound(first, last, my,
                                            [](double y, const LightScratch::Crossing& c) { return y < c.y; });
        int up = depth;
        double t = my;
        for (auto c = split; c != last; ++c) {
            if (up == 0) integrand.add_visible(line, t, c->y);
            up += c->change;
            t = c->y;
        }
        if (up == 0) integrand.add_visible(line, t, line.y1);
        int down = depth;
        t = my;
        for (auto c = split; c != first;) {
            --c;
            if (down == 0) integrand.add_visible(line, c->y, t);
            down -= c->change;
            t = c->y;
        }
        if (down == 0) integrand.add_visible(line, line.y0, t);
    }
}

}  // namespace

void LightIntegrator::integrate_piece(int index, Vec3 p, const std::vector<ContourEdge>& contours,
                                      LightScratch& s, double moments[4], LightStats& stats, ShLampSums* sh) const {
    const LightScratch::Piece& piece = s.pieces[size_t(index)];
    const Light& light = lights_[size_t(piece.light)];
    const Rules rules{gauss_nodes_, gauss_weights_};
    PlaneRegion region;
    if (!bound_region(piece, s.constraints.data() + piece.first_constraint, region)) return;
    region_corners(region, s.breaks);
    double x_lo, x_hi;
    if (!region_extent(region, s.breaks, x_lo, x_hi)) return;
    const LineIntegrand integrand(light, piece, s, rules, moments, sh);
    const double kink = integrand.kink_between(x_lo, x_hi);
    if (!std::isnan(kink)) s.breaks.push_back(kink);
    place_lines(region, x_lo, x_hi, s.breaks, s.ends, lines_, rules, s.lines);
    if (s.lines.empty()) return;
    ++stats.pieces;
    if (!light.cast_shadow) {
        for (const auto& line : s.lines) integrand.add_visible(line, line.y0, line.y1);
        return;
    }
    collect_features(piece, light, scene_.mesh(), p, contours, x_lo, x_hi, s.lines, s.features);
    stats.features += int32_t(s.features.size());
    const auto [anchor_line, anchor_depth_value] = anchor_depth(piece, scene_.ray_bvh(), p, s.lines, stats);
    if (s.features.empty()) {
        if (anchor_depth_value != 0) return;
        for (const auto& line : s.lines) integrand.add_visible(line, line.y0, line.y1);
        return;
    }
    integrate_visible(s, anchor_line, anchor_depth_value, integrand);
}

namespace {

// Distance from m to the segment from a to b.
double segment_distance(Vec3 m, Vec3 a, Vec3 b) {
    const Vec3 d = b - a;
    const double dd = dot(d, d);
    const double t = dd > 0.0 ? std::clamp(dot(m - a, d) / dd, 0.0, 1.0) : 0.0;
    return length(m - (a + t * d));
}

// Whether the ball (m, r) may meet what lies between a point within `radius` of `centre` and the lamp.
bool meets_shaft(const LampShaft& shaft, Vec3 centre, double radius, Vec3 m, double r) {
    if (shaft.directional) {
        if (!std::isfinite(shaft.tan_angle)) return true;
        // Along the sun's direction s, off it q: a point of the set lies at q <= radius + (s + radius) tan.
        const Vec3 v = m - centre;
        const double s = dot(v, shaft.centre);
        const double q = length(v - s * shaft.centre);
        if (s + r < -radius * (1 + 1e-9) - 1e-12) return false;
        const double reach = radius + r + max_of(0.0, s + r + radius) * shaft.tan_angle;
        return q <= reach * (1 + 1e-9) + 1e-12;
    }
    // The convex hull of the two balls lies inside the capsule of the larger radius.
    const double reach = max_of(radius, shaft.radius) + r;
    const double slack = 1e-9 * (reach + length(shaft.centre - centre)) + 1e-12;
    return segment_distance(m, centre, shaft.centre) <= reach + slack;
}

bool meets_any_shaft(const std::vector<LampShaft>& shafts, Vec3 centre, double radius, const ContourEdge& edge) {
    const Vec3 m = 0.5 * (edge.a + edge.b);
    const double r = 0.5 * length(edge.b - edge.a);
    for (const LampShaft& shaft : shafts)
        if (meets_shaft(shaft, centre, radius, m, r)) return true;
    return false;
}

// Whether the ball (middle, radius) seen from p may reach into one of the cones: within a cone's
// angle plus the ball's angular radius asin(radius / distance) of its axis, that is
// dot(v, axis) >= cos_angle sqrt(distance^2 - radius^2) - sin_angle radius (v = middle - p), with
// a slack of 1e-9 |v|_1 (at least 1e-9 distance); squared where both sides have a sign.
bool reaches_cone(Vec3 middle, double radius, Vec3 p, const std::vector<KeepCone>& cones) {
    const Vec3 v = middle - p;
    const double d2 = dot(v, v), r2 = radius * radius;
    if (!(d2 > r2)) return true;
    const double slack = 1e-9 * (std::fabs(v.x) + std::fabs(v.y) + std::fabs(v.z));
    const double tangent2 = d2 - r2;  // the tangent length squared
    for (const KeepCone& cone : cones) {
        const double left = dot(v, cone.axis) + cone.sin_angle * radius + slack;
        const double c = cone.cos_angle;
        if (c <= 0.0 ? (left >= 0.0 || c * c * tangent2 >= left * left) : (left >= 0.0 && c * c * tangent2 <= left * left))
            return true;
    }
    return false;
}

}  // namespace

void LampEdgeFilter::assign(const ContourCandidates& candidates, const std::vector<LampShaft>& shafts, Vec3 centre,
                            double radius) {
    resolved_.clear();
    unresolved_.clear();
    resolved_balls_.clear();
    unresolved_balls_.clear();
    auto ball = [](const ContourEdge& edge) {
        return Kept{0.5 * (edge.a + edge.b), 0.5 * length(edge.b - edge.a) * (1 + 1e-9)};
    };
    for (const ContourEdge* edge : candidates.resolved)
        if (meets_any_shaft(shafts, centre, radius, *edge)) {
            resolved_.push_back(edge);
            resolved_balls_.push_back(ball(*edge));
        }
    for (const UnresolvedEdge* edge : candidates.unresolved)
        if (meets_any_shaft(shafts, centre, radius, edge->edge)) {
            unresolved_.push_back(edge);
            unresolved_balls_.push_back(ball(edge->edge));
        }
}

void LampEdgeFilter::select(Vec3 p, const std::vector<KeepCone>& cones, std::vector<ContourEdge>& out) const {
    if (cones.empty()) return;
    for (size_t i = 0; i < resolved_.size(); ++i)
        if (reaches_cone(resolved_balls_[i].middle, resolved_balls_[i].radius, p, cones)) out.push_back(*resolved_[i]);
    for (size_t i = 0; i < unresolved_.size(); ++i) {
        const UnresolvedEdge* edge = unresolved_[i];
        // Mesh's depth_change: each face adds or removes itself by its facing (zero counts as front).
        const int side1 = plane_value(edge->plane1, p) >= 0.0 ? 1 : -1;
        const int side2 = plane_value(edge->plane2, p) >= 0.0 ? 1 : -1;
        const int change = -(edge->sigma1 * side1 + edge->sigma2 * side2);
        if (change == 0 || !reaches_cone(unresolved_balls_[i].middle, unresolved_balls_[i].radius, p, cones)) continue;
        out.push_back(edge->edge);
        out.back().depth_change = change;
    }
}

}  // namespace sb
