#pragma once
/// \file sh_rotation.h
/// Rotation matrices of the real SH of sh_basis.h: for a rotation A, band l's matrix R_l with
/// Y_l(A x) = R_l Y_l(x), so that the coefficients of a function integrated in a frame whose
/// coordinates are A x turn into those of world axes. Built by the recursion of Ivanic and
/// Ruedenberg (J. Phys. Chem. 1996, corrections 1998) from band 1, whose matrix is A itself in
/// the order (y, z, x), in their sign convention; ours (with the Condon-Shortley phase) differs by
/// (-1)^|m| per function, so R_lmm' gains (-1)^(|m| + |m'|). Exact to rounding; O(bands^3).

#include <vector>

#include "vec.h"

namespace sb {

/// The transpose of a frame's rotation (rows become columns).
inline Frame transpose(const Frame& f) {
    return {{f.row0.x, f.row1.x, f.row2.x}, {f.row0.y, f.row1.y, f.row2.y}, {f.row0.z, f.row1.z, f.row2.z}};
}

/// The product A B of two rotations given by rows ((A B) x = A (B x)).
Frame compose(const Frame& a, const Frame& b);

/// The SH rotation matrices of bands 0 .. bands-1 for one rotation.
class ShRotation {
public:
    /// For the rotation x -> A x, A given by its rows (Frame::to_local is A x).
    void set(const Frame& a, int bands);

    int bands() const { return bands_; }

    /// out[k] += sum over k' of R (bands [first_band, bands) of band-major vectors that start at
    /// band first_band: index sh_index(l, m) - first_band^2) times scale.
    void apply_add(const double* in, double* out, int first_band, double scale = 1.0) const;

    /// Band l's matrix entry R_l[m][m'].
    double entry(int l, int m, int m_prime) const {
        return matrices_[size_t(offsets_[size_t(l)] + (m + l) * (2 * l + 1) + (m_prime + l))];
    }

private:
    double& at(int l, int m, int m_prime) { return matrices_[size_t(offsets_[size_t(l)] + (m + l) * (2 * l + 1) + (m_prime + l))]; }
    int bands_ = 0;
    std::vector<int> offsets_;
    std::vector<double> matrices_;
};

}  // namespace sb
