#pragma once
/// \file sh_environment.h
/// Textured environments for the SH bands [2, bands): along every isoline octant of the world
/// frame, cumulative sums over the cells of EnvironmentTable (the same box-filtered radiance, so a
/// constant map gives the geometric bands times its colour, to rounding) of each cell's radiance
/// times the differences of the latitude terms (sh_basis.h) across the cell. The radiance bands of
/// a visible stretch then come from two look-ups and one contraction per isoline, as bands 0 and 1
/// come from EnvironmentTable's moments.

#include <vector>

#include "environment.h"
#include "sh_isolines.h"
#include "thread_pool.h"

namespace sb {

/// The latitude-term tables of one environment (immutable).
class ShEnvironmentTable {
public:
    /// Built from `environment`'s cells, one isoline per task on `pool`; both tables must outlive this one.
    ShEnvironmentTable(const ShIsolineTable& sh, const EnvironmentTable& environment, ThreadPool& pool);

    /// The radiance-weighted term differences from t = 0 to t on isoline `line`'s octant (`at`:
    /// the latitude terms at t): out[channel * LatitudeTerms::kSize + term].
    void cumulative(int line, int octant, double t, const LatitudeTerms& at, double* out) const;

private:
    const ShIsolineTable& sh_;
    const EnvironmentTable& environment_;
    int cells_, terms_;
    std::vector<double> boundary_terms_;  // per isoline, per orientation (sy sz = +1, -1), per boundary
    std::vector<double> cumulative_;      // per isoline octant, per boundary, per channel
};

}  // namespace sb
