#pragma once
/// \file sh_lamps.h
/// The SH bands [2, bands) of a lamp's region (lights.h). A region piece is integrated on lines
/// x = const of its gnomonic plane: the directions (x, y, 1) / R, R^2 = 1 + x^2 + y^2, of one line
/// are a meridian of the frame whose pole is the piece frame's y axis (x' = z, y' = x, z' = y):
/// azimuth (cos, sin) = (1, x) / a, a^2 = 1 + x^2, latitude sine y / R and cosine a / R, and
/// dy / R^3 = dz' / a^2. So a stretch of constant radiance integrates every band exactly
/// (MeridianSums); where a spot's blend or an area lamp's spread attenuates the light, the bands
/// follow the moments' Gauss-Legendre nodes.

#include <vector>

#include "sh_basis.h"
#include "sh_rotation.h"

namespace sb {

/// One piece's sums of the bands [2, bands) (per-thread scratch).
class ShLampSums {
public:
    /// Starts a piece.
    void begin_piece(const LatitudeIntegrals& integrals);
    /// Adds weight x the integral of the bands along the line at x from y0 to y1 (piece frame).
    void add_stretch(double x, double weight, double y0, double y1);
    /// Adds weight x the bands at a unit world direction (an attenuated stretch's node).
    void add_node(Vec3 unit_direction, double weight);
    /// Adds the piece's bands, in world axes, to out (count values); `piece_frame` maps world
    /// directions to piece coordinates.
    void finish_piece(const Frame& piece_frame, double* out);

private:
    const LatitudeIntegrals* integrals_ = nullptr;
    MeridianSums lines_;
    double line_x_ = 0.0;
    bool line_open_ = false;
    std::vector<double> direct_, values_;
    ShRotation rotation_;
};

}  // namespace sb
