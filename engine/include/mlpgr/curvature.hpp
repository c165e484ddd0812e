#pragma once
/// The interface curve fit of the seed paper's Appendix (Zhou, Fig. 1), with the robust frame of
/// method-notes §7.
///
/// For one interface particle x0 and the interface particles around it (within radius):
///  1. local frame: x' along the tangent, y' along the normal. The normal is the smallest-eigenvalue
///     eigenvector of the weighted covariance of the points (PCA), which stays defined on a flat
///     interface where the seed's "mean position -> particle" direction is not;
///  2. second-order MLS fit y'(x') = a0 + a1 x' + a2 x'^2 with the quartic weight in |x'| / radius,
///     x0 itself at x' = 0 and included;
///  3. kappa = |y''| / (1 + y'^2)^{3/2} at x' = 0, with y' = a1, y'' = 2 a2;
///  4. unit normal from the fitted slope, rotated back to global axes.
/// Signs: the normal returned points to the side given by `side` (a vector, e.g. towards phase k);
/// kappa is positive when the centre of curvature lies on the opposite side (-normal), i.e. when
/// the curve bends around the -normal side. With side pointing from l to k, kappa > 0 means the
/// interface curves around phase l (method-notes §5.1 convention).
#include <span>

#include "mlpgr/geometry.hpp"

namespace mlpgr {

struct CurveFit {
  bool ok = false;   ///< false when fewer than 3 points or a degenerate frame
  double kappa = 0;  ///< signed curvature (see above)
  Vec2 normal{0.0, 0.0};
  int points = 0;  ///< number of points used (including x0)
};

/// offsets[j] = x_j - x0 of the other interface particles (minimum image); those beyond radius are
/// ignored. side: any vector giving the side the normal must point to; when zero, the normal points
/// away from the centre of curvature and kappa >= 0.
CurveFit fit_interface_curve(std::span<const Vec2> offsets, double radius, const Vec2& side);

}  // namespace mlpgr
