#include "mlpgr/wls.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"
#include "spd_lanes.hpp"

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

namespace detail {

namespace {

/// Coefficient R of every node and lane into dest (which may be weight itself: each entry is read
/// before it is written): the gradient's x (R = 0) and y (1) component, or the Laplacian (2). Row r
/// of (w A^{-1}) q is summed as Eigen 3.4 sums w * (inv * q) (wls_quadratic): rows 0 to 3 in order,
/// row 4 in halves.
template <int R>
inline void write_coefficients(const double* ox, const double* oy, std::size_t n, double inv_h,
                               const double (&inv)[5][5][kWlsLanes], const double* weight, double* dest) {
  constexpr int L = kWlsLanes;
  for (std::size_t j = 0; j < n; ++j) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double w = weight[j * L + l];  // +0 or > 0
      const double xi = ox[j * L + l] * inv_h, eta = oy[j * L + l] * inv_h;
      const double q0 = xi, q1 = eta, q2 = 0.5 * xi * xi, q3 = xi * eta, q4 = 0.5 * eta * eta;
      const auto t = [&](int r, int k, double qk) { return (w * inv[r][k][l]) * qk; };
      double c;
      if constexpr (R < 2) {
        c = ((((t(R, 0, q0) + t(R, 1, q1)) + t(R, 2, q2)) + t(R, 3, q3)) + t(R, 4, q4)) * inv_h;
      } else {
        const double c2 = (((t(2, 0, q0) + t(2, 1, q1)) + t(2, 2, q2)) + t(2, 3, q3)) + t(2, 4, q4);
        const double c4 = (t(4, 0, q0) + t(4, 1, q1)) + (t(4, 2, q2) + (t(4, 3, q3) + t(4, 4, q4)));
        c = (c2 + c4) * inv_h * inv_h;
      }
      dest[j * L + l] = w == 0.0 ? w : c;
    }
  }
}

}  // namespace

// Compiled for x86-64's baseline and for AVX2 and AVX-512F, as mls_quadratic_lanes (mls.cpp), with
// the same flags (engine/CMakeLists.txt): every version gives the baseline's bytes.
__attribute__((target_clones("default", "avx2", "avx512f"))) void wls_quadratic_lanes(
    const double* ox, const double* oy, std::size_t n, double h, double max_condition, double* gx, double* gy,
    double* lap, bool* ok) {
  // Each step is the step of wls_quadratic -> invert_spd<5> of the same name, with the loop over
  // lanes innermost and the same operations, in the same order, in every lane.
  constexpr int L = kWlsLanes;
  const double inv_h = 1.0 / h;
  // Weights (quartic_weight without its branch, as in mls_quadratic_lanes), kept for the output
  // loop in lap or gx, whichever is asked for.
  double* weight = lap != nullptr ? lap : gx;
  double used[L] = {};
  for (std::size_t j = 0; j < n; ++j) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double x = ox[j * L + l], y = oy[j * L + l];
      const double r2 = x * x + y * y;
      const double q = std::sqrt(r2) * inv_h;
      const double r = std::max(1.0 - q, 0.0);
      const double spline = r * r * r * (1.0 + 3.0 * q);
      const double w = r2 == 0.0 ? 0.0 : spline;
      weight[j * L + l] = w;
    }
  }
  for (std::size_t j = 0; j < n; ++j) {  // apart: in the loop above, it kept GCC from vectorising that
#pragma omp simd
    for (int l = 0; l < L; ++l) used[l] += static_cast<double>(weight[j * L + l] > 0.0);  // w >= 0
  }
  // The lower triangle of the normal matrix, a(r, c) += (w q_r) q_c, c <= r, neighbour by
  // neighbour; wls_quadratic skips the weights 0, which here add +-0 and leave the sums as they are.
  double lower[15][L] = {};
  for (std::size_t j = 0; j < n; ++j) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double xi = ox[j * L + l] * inv_h, eta = oy[j * L + l] * inv_h;
      const double q[5] = {xi, eta, 0.5 * xi * xi, xi * eta, 0.5 * eta * eta};
      const double w = weight[j * L + l];
      int k = 0;
#pragma GCC unroll 5
      for (int r = 0; r < 5; ++r) {
        const double wq = w * q[r];
#pragma GCC unroll 5
        for (int c = 0; c <= r; ++c) lower[k++][l] += wq * q[c];
      }
    }
  }
  const auto a = [&](int r, int c) -> const double* {
    return r >= c ? lower[r * (r + 1) / 2 + c] : lower[c * (c + 1) / 2 + r];
  };

  // invert_spd<5>, lane by lane (spd_lanes.hpp); a lane that fails a test is declined.
  int good[L];
  for (int l = 0; l < L; ++l) good[l] = used[l] >= 5.0 ? 1 : 0;
  double s[5][L], bi[5][5][L];
  invert_spd_lanes<5, L>(a, max_condition, good, s, bi);
  // The rows of A^{-1} = S B^{-1} S the outputs need: 0, 1 (gradient), 2, 4 (Laplacian).
  const bool want_grad = gx != nullptr, want_lap = lap != nullptr;
  double inv[5][5][L];
  for (int r = 0; r < 5; ++r) {
    if (r == 3 || (r < 2 && !want_grad) || (r >= 2 && !want_lap)) continue;
    for (int c = 0; c < 5; ++c) {
#pragma omp simd
      for (int l = 0; l < L; ++l) inv[r][c][l] = s[r][l] * bi[r][c][l] * s[c][l];
    }
  }
  // The coefficients as wls_quadratic sums them: rows 0 to 3 of (w A^{-1}) q in order, row 4 in
  // halves.
  // Each coefficient in a loop of its own (with two of them, or a row chosen at run time, a loop
  // did not vectorise). The weights are in lap when it is asked for, else in gx: that one last.
  if (want_grad) {
    write_coefficients<1>(ox, oy, n, inv_h, inv, weight, gy);
    write_coefficients<0>(ox, oy, n, inv_h, inv, weight, gx);
  }
  if (want_lap) write_coefficients<2>(ox, oy, n, inv_h, inv, weight, lap);
  for (int l = 0; l < L; ++l) ok[l] = good[l] != 0;
}

void WlsLanes::fit(const std::array<std::vector<Vec2>, kWlsLanes>& stencils, int lanes, double h,
                   bool gradient, bool laplacian) {
  constexpr int L = kWlsLanes;
  std::size_t width = 0;
  for (int l = 0; l < lanes; ++l) width = std::max(width, stencils[l].size());
  ox.resize(width * L);
  oy.resize(width * L);
  gx.resize(gradient ? width * L : 0);
  gy.resize(gradient ? width * L : 0);
  lap.resize(laplacian ? width * L : 0);
  for (std::size_t j = 0; j < width; ++j) {
    for (int l = 0; l < L; ++l) {
      // Padding, and the lanes left empty, at twice the support: weight +0.
      const bool node = l < lanes && j < stencils[l].size();
      ox[j * L + l] = node ? stencils[l][j].x() : 2.0 * h;
      oy[j * L + l] = node ? stencils[l][j].y() : 0.0;
    }
  }
  wls_quadratic_lanes(ox.data(), oy.data(), width, h, kWlsMaxCondition, gradient ? gx.data() : nullptr,
                      gradient ? gy.data() : nullptr, laplacian ? lap.data() : nullptr, ok);
}

}  // namespace detail

}  // namespace mlpgr
