#include "sh_lamps.h"

#include <cmath>

namespace sb {

void ShLampSums::begin_piece(const LatitudeIntegrals& integrals) {
    integrals_ = &integrals;
    lines_.reset(integrals, 1);
    line_open_ = false;
    direct_.assign(size_t(sh_count(integrals.first_band(), integrals.bands())), 0.0);
    values_.resize(size_t(integrals.bands() * integrals.bands()));
}

void ShLampSums::add_stretch(double x, double weight, double y0, double y1) {
    const double a2 = 1.0 + x * x, a = std::sqrt(a2);
    if (!line_open_ || x != line_x_) {
        lines_.begin_line(1.0 / a, x / a);
        line_x_ = x;
        line_open_ = true;
    }
    const double r0 = std::sqrt(a2 + y0 * y0), r1 = std::sqrt(a2 + y1 * y1);
    const double w = weight / a2;
    lines_.add(&w, y0 / r0, a / r0, y1 / r1, a / r1);
}

void ShLampSums::add_node(Vec3 unit_direction, double weight) {
    evaluate_sh(integrals_->bands(), unit_direction, values_.data());
    const int first = integrals_->first_band() * integrals_->first_band();
    for (size_t k = 0; k < direct_.size(); ++k) direct_[k] += weight * values_[size_t(first) + k];
}

void ShLampSums::finish_piece(const Frame& piece_frame, double* out) {
    lines_.end_line();
    for (size_t k = 0; k < direct_.size(); ++k) out[k] += direct_[k];
    if (lines_.empty()) return;
    // Meridian coordinates (z, x, y) of the piece frame: omega' = L F omega_world.
    const Frame meridian_rows = {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}};
    rotation_.set(transpose(compose(meridian_rows, piece_frame)), integrals_->bands());
    rotation_.apply_add(lines_.coefficients().data(), out, integrals_->first_band());
}

}  // namespace sb
