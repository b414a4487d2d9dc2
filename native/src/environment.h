#pragma once
/// \file environment.h
/// Textured environments: an equirectangular radiance map turned into summed-area tables along the
/// isolines of a fixed world frame (the paper's all-frequency diffuse path). The radiance is taken
/// as constant over each table cell (its box-filtered average), and the geometric factor
/// (1, omega) d omega is integrated exactly inside a cell, so a constant map reproduces the
/// closed-form uniform path to rounding.

#include <cstdint>
#include <vector>

#include "isolines.h"
#include "thread_pool.h"
#include "vec.h"

namespace sb {

/// An equirectangular RGB radiance map: row 0 looks up (+Z), the centre column looks along +X, and
/// column index grows with decreasing azimuth atan2(y, x), as in Blender's Environment Texture.
class EquirectMap {
public:
    EquirectMap(const float* rgb, int height, int width) : rgb_(rgb), height_(height), width_(width) {}

    /// Bilinearly interpolated radiance in a (world) direction.
    void sample(Vec3 direction, double out[3]) const;

private:
    const float* rgb_;
    int height_, width_;
};

/// Radiance moments: for each colour channel c, out[4c] = integral of L and out[4c + 1 .. 3] the
/// integral of L omega (frame coordinates).
constexpr int kRadianceMoments = 12;

/// Summed-area tables of radiance along every isoline octant of the world frame.
class EnvironmentTable {
public:
    /// Tabulates `map` seen through `frame` (world = frame.to_world(frame coordinates)), one isoline
    /// per task on `pool`.
    EnvironmentTable(const IsolineTable& isolines, const Frame& frame, const EquirectMap& map, int map_width,
                     ThreadPool& pool);

    /// Adds weight * (integral over t in [t0, t1] of isoline `line`'s octant) to out.
    /// `octant` = (sy < 0) + 2 * (sz < 0); at0/at1 are the line primitives at t0 and t1.
    void add_octant_radiance(int line, int octant, double t0, const LinePrimitives& at0, double t1,
                             const LinePrimitives& at1, double weight, double out[kRadianceMoments]) const;

    /// Number of cells along one isoline octant.
    int cells() const { return cells_; }

    /// The box-filtered RGB radiance of cell `cell` (t in [cell, cell + 1] x w / cells) of an isoline octant.
    const float* cell_radiance(int line, int octant, int cell) const {
        return &radiance_[((size_t(line) * 4 + size_t(octant)) * size_t(cells_) + size_t(cell)) * 3];
    }

private:
    void cumulative(int line, int octant, double t, const LinePrimitives& at, double out[kRadianceMoments]) const;

    const IsolineTable& isolines_;
    int cells_;
    std::vector<double> cell_width_;             // per isoline: w / cells
    std::vector<LinePrimitives> boundary_prims_; // per isoline, per cell boundary
    std::vector<double> cumulative_;             // per isoline octant, per boundary, 12 moments
    std::vector<float> radiance_;                // per isoline octant, per cell, RGB
};

}  // namespace sb
