#pragma once
/// Moving least squares (MLS) approximation, method-notes §3.3.
///
/// The basis is centred at the evaluation point x and scaled by the support radius h:
/// p(xi) = [1, xi, eta, xi^2, xi*eta, eta^2] with (xi, eta) = (x_j - x) / h. Absolute coordinates
/// would make the result drift with the distance from the origin (method-notes §3.3, "known defect").
/// Weight: quartic spline w(q) = 1 - 6q^2 + 8q^3 - 3q^4 for q = |x_j - x| / h < 1.
/// Shape functions: Phi_j(x) = w_j e_1^T A^{-1} p(xi_j), A = sum_j w_j p(xi_j) p(xi_j)^T.
/// Derivatives are those of the local fit at x (the "diffuse" derivatives of the centred basis:
/// d/dx = a_1/h, d/dy = a_2/h, Laplacian = 2(a_3 + a_5)/h^2), which reproduce quadratics exactly.
///
/// When A is ill-conditioned (too few or collinear neighbours) the basis falls back to linear
/// [1, xi, eta] and then to Shepard (w_j / sum w); the basis used and the reason are reported.
#include <cstddef>
#include <span>
#include <string_view>

#include "mlpgr/geometry.hpp"

namespace mlpgr {

enum class MlsBasis { quadratic = 0, linear = 1, shepard = 2, none = 3 };

[[nodiscard]] std::string_view to_string(MlsBasis b);

/// Quartic spline weight of method-notes §3.3, w(q) = 1 - 6q^2 + 8q^3 - 3q^4 for q = r / h; 0 for q >= 1.
/// Evaluated in the factored form (1 - q)^3 (1 + 3q), the same polynomial, which stays > 0 for q < 1
/// instead of rounding to 0 or below just inside the support.
[[nodiscard]] inline double quartic_weight(double q) {
  if (q >= 1.0) return 0.0;
  const double s = 1.0 - q;
  return s * s * s * (1.0 + 3.0 * q);
}

struct MlsOptions {
  MlsBasis highest = MlsBasis::quadratic;  ///< the richest basis tried first
  double max_condition = 1e10;  ///< fall back when the scaled moment matrix's condition exceeds this
  int min_quadratic = 8;        ///< fewer neighbours with w > 0 than this: skip the quadratic basis
  int min_linear = 4;           ///< fewer than this: skip the linear basis
};

/// What an MLS evaluation produced.
struct MlsReport {
  MlsBasis basis = MlsBasis::none;  ///< basis actually used
  std::string_view reason;          ///< why a fallback happened ("" when the requested basis was used);
                                    ///< a static string naming every richer basis rejected and why
  /// Condition number of the moment matrix used, after symmetric diagonal (Jacobi) scaling
  /// B = D^{-1/2} A D^{-1/2}, D = diag(A): the 1-norm condition ||B||_1 ||B^{-1}||_1 (within a factor of the
  /// basis size of lambda_max / lambda_min of the SPD B). 1 for Shepard, 0 for none.
  double condition = 0.0;
};

/// Shape functions at one evaluation point x.
///   offsets[j] = x_j - x (minimum image), for the candidate nodes j (points with |offset| >= h get 0);
///   h         = support radius;
///   phi[j]    = Phi_j(x)                            (size offsets.size(); required)
///   dphi_x/dphi_y/lap_phi: d/dx, d/dy and Laplacian of Phi_j at x (empty span: not computed;
///             otherwise size offsets.size()). With the Shepard basis the derivatives are 0.
/// With no node inside the support, the basis is none and all outputs are 0.
/// Fallback order: quadratic (needs >= min_quadratic nodes with w > 0 and condition <= max_condition),
/// then linear (>= min_linear nodes, same condition test), then Shepard (>= 1 node).
/// Throws InputError when h is not a positive finite number, a span has the wrong size, or
/// options.highest is none. Allocates nothing.
namespace detail {

/// Inverse of a small symmetric positive definite matrix (M = 3, 5, 6: the MLS and WLS normal matrices)
/// through the Cholesky factorisation of its Jacobi-scaled form B = D^{-1/2} A D^{-1/2}. Returns false,
/// leaving inv and condition untouched, when A is not numerically SPD or cond_1(B) > max_condition; otherwise
/// condition = cond_1(B). No allocation.
template <int M>
bool invert_spd(const Eigen::Matrix<double, M, M>& a, double max_condition, Eigen::Matrix<double, M, M>& inv,
                double& condition);

/// Lanes of mls_quadratic_lanes: the 8 quadrature points of an MLPG_R row, one AVX-512 vector of
/// doubles (with 9 lanes, the quadrature points and the centre, the ninth lane doubled the
/// instructions of every step of the fit: a scalar remainder).
inline constexpr int kMlsLanes = 8;

/// Shape functions Phi_j (no derivatives) of the quadratic basis at kMlsLanes evaluation points at once,
/// for the same n candidate nodes. Entry j * kMlsLanes + l of ox, oy is x_j - x_l (minimum image) and
/// of phi the result. ok[l] says whether point l got the quadratic basis; where it did, phi holds
/// what mls_shape(offsets of l, h, options, phi) gives, bit for bit (the same operations in the same
/// order, lane by lane: tests/unit/mls.cpp checks it). Where it did not (too few nodes, a singular or
/// ill-conditioned moment matrix, or a condition number too close to max_condition to decide it the
/// way mls_shape does), phi of that lane is unspecified and the caller evaluates the point with
/// mls_shape. The lanes are independent chains of arithmetic, so the processor overlaps them and the
/// compiler vectorises across them: 1.7 times faster than kMlsLanes calls of mls_shape (the MLS of
/// the bubble at dx = 1/80, docs/performance.md).
/// Requires options.highest == quadratic and h positive and finite (not checked). No allocation.
void mls_quadratic_lanes(const double* ox, const double* oy, std::size_t n, double h, const MlsOptions& options,
                         double* phi, bool* ok);

}  // namespace detail

MlsReport mls_shape(std::span<const Vec2> offsets, double h, const MlsOptions& options, std::span<double> phi,
                    std::span<double> dphi_x = {}, std::span<double> dphi_y = {},
                    std::span<double> lap_phi = {});

}  // namespace mlpgr
