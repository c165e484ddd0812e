// Interface curve fit: curvature and normal at an interface particle, seed paper Appendix (Fig. A1)
// with the PCA frame of method-notes §7. See curvature.hpp for the algorithm and the sign conventions.
#include "mlpgr/curvature.hpp"

#include <Eigen/Cholesky>
#include <cmath>
#include <string>

#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"

namespace mlpgr {

namespace {

// The frame is rejected when the neighbourhood is not elongated along one direction: with
// lambda_min / lambda_max above this the points look like a blob (e.g. a whole small droplet inside
// the radius), no single-valued y'(x') exists and the tangent direction is noise. A circular arc of
// half-angle theta has lambda_min / lambda_max ~ theta^2 / 15, so any arc up to a half circle passes.
constexpr double max_eigen_ratio = 0.5;
// Reciprocal condition number of the scaled 3x3 normal matrix below which the quadratic fit is
// singular (fewer than three distinct x', or all weight on one point).
constexpr double min_rcond = 1e-12;

}  // namespace

CurveFit fit_interface_curve(std::span<const Vec2> offsets, double radius, const Vec2& side) {
  if (!(radius > 0.0) || !std::isfinite(radius)) {
    throw InputError("fit_interface_curve: radius must be > 0, got " + std::to_string(radius));
  }
  CurveFit fit;
  const double inv_r = 1.0 / radius;
  const auto usable = [radius](const Vec2& d) {
    const double r = d.norm();
    return r > 0.0 && r < radius;
  };

  // 1. PCA frame: weighted mean and covariance of x0 (offset 0, weight w(0) = 1) and its neighbours.
  //    Sums are shifted (moments about x0) and corrected by the mean afterwards.
  double sum_w = 1.0;
  Vec2 sum_wd = Vec2::Zero();
  Eigen::Matrix2d sum_wdd = Eigen::Matrix2d::Zero();
  int points = 1;
  for (const Vec2& d : offsets) {
    if (!usable(d)) continue;
    const double w = quartic_weight(d.norm() * inv_r);
    sum_w += w;
    sum_wd += w * d;
    sum_wdd += w * d * d.transpose();
    ++points;
  }
  fit.points = points;
  if (points < 3) return fit;
  const Vec2 mean = sum_wd / sum_w;
  const Eigen::Matrix2d cov = sum_wdd / sum_w - mean * mean.transpose();
  // Closed-form eigen-decomposition of the symmetric 2x2 covariance.
  const double cxx = cov(0, 0), cyy = cov(1, 1), cxy = cov(0, 1);
  const double half_trace = 0.5 * (cxx + cyy);
  const double disc = std::hypot(0.5 * (cxx - cyy), cxy);
  const double lambda_max = half_trace + disc;
  const double lambda_min = half_trace - disc;
  if (!(lambda_max > 1e-24 * radius * radius) || lambda_min > max_eigen_ratio * lambda_max) return fit;
  // Eigenvector of lambda_max: (cxy, lambda_max - cxx) or (lambda_max - cyy, cxy), the better conditioned.
  Vec2 tangent = (std::abs(lambda_max - cxx) > std::abs(lambda_max - cyy)) ? Vec2(cxy, lambda_max - cxx)
                                                                           : Vec2(lambda_max - cyy, cxy);
  tangent.normalize();
  const Vec2 up(-tangent.y(), tangent.x());  // y' axis: the PCA normal (smallest eigenvalue)

  // 2. Weighted least-squares fit of y'(x') = a0 + a1 x' + a2 x'^2 about x0, in x' / radius and
  //    y' / radius so that the normal matrix is O(1): eta = c0 + c1 xi + c2 xi^2, hence
  //    dy'/dx' = c1 and d2y'/dx'2 = 2 c2 / radius.
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  a(0, 0) = 1.0;  // x0: xi = eta = 0, weight 1
  for (const Vec2& d : offsets) {
    if (!usable(d)) continue;
    const double xi = d.dot(tangent) * inv_r;
    const double eta = d.dot(up) * inv_r;
    const double w = quartic_weight(std::abs(xi));
    const Eigen::Vector3d p(1.0, xi, xi * xi);
    a.noalias() += w * p * p.transpose();
    b.noalias() += (w * eta) * p;
  }
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(a);
  if (ldlt.info() != Eigen::Success || !(ldlt.rcond() > min_rcond)) return fit;
  const Eigen::Vector3d c = ldlt.solve(b);
  const double slope = c(1);
  const double second = 2.0 * c(2) * inv_r;
  if (!std::isfinite(slope) || !std::isfinite(second)) return fit;

  // 3. Curvature magnitude, seed Appendix.
  const double g = 1.0 + slope * slope;
  const double kappa_abs = std::abs(second) / (g * std::sqrt(g));

  // 4. Normal of the fitted curve at x' = 0: (-a1, 1)/|.| in the local frame, on the +y' side; the
  //    centre of curvature lies on that side when y'' > 0 and on the other when y'' < 0.
  const double inv_g = 1.0 / std::sqrt(g);
  const Vec2 n_up = (-slope * inv_g) * tangent + inv_g * up;
  const Vec2 to_centre = second > 0.0 ? n_up : (second < 0.0 ? Vec2(-n_up) : Vec2::Zero());
  Vec2 normal = n_up;
  if (side.squaredNorm() > 0.0) {
    if (normal.dot(side) < 0.0) normal = -normal;
  } else if (to_centre.dot(normal) > 0.0) {
    normal = -normal;  // away from the centre of curvature
  }
  fit.normal = normal;
  fit.kappa = to_centre.dot(normal) < 0.0 ? kappa_abs : -kappa_abs;
  if (second == 0.0) fit.kappa = 0.0;
  fit.ok = true;
  return fit;
}

}  // namespace mlpgr
