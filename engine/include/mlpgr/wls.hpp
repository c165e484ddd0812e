#pragma once
/// Weighted least-squares difference stencils over a chosen subset of neighbours (so they can be
/// one-sided at an interface or a wall). Coefficients multiply differences f_j - f_i.
///
/// * SFDI gradient, method-notes §3.4 (after Ma 2008, as in the public MLPG_R code):
///     M_i grad f_i = sum_j w_ij (f_j - f_i) d_ij / r_ij^2,  M_i = sum_j w_ij d_ij d_ij^T / r_ij^2.
///   Exact for linear f; first order for general f on disordered points.
/// * Quadratic WLS (generalised finite differences), method-notes §8:
///     minimise sum_j w_ij [f_j - f_i - d_ij . g - 1/2 d_ij^T H d_ij]^2   (5x5 in 2-D)
///   gives gradient and Hessian exact for quadratics; Laplacian = tr H.
/// Weights: the quartic spline of mls.hpp with radius h. Offsets d_ij = x_j - x_i (minimum image);
/// the particle i itself is not in the list. Conditions are those of the Jacobi-scaled normal matrix
/// (2x2: ratio of its eigenvalues; 5x5: its 1-norm condition, as for MLS in mls.hpp). Both throw InputError
/// for a non-positive h or mis-sized spans, and allocate nothing.
#include <array>
#include <cstddef>
#include <span>
#include <vector>

#include "mlpgr/geometry.hpp"

namespace mlpgr {

/// r_ij^2 in the SFDI weights is floored at (sfdi_distance_floor h)^2 (in M and in the coefficients
/// alike, so linear f stay exact): a neighbour almost on top of particle i (an ordinary particle
/// drifting onto an interface particle, whose pressure is a Dirichlet value) would otherwise
/// amplify any error in f_j - f_i by h / r_ij (seen on Rayleigh-Taylor, a particle kicked out of
/// the domain). On a lattice, and wherever r_ij >= h / 4, nothing changes.
inline constexpr double sfdi_distance_floor = 0.25;

/// Gradient coefficients: grad f_i = sum_j c_j (f_j - f_i), c_j = M^{-1} w_ij d_ij / max(r_ij, h/4)^2.
/// Neighbours with |d_ij| >= h or d_ij = 0 get c_j = 0. Returns false (coefficients zeroed) when M is
/// singular (fewer than two non-collinear neighbours), i.e. its condition exceeds max_condition.
bool sfdi_gradient(std::span<const Vec2> offsets, double h, std::span<Vec2> coeff,
                   double max_condition = 1e12);

/// wls_quadratic's default bound on the condition of its scaled normal matrix.
inline constexpr double kWlsMaxCondition = 1e12;

/// Quadratic WLS coefficients: grad f_i = sum_j g_j (f_j - f_i), lap f_i = sum_j l_j (f_j - f_i).
/// grad or lap may be empty spans (not computed). Returns false (coefficients zeroed) when the
/// 5x5 system is singular or its condition exceeds max_condition (fewer than 5 usable neighbours,
/// or degenerate geometry, e.g. collinear). Unknowns are scaled by h (h g, h^2 H) so the system is O(1).
bool wls_quadratic(std::span<const Vec2> offsets, double h, std::span<Vec2> grad, std::span<double> lap,
                   double max_condition = kWlsMaxCondition);

namespace detail {

/// Lanes of wls_quadratic_lanes: eight stencils at once, one AVX-512 vector of doubles.
inline constexpr int kWlsLanes = 8;

/// wls_quadratic for kWlsLanes stencils at once, each its own particle's. Entry j * kWlsLanes + l of
/// ox, oy is offset j of stencil l; a stencil shorter than n is padded with offsets at h or more
/// (weight +0, no part in the fit). gx, gy (the gradient) and lap (the Laplacian) take the
/// coefficients in the same layout; the pair or lap may be null (not computed), not both. ok[l] says
/// whether lane l holds what wls_quadratic(offsets of l, h, ..., max_condition) gives, bit for bit
/// (the same operations in the same order, lane by lane: tests/unit/wls.cpp checks it). Where it
/// does not (a singular or ill-conditioned stencil, or a condition too close to max_condition to
/// decide it the way wls_quadratic does), the lane's output is unspecified and the caller calls
/// wls_quadratic. Requires h positive and finite (not checked). No allocation.
void wls_quadratic_lanes(const double* ox, const double* oy, std::size_t n, double h, double max_condition,
                         double* gx, double* gy, double* lap, bool* ok);

/// wls_quadratic_lanes over up to kWlsLanes stencils given as offset lists, with its buffers
/// (kept from call to call, so a caller that reuses one allocates only as its stencils grow).
struct WlsLanes {
  std::vector<double> ox, oy, gx, gy, lap;
  bool ok[kWlsLanes] = {};

  /// Fits stencils[0, lanes) (the other lanes empty), padded with offsets at 2 h, for the
  /// gradient and/or the Laplacian (at least one) with wls_quadratic's default bound. Afterwards
  /// ok[l] and, where it holds, the coefficients of node k of stencil l are grad(k, l) and
  /// laplacian(k, l).
  void fit(const std::array<std::vector<Vec2>, kWlsLanes>& stencils, int lanes, double h, bool gradient,
           bool laplacian);
  [[nodiscard]] Vec2 grad(std::size_t k, int l) const {
    return {gx[k * kWlsLanes + l], gy[k * kWlsLanes + l]};
  }
  [[nodiscard]] double laplacian(std::size_t k, int l) const { return lap[k * kWlsLanes + l]; }
};

}  // namespace detail

}  // namespace mlpgr
