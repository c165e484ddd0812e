#include "mlpgr/wls.hpp"

#include <algorithm>

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"

namespace mlpgr {

namespace {

void check_h(double h, const char* who) {
  if (!(h > 0.0) || !std::isfinite(h)) {
    throw InputError(std::string(who) + ": support radius h must be positive and finite, got " +
                     std::to_string(h));
  }
}

template <class T>
void check_size(std::span<T> out, std::size_t n, const char* who, const char* name, bool optional) {
  if (out.size() == n || (optional && out.empty())) return;
  throw InputError(std::string(who) + ": " + name + " has " + std::to_string(out.size()) +
                   " entries, expected " + (optional ? "0 or " : "") + std::to_string(n));
}

}  // namespace

// SFDI gradient of method-notes §3.4 (after Ma 2008, as in the public MLPG_R code, WEIGHTGRADF1_SHA):
// M = sum_j w_j d_j d_j^T / r_j^2, c_j = M^{-1} w_j d_j / r_j^2. M is a weighted sum of unit-vector outer
// products, so it is dimensionless and its eigenvalue ratio is its condition.
bool sfdi_gradient(std::span<const Vec2> offsets, double h, std::span<Vec2> coeff, double max_condition) {
  const char* who = "sfdi_gradient";
  check_h(h, who);
  check_size(coeff, offsets.size(), who, "coeff", false);
  const double inv_h = 1.0 / h;
  const double r2_floor = sfdi_distance_floor * sfdi_distance_floor * h * h;
  double mxx = 0.0, mxy = 0.0, myy = 0.0;
  for (const Vec2& d : offsets) {
    const double r2 = d.squaredNorm();
    if (r2 == 0.0) continue;
    const double w = quartic_weight(std::sqrt(r2) * inv_h);
    if (w == 0.0) continue;
    const double s = w / std::max(r2, r2_floor);
    mxx += s * d.x() * d.x();
    mxy += s * d.x() * d.y();
    myy += s * d.y() * d.y();
  }
  // Eigenvalues of the symmetric 2x2 M: mean -+ radius.
  const double mean = 0.5 * (mxx + myy);
  const double radius = std::hypot(0.5 * (mxx - myy), mxy);
  const double lmin = mean - radius, lmax = mean + radius;
  if (!(lmax > 0.0) || !(lmin > 0.0) || !(lmax <= max_condition * lmin)) {
    for (Vec2& c : coeff) c.setZero();
    return false;
  }
  const double det = mxx * myy - mxy * mxy;
  const double ixx = myy / det, ixy = -mxy / det, iyy = mxx / det;
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    const Vec2& d = offsets[j];
    const double r2 = d.squaredNorm();
    const double w = r2 == 0.0 ? 0.0 : quartic_weight(std::sqrt(r2) * inv_h);
    if (w == 0.0) {
      coeff[j].setZero();
      continue;
    }
    const double s = w / std::max(r2, r2_floor);
    coeff[j] = Vec2(s * (ixx * d.x() + ixy * d.y()), s * (ixy * d.x() + iyy * d.y()));
  }
  return true;
}

// Quadratic WLS (generalised finite differences) of method-notes §8: minimise
// sum_j w_j [f_j - f_i - d_j.g - 1/2 d_j^T H d_j]^2. In scaled variables (xi, eta) = d / h the unknowns are
// u = [h g_x, h g_y, h^2 H_xx, h^2 H_xy, h^2 H_yy] with row q_j = [xi, eta, xi^2/2, xi eta, eta^2/2]; the
// normal matrix is A = sum_j w_j q_j q_j^T and u = sum_j w_j A^{-1} q_j (f_j - f_i); A^{-1} and the condition
// test come from detail::invert_spd (mls.hpp).
bool wls_quadratic(std::span<const Vec2> offsets, double h, std::span<Vec2> grad, std::span<double> lap,
                   double max_condition) {
  using Mat5 = Eigen::Matrix<double, 5, 5>;
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  const char* who = "wls_quadratic";
  check_h(h, who);
  check_size(grad, offsets.size(), who, "grad", true);
  check_size(lap, offsets.size(), who, "lap", true);
  const double inv_h = 1.0 / h;
  const auto row = [inv_h](const Vec2& d) {
    const double xi = d.x() * inv_h, eta = d.y() * inv_h;
    Vec5 q;
    q << xi, eta, 0.5 * xi * xi, xi * eta, 0.5 * eta * eta;
    return q;
  };
  const auto zero = [&]() {
    for (Vec2& g : grad) g.setZero();
    for (double& l : lap) l = 0.0;
    return false;
  };

  // Each neighbour's weight once (0: not in the fit), for both loops. The normal matrix is
  // symmetric: its lower triangle is summed, a(r, c) += (w q_r) q_c for c <= r, in the order of
  // the neighbours, and copied to the upper one. That is the lower triangle a full outer product
  // a += (w q) q^T gives, bit for bit, at 15 products per neighbour instead of 25, and invert_spd
  // factorises the lower triangle. Its condition estimate also reads the upper one, where the full
  // product could differ from the lower in the last bit: only a stencil whose condition lies
  // within that rounding of max_condition could be judged the other way.
  thread_local std::vector<double> weight;
  weight.resize(offsets.size());
  double lower[15] = {};
  int used = 0;
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    const Vec2& d = offsets[j];
    const double w = quartic_weight(d.norm() * inv_h);
    weight[j] = d.squaredNorm() == 0.0 ? 0.0 : w;
    if (weight[j] == 0.0) continue;
    const Vec5 q = row(d);
    int k = 0;
    for (int r = 0; r < 5; ++r) {
      const double wq = w * q[r];
      for (int c = 0; c <= r; ++c) lower[k++] += wq * q[c];
    }
    ++used;
  }
  if (used < 5) return zero();
  Mat5 a;
  for (int r = 0, k = 0; r < 5; ++r) {
    for (int c = 0; c <= r; ++c, ++k) {
      a(r, c) = lower[k];
      a(c, r) = lower[k];
    }
  }
  Mat5 inv;
  double condition = 0.0;
  if (!detail::invert_spd<5>(a, max_condition, inv, condition)) return zero();

  // c = w (A^{-1} q_j), only the rows asked for: grad needs c[0], c[1], lap c[2] + c[4]. Each row
  // is summed as Eigen 3.4 evaluates w * (inv * q) for these fixed sizes, (w A^{-1}) q: rows 0 to 3
  // of the product in order, row 4 split in halves. The same bits as the whole product
  // (tests/unit/wls.cpp checks it against it), at 10 or 15 products per neighbour instead of 30.
  const auto product_row = [&](int r, double w, const Vec5& q) {
    const double t0 = (w * inv(r, 0)) * q[0], t1 = (w * inv(r, 1)) * q[1], t2 = (w * inv(r, 2)) * q[2];
    const double t3 = (w * inv(r, 3)) * q[3], t4 = (w * inv(r, 4)) * q[4];
    return r < 4 ? (((t0 + t1) + t2) + t3) + t4 : (t0 + t1) + (t2 + (t3 + t4));
  };
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    const double w = weight[j];
    if (w == 0.0) {
      if (!grad.empty()) grad[j].setZero();
      if (!lap.empty()) lap[j] = 0.0;
      continue;
    }
    const Vec5 q = row(offsets[j]);
    if (!grad.empty()) grad[j] = Vec2(product_row(0, w, q) * inv_h, product_row(1, w, q) * inv_h);
    if (!lap.empty()) lap[j] = (product_row(2, w, q) + product_row(4, w, q)) * inv_h * inv_h;
  }
  return true;
}

}  // namespace mlpgr
