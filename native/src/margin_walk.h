// The walk of Blender's Adjacent Faces bake margin (render/intern/texture_margin.cc) over the empty
// texels of a UV image: which island texel each margin texel's shortest path starts from.
#pragma once

#include <cstdint>

namespace sb {

/// Marks a texel the walk did not reach (MarginWalk's direction image).
constexpr uint8_t kMarginUnreached = 255;

/// Walks from the islands of `covered` (width x height, row-major, nonzero where a texel was baked;
/// `owner`: the polygon of each baked texel, < 0 for none) over the empty texels, as Blender's Dijkstra does it, ties included:
/// the texels beside an island seeded in row order (each with the first of the eight directions
/// (-1,0) (-1,-1) (0,-1) (1,-1) (1,0) (1,1) (0,1) (-1,1) that has an island texel behind it, the row
/// bound being the image's width as in Blender), steps of 2 along an axis and 3 along a diagonal,
/// the seed list used as a libstdc++ binary heap without being made one, relaxations strictly
/// shorter only, up to a distance of 2 (margin + 1).  Writes `direction_out` (width x height): the
/// index of the direction of the step that reached each texel (the texel it came from is the texel
/// minus that step), kMarginUnreached where the walk did not reach.  The result does not depend on
/// the platform's standard library: the heap operations are written out here.
void margin_walk(const uint8_t* covered, const int32_t* owner, int32_t width, int32_t height, int32_t margin,
                 uint8_t* direction_out);

}  // namespace sb
