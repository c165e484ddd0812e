#pragma once
/// The interface curve fit of the seed paper's Appendix (Zhou, Fig. 1), with the robust frame of
/// method-notes §7.
///
/// For one interface particle x0 and the interface particles around it (within radius):
///  1. local frame: x' along the tangent, y' along the normal. The normal is the smallest-eigenvalue
///     eigenvector of the weighted covariance of the points (PCA; weights quartic in distance / radius,
///     x0 included, centred at their weighted mean), which stays defined on a flat interface where the
///     seed's "mean position -> particle" direction is not. The frame origin is x0 itself, so x0 sits
///     at x' = 0 and the fitted y' are residuals relative to x0 (a0 ~ 0);
///  2. second-order weighted least-squares fit y'(x') = a0 + a1 x' + a2 x'^2 with the quartic weight
///     w(|x'| / radius) of mls.hpp, x0 itself included — this is the seed's MLS fit evaluated at
///     x' = 0, where its weight is centred;
///  3. kappa = |y''| / (1 + y'^2)^{3/2} at x' = 0, with y' = a1, y'' = 2 a2 (seed Appendix);
///  4. unit normal from the fitted slope, (-a1, 1) / sqrt(1 + a1^2) in the local frame up to sign,
///     rotated back to global axes.
/// Signs: the normal returned points to the side given by `side` (a vector, e.g. towards phase k);
/// kappa is positive when the centre of curvature lies on the opposite side (-normal), i.e. when
/// the curve bends around the -normal side. With side pointing from l to k, kappa > 0 means the
/// interface curves around phase l (method-notes §5.1 convention).
///
/// Radius: method-notes §7 proposes 3-4 dx; the cases use 3.5 dx (Options::curvature_radius in
/// case.hpp), i.e. about 7 points on a curve sampled at spacing dx. tests/verification/curvature_fit.cpp
/// measures the second-order convergence of kappa with radius = 3.5 x spacing.
#include <span>

#include "mlpgr/geometry.hpp"

namespace mlpgr {

struct CurveFit {
  bool ok = false;   ///< false when fewer than 3 points, a degenerate frame or a singular fit
  double kappa = 0;  ///< signed curvature (see above)
  Vec2 normal{0.0, 0.0};
  int points = 0;  ///< number of points used (including x0)
};

/// offsets[j] = x_j - x0 of the other interface particles (minimum image); those at distance >= radius
/// are ignored, and so is an exactly zero offset (x0 itself is always counted once). side: any vector
/// giving the side the normal must point to; when zero, the normal points away from the centre of
/// curvature and kappa >= 0. Throws InputError when radius is not > 0. A failed fit (ok = false)
/// returns kappa = 0 and a zero normal.
CurveFit fit_interface_curve(std::span<const Vec2> offsets, double radius, const Vec2& side);

}  // namespace mlpgr
