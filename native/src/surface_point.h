#pragma once
/// \file surface_point.h
/// Where integration starts when a shade point lies on the surface: its own face, the neighbours it
/// shares an edge or vertex with, or another surface that it rests on (the contact rule).
///
/// The rule follows Cycles, whose rays start at the shade point itself, skip only the face they
/// start on, and are blocked by anything they meet at t >= 0 (measured with bpy 5.0.1 on exactly
/// representable scenes, see tests/test_hard_contact.py: a cube resting on a floor, a face flush
/// against a wall, a quad on a coplanar quad of either orientation all bake to AO 0; a gap of 1e-7
/// above the floor gives 0, 1e-7 below it gives 1).
///
/// - A face *touches* p when p lies within the rounding tolerance of the face's closed triangle:
///   within touch_tolerance() of its plane (plus the plane's own rounding, plane_error()) and at
///   most touch_tolerance() outside its edges. The tolerance follows the inputs' rounding, so it
///   grows with the distance from the origin relative to the scene's size.
/// - Contact: two surfaces meet at p when p lies in the interior of a touching face (farther than
///   the tolerance inside all of its edges) and another face touches p too (a surface never puts
///   two faces through an interior point of one of them), or when the touching faces have no
///   (welded) vertex in common (they are not the fan of one vertex or edge: p lies where an edge
///   or vertex of one surface meets another surface). Whichever surface p belongs to, a ray from p
///   meets the other at t = 0, so p is fully occluded and every integral is zero.
/// - Otherwise (p touches one face, or only faces that share the vertex or edge it lies on) p is
///   taken at the limit from the side its normal points to, and from the front of touching faces
///   parallel to the normal: it is moved off by the shortest step whose facings are robust, and at
///   least 1e-11 of the scene's half-size (what the projection of the touching faces' edges and
///   the anchoring ray resolve). A face that this step would pass through is closer than that, so
///   p touches it: contact. Geometry that comes closer to p than about 100 steps without lying in
///   its way shifts the result by about step / distance.

#include <cstdint>
#include <vector>

#include "mesh.h"
#include "ray_bvh.h"

namespace sb {

/// How a shade point relates to the surface; the values are written out as a point statistic.
enum class SurfaceContact : int32_t {
    Free = 0,      ///< no face touches the point: integrated where it is
    MovedOff = 1,  ///< on its face(s): moved off them towards its normal
    Touching = 2,  ///< two surfaces meet at the point: fully occluded
};

/// The point to integrate from (normalised coordinates) and how it was found.
struct ShadeOrigin {
    Vec3 position;
    SurfaceContact contact = SurfaceContact::Free;
};

/// Reusable buffers of place_shade_point (one per worker thread).
struct SurfaceScratch {
    std::vector<uint32_t> candidates;
    std::vector<uint32_t> touching;
};

/// Rounding unit of a point and of the scene's planes near it, in normalised coordinates: an input
/// coordinate of magnitude M carries an error of about 2^-53 M, and normalisation divides it by the
/// scene's scale.
double rounding_unit(const Mesh& mesh, Vec3 world_point);

/// Distance (normalised coordinates) within which a face touches the point: 32 rounding units.
double touch_tolerance(const Mesh& mesh, Vec3 world_point);

/// Applies the contact rule above to a shade point (world space) with unit normal `normal`.
ShadeOrigin place_shade_point(const Mesh& mesh, const RayBvh& rays, Vec3 world_point, Vec3 normal,
                              SurfaceScratch& scratch);

/// Where a shade point lifted off its face (`lifted`, world space: the shadow terminator offset moves
/// points of smooth triangles onto the smooth surface their normals describe) is integrated from,
/// given the point on the face it was lifted from (`surface`). The lift stands for the rays that
/// Cycles starts from the smooth surface, those that graze the face; every other ray starts on the
/// face itself, so the lift must not carry the point through a surface it does not cross there (a
/// model's foot vertex, nudged a hair above the floor and lifted along its downward normal, would
/// otherwise look out from under the floor). Returns `lifted` when no face lies between the two;
/// `surface` when another surface touches it there (the contact rule then decides); otherwise the
/// point halfway from `surface` to the first face in the way. The faces that touch `surface` (its
/// own, and the fan of the edge or vertex it lies on) do not count.
Vec3 clear_lift(const Mesh& mesh, const RayBvh& rays, Vec3 surface, Vec3 lifted, SurfaceScratch& scratch);

}  // namespace sb
