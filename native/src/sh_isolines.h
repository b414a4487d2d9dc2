#pragma once
/// \file sh_isolines.h
/// The SH bands [2, bands) of visibility-masked integrands along the isolines of isolines.h:
/// exact in v, discretised in u like bands 0 and 1 (which stay the moments' own).
///
/// Every isoline of octant (sy, sz) is a meridian of one frame: its pole is (0, -sz, sy) / sqrt2
/// (the axis all the octant's isolines pass through), x' = (1, 0, 0), y' = (0, sy, sz) / sqrt2.
/// The isoline at u has azimuth beta with (cos, sin) = (u, w / sqrt2) / |m|, |m|^2 = u^2 + w^2 / 2,
/// and at t the latitude sine z' = sy sz (w - 2t) / (sqrt2 r), cosine |m| / r (r^2 = Q(t)); its
/// solid-angle element is du dt / r^3 = -sy sz du dz' / (sqrt2 |m|^2). So MeridianSums integrates
/// every band exactly along it, in the octant's frame, which one fixed rotation per octant takes
/// to the isolines' frame (and the point's frame rotation to world axes).
///
/// The strip rule (tangent frame): an open strip of the +z diamond counts with its exact integral
/// (Gauss-Legendre in u, as IsolineTable's moments); a strip whose isoline is partly visible counts
/// w_sa x (its visible line integral) + s (exact strip - w_sa x line integral), where w_sa is the
/// strip's solid-angle weight (IsolineTable::upper_weights) and s the isoline's visible share of
/// its solid angle: exact for an open strip, zero for a closed one, continuous between, and never
/// divided by a line integral that may vanish. The world frame uses the plain midpoint rule, as
/// its moments do.

#include <array>
#include <vector>

#include "isolines.h"
#include "sh_basis.h"
#include "sh_rotation.h"

namespace sb {

class ShEnvironmentTable;

/// Where an integration writes the SH bands [2, bands) (each may be null): per point, world axes,
/// sh_count(2, bands) values of the integral of V H Y_lm (geometry), and per colour channel those
/// of L V H Y_lm from an environment map (radiance) and from the lamps (lights).
struct ShOutputs {
    double* geometry = nullptr;
    double* radiance = nullptr;
    double* lights = nullptr;
    /// Non-null turns on the exact strip rule (exact_strips.h; uniform world, unbounded) for the
    /// visibility bands (`geometry`), and receives per point that rule's bands 0 and 1 as moments
    /// (integral of V H, of V H omega, world axes: 4 values). The moments' own output keeps the
    /// strip rule of isolines.h bit for bit.
    double* exact_moments = nullptr;
};

/// The isolines' SH tables for one resolution and number of bands (immutable).
class ShIsolineTable {
public:
    /// `world_frame`: the textured path's fixed frame (its coefficients turn into world axes once).
    ShIsolineTable(const IsolineTable& isolines, int bands, const Frame& world_frame);

    int bands() const { return bands_; }
    /// Coefficients per channel: those of bands [2, bands).
    int count() const { return count_; }
    const LatitudeIntegrals& integrals() const { return integrals_; }
    const IsolineTable& isolines() const { return isolines_; }

    /// One isoline's meridian: azimuth, the factor of dz' in the solid-angle element (scale),
    /// |m|, u and w, and the full line's solid angle over the +z diamond (both octants, per unit u).
    struct Line {
        double cos_beta, sin_beta, scale, half_m, u, w, full_solid_angle;
    };
    const Line& line(int i) const { return lines_[size_t(i)]; }
    /// The meridian of the isoline at any u in (-1, 1) (its full_solid_angle left zero).
    static Line meridian(double u);

    /// Latitude sine and cosine at t on isoline i of octant (sy, sz).
    void latitude(int i, int sy, int sz, double t, double& z, double& c) const;

    /// Exact integral of the bands over strip i of the +z diamond, frame coordinates.
    const double* open_strip(int i) const { return open_strip_.data() + size_t(i) * count_; }
    /// Strip i's correction for a partly visible isoline: exact strip - w_sa x line integral.
    const double* strip_residual(int i) const { return residual_.data() + size_t(i) * count_; }

    /// From octant (index (sy < 0) + 2 (sz < 0)) meridian coordinates to the isolines' frame.
    const ShRotation& octant_to_frame(int octant) const { return octant_to_frame_[size_t(octant)]; }
    /// From the fixed world frame's coordinates to world axes.
    const ShRotation& world_frame_to_world() const { return world_frame_to_world_; }

private:
    const IsolineTable& isolines_;
    int bands_, count_;
    LatitudeIntegrals integrals_;
    std::vector<Line> lines_;
    std::vector<double> open_strip_, residual_;
    std::array<ShRotation, 4> octant_to_frame_;
    ShRotation world_frame_to_world_;
};

/// One point's sums of the SH bands along its isolines (per-thread scratch).
class ShIsolineSums {
public:
    /// Starts a point; `environment` (may be null) adds its radiance bands; `geometry`: whether the
    /// visibility bands are wanted too.
    void begin_point(const ShIsolineTable& table, const ShEnvironmentTable* environment, bool tangent,
                     bool geometry);

    /// Adds the visible stretch [t0, t1] of isoline `line` in octant (sy, sz), counted with the
    /// strip weight `weight` (the midpoint rule's du, or the tangent frame's w_sa); `solid_angle`
    /// is the stretch's solid angle per unit u (the P primitive's difference).
    void add_segment(int line, int sy, int sz, double t0, double t1, double weight, double solid_angle);

    /// Adds the whole open strip `line` of the +z diamond (tangent frame).
    void add_open_strip(int line);

    /// The exact strip rule (exact_strips.h): starts the isoline at u (any u, not only a table's).
    void begin_node(double u);
    /// Adds weight x the visibility bands' integral over [t0, t1] of the node's isoline in octant
    /// (sy, +1), tangent frame. No strip residual is applied: the nodes' weights are exact in u.
    void add_node_segment(int sy, double t0, double t1, double weight);

    /// The point's bands in world axes: geometry[count], radiance[3 count] (each may be null);
    /// `frame` the point's (the world frame's in the textured path).
    void finish(const Frame& frame, double* geometry, double* radiance);

private:
    void finish_line();
    const ShIsolineTable* table_ = nullptr;
    const ShEnvironmentTable* environment_ = nullptr;
    bool tangent_ = true, geometry_wanted_ = true;
    std::array<MeridianSums, 4> geometry_, radiance_;
    LatitudeTerms at0_, at1_;
    std::array<int, 4> octant_line_;
    int line_ = -1;
    double visible_solid_angle_ = 0.0;
    ShIsolineTable::Line node_{};
    std::array<bool, 2> node_open_{};  // per octant (sy = +1, -1): the node's meridian begun there
    std::vector<double> frame_geometry_, frame_radiance_, terms0_, terms1_;
    ShRotation to_world_;
};

}  // namespace sb
