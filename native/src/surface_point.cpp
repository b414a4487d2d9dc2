#include "surface_point.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

namespace sb {
namespace {

// A face touches p within this many rounding units: the point's own rounding (a barycentric
// combination, about 3 units), its normalisation and the plane's evaluation (a few more each).
constexpr double kTouchUnits = 32.0;

// Shortest move off the surface (normalised coordinates, where the scene spans [-1, 1]). The edges
// of the touching faces then pass this close to the point, and their arcs come from differences of
// coordinates near 1, so they lose about 1e-16 / step of their direction (here 1e-5); and the
// anchoring ray counts a face within 1e-12 of its origin as ambiguous (ray_bvh.cpp).
constexpr double kMinStep = 1e-11;

// After the move the point lies this many tolerances in front of (or behind) each touching face.
constexpr double kClearance = 4.0;

// Weight of the touching faces' mean normal in the direction of the move: decides the side of faces
// parallel to the shading normal, leaves the side of every other face to the normal.
constexpr double kFrontWeight = 1e-2;

struct Touch {
    bool touches = false;
    bool interior = false;
};

// Whether face f touches p (normalised coordinates), and whether p lies in its interior.
Touch touch(const Mesh& mesh, uint32_t f, Vec3 p, double tolerance) {
    const Vec4& plane = mesh.planes[f];
    const Vec3 corner[3] = {mesh.positions[mesh.faces[f][0]], mesh.positions[mesh.faces[f][1]],
                            mesh.positions[mesh.faces[f][2]]};
    if (!(std::fabs(plane_value(plane, p)) <= tolerance + plane_error(corner[0], corner[1], corner[2]))) return {};
    // Signed distance of p from each edge's line within the face's plane, positive inside.
    const Vec3 m = {plane.x, plane.y, plane.z};
    double inside = INFINITY;
    for (int k = 0; k < 3; ++k) {
        const Vec3 edge = corner[(k + 1) % 3] - corner[k];
        inside = min_of(inside, dot(cross(edge, p - corner[k]), m) / length(edge));
    }
    return {inside >= -tolerance, inside > tolerance};
}

// Whether the segment from p to q meets face f (closed, within the tolerance).
bool segment_meets(const Mesh& mesh, uint32_t f, Vec3 p, Vec3 q, double tolerance) {
    const Vec4& plane = mesh.planes[f];
    const auto& face = mesh.faces[f];
    const double slack =
        tolerance + plane_error(mesh.positions[face[0]], mesh.positions[face[1]], mesh.positions[face[2]]);
    const double hp = plane_value(plane, p), hq = plane_value(plane, q);
    if ((hp > slack && hq > slack) || (hp < -slack && hq < -slack)) return false;
    const double t = hp == hq ? 1.0 : min_of(1.0, max_of(0.0, hp / (hp - hq)));
    return touch(mesh, f, p + t * (q - p), tolerance).touches || touch(mesh, f, q, tolerance).touches;
}

// Whether the faces have a (welded) vertex in common: the fan of one vertex or edge of a surface.
bool share_a_corner(const Mesh& mesh, const std::vector<uint32_t>& faces) {
    for (uint32_t corner : mesh.faces[faces[0]]) {
        bool shared = true;
        for (size_t i = 1; i < faces.size() && shared; ++i) {
            const auto& other = mesh.faces[faces[i]];
            shared = std::find(other.begin(), other.end(), corner) != other.end();
        }
        if (shared) return true;
    }
    return false;
}

// How far from p a face may lie to touch it or be in the way of the shortest move off the surface.
double touch_reach(const Mesh& mesh, double tolerance) {
    return max_of(8.0 * tolerance, 2.0 * kMinStep) + mesh.max_plane_error;
}

// Collects into scratch.touching the faces that touch p (the faces within touch_reach() of p stay in
// scratch.candidates); returns whether two surfaces meet at p (the contact rule of the header).
bool touching_faces(const Mesh& mesh, const RayBvh& rays, Vec3 p, double tolerance, SurfaceScratch& scratch) {
    const double reach = touch_reach(mesh, tolerance);
    scratch.candidates.clear();
    scratch.touching.clear();
    if (!rays.faces_near(p, reach, scratch.candidates)) return false;
    bool interior = false;
    for (uint32_t f : scratch.candidates) {
        const Touch t = touch(mesh, f, p, tolerance);
        if (!t.touches) continue;
        scratch.touching.push_back(f);
        interior |= t.interior;
    }
    if (scratch.touching.empty()) return false;
    return (interior && scratch.touching.size() >= 2) || !share_a_corner(mesh, scratch.touching);
}

}  // namespace

double rounding_unit(const Mesh& mesh, Vec3 world_point) {
    const double magnitude = max_abs_component(world_point) + max_abs_component(mesh.centre);
    return DBL_EPSILON * (magnitude / mesh.scale + 2.0);
}

double touch_tolerance(const Mesh& mesh, Vec3 world_point) { return kTouchUnits * rounding_unit(mesh, world_point); }

ShadeOrigin place_shade_point(const Mesh& mesh, const RayBvh& rays, Vec3 world_point, Vec3 normal,
                              SurfaceScratch& scratch) {
    const Vec3 p = mesh.to_local(world_point);
    const double tolerance = touch_tolerance(mesh, world_point);
    // Candidates (kept in scratch.candidates): every face that could touch p or lie in the way of
    // the shortest move.
    const double reach = touch_reach(mesh, tolerance);
    if (touching_faces(mesh, rays, p, tolerance, scratch)) return {p, SurfaceContact::Touching};
    if (scratch.touching.empty()) return {p, SurfaceContact::Free};
    Vec3 front;
    for (uint32_t f : scratch.touching) front += Vec3{mesh.planes[f].x, mesh.planes[f].y, mesh.planes[f].z};

    // The limit from the normal's side: a step that leaves every touching face kClearance
    // tolerances behind (their planes' own rounding included), and at least kMinStep.
    const Vec3 away = length(front) > 0.0 ? normal + kFrontWeight * normalize(front) : normal;
    double step = kMinStep;
    for (uint32_t f : scratch.touching) {
        const auto& face = mesh.faces[f];
        const double slack =
            tolerance + plane_error(mesh.positions[face[0]], mesh.positions[face[1]], mesh.positions[face[2]]);
        const double along = std::fabs(away.x * mesh.planes[f].x + away.y * mesh.planes[f].y + away.z * mesh.planes[f].z);
        step = max_of(step, kClearance * slack / max_of(along, 1e-3));
    }
    const Vec3 moved = p + step * away;

    // A face in the way of that step is closer to p than the step resolves: p touches it.
    const double sweep = step * length(away) + tolerance + mesh.max_plane_error;
    if (sweep > reach) {
        scratch.candidates.clear();
        rays.faces_near(p, sweep, scratch.candidates);
    }
    for (uint32_t f : scratch.candidates) {
        if (std::find(scratch.touching.begin(), scratch.touching.end(), f) != scratch.touching.end()) continue;
        if (segment_meets(mesh, f, p, moved, tolerance)) return {p, SurfaceContact::Touching};
    }
    return {moved, SurfaceContact::MovedOff};
}

Vec3 clear_lift(const Mesh& mesh, const RayBvh& rays, Vec3 surface, Vec3 lifted, SurfaceScratch& scratch) {
    const Vec3 s = mesh.to_local(surface), q = mesh.to_local(lifted);
    const double lift = length(q - s);
    if (!(lift > 0.0)) return lifted;
    const double tolerance = touch_tolerance(mesh, surface);
    if (touching_faces(mesh, rays, s, tolerance, scratch)) return surface;

    // The first face other than those touching s that the segment s -> q meets (closed, within the
    // tolerance), as a fraction of the way.
    std::vector<uint32_t>& near = scratch.candidates;
    near.clear();
    rays.faces_near(s, lift + tolerance + mesh.max_plane_error, near);
    double first = INFINITY;
    for (uint32_t f : near) {
        if (std::find(scratch.touching.begin(), scratch.touching.end(), f) != scratch.touching.end()) continue;
        const Vec4& plane = mesh.planes[f];
        const auto& face = mesh.faces[f];
        const double slack =
            tolerance + plane_error(mesh.positions[face[0]], mesh.positions[face[1]], mesh.positions[face[2]]);
        const double hs = plane_value(plane, s), hq = plane_value(plane, q);
        if ((hs > slack && hq > slack) || (hs < -slack && hq < -slack)) continue;
        if (std::fabs(hs - hq) <= slack) {
            // Note: a segment within rounding of the face's plane; if it reaches the face at all, the
            // point cannot be lifted along it.
            if (touch(mesh, f, q, tolerance).touches || touch(mesh, f, 0.5 * (s + q), tolerance).touches) first = 0.0;
            continue;
        }
        const double t = min_of(1.0, max_of(0.0, hs / (hs - hq)));
        if (t < first && touch(mesh, f, s + t * (q - s), tolerance).touches) first = t;
    }
    if (!(first < INFINITY)) return lifted;
    return surface + (0.5 * first) * (lifted - surface);
}

}  // namespace sb
