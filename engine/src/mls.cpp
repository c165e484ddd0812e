#include "mlpgr/mls.hpp"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

#include "mlpgr/errors.hpp"
#include "spd_lanes.hpp"

namespace mlpgr {

std::string_view to_string(MlsBasis b) {
  switch (b) {
    case MlsBasis::quadratic:
      return "quadratic";
    case MlsBasis::linear:
      return "linear";
    case MlsBasis::shepard:
      return "shepard";
    case MlsBasis::none:
      return "none";
  }
  return "unknown";
}

namespace {

template <int M>
using Mat = Eigen::Matrix<double, M, M>;
template <int M>
using Vec = Eigen::Matrix<double, M, 1>;

/// Centred, scaled basis of method-notes §3.3: [1, xi, eta] (M = 3) or [1, xi, eta, xi^2, xi*eta, eta^2] (M =
/// 6).
template <int M>
Vec<M> centred_basis(double xi, double eta) {
  Vec<M> p;
  p[0] = 1.0;
  p[1] = xi;
  p[2] = eta;
  if constexpr (M == 6) {
    p[3] = xi * xi;
    p[4] = xi * eta;
    p[5] = eta * eta;
  }
  return p;
}

/// Moment matrix A = sum_j w_j p_j p_j^T of method-notes §3.3 and its inverse through detail::invert_spd.
/// Entry (r, c) is the weighted moment m_ab = sum_j w_j xi_j^a eta_j^b with (a, b) the summed exponents of
/// the basis monomials r and c, so only the moments of order <= 2 (linear) or <= 4 (quadratic) are
/// accumulated: 6 or 15 sums per node instead of 6 or 21 matrix entries. Returns false when A is singular or
/// ill-conditioned.
template <int M>
bool invert_moment_matrix(std::span<const Vec2> offsets, std::span<const double> weight, double inv_h,
                          double max_condition, Mat<M>& inv, double& condition) {
  constexpr int order = M == 6 ? 4 : 2;
  constexpr int ex[6] = {0, 1, 0,
                         2, 1, 0};  // exponents of xi and eta in p = [1, xi, eta, xi^2, xi eta, eta^2]
  constexpr int ey[6] = {0, 0, 1, 0, 1, 2};
  double m[order + 1][order + 1] = {};
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    const double w = weight[j];
    if (w == 0.0) continue;
    const double xi = offsets[j].x() * inv_h, eta = offsets[j].y() * inv_h;
    double wx = w;  // w xi^a
    for (int a = 0; a <= order; ++a) {
      double t = wx;  // w xi^a eta^b
      for (int b = 0; a + b <= order; ++b) {
        m[a][b] += t;
        t *= eta;
      }
      wx *= xi;
    }
  }
  Mat<M> a;
  for (int c = 0; c < M; ++c) {
    for (int r = 0; r < M; ++r) a(r, c) = m[ex[r] + ex[c]][ey[r] + ey[c]];
  }
  return detail::invert_spd<M>(a, max_condition, inv, condition);
}

/// Shape functions and diffuse derivatives of the centred fit: with c_j = A^{-1} p_j,
/// Phi_j = w_j c_j[0], dPhi_j/dx = w_j c_j[1] / h, dPhi_j/dy = w_j c_j[2] / h,
/// lap Phi_j = 2 w_j (c_j[3] + c_j[5]) / h^2 (quadratic basis; 0 for linear). On entry phi holds w_j.
template <int M>
void write_shape(std::span<const Vec2> offsets, double inv_h, const Mat<M>& inv, std::span<double> phi,
                 std::span<double> dphi_x, std::span<double> dphi_y, std::span<double> lap_phi) {
  const bool derivatives = !dphi_x.empty() || !dphi_y.empty() || !lap_phi.empty();
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    const double w = phi[j];
    if (w == 0.0) {
      if (!dphi_x.empty()) dphi_x[j] = 0.0;
      if (!dphi_y.empty()) dphi_y[j] = 0.0;
      if (!lap_phi.empty()) lap_phi[j] = 0.0;
      continue;
    }
    const Vec<M> p = centred_basis<M>(offsets[j].x() * inv_h, offsets[j].y() * inv_h);
    if (!derivatives) {
      phi[j] = w * inv.row(0).dot(p);
      continue;
    }
    const Vec<M> c = inv * p;
    phi[j] = w * c[0];
    if (!dphi_x.empty()) dphi_x[j] = w * c[1] * inv_h;
    if (!dphi_y.empty()) dphi_y[j] = w * c[2] * inv_h;
    if (!lap_phi.empty()) {
      if constexpr (M == 6) {
        lap_phi[j] = 2.0 * w * (c[3] + c[5]) * inv_h * inv_h;
      } else {
        lap_phi[j] = 0.0;
      }
    }
  }
}

enum class Rejection { not_tried, too_few, ill_conditioned };

std::string_view linear_reason(Rejection quadratic) {
  switch (quadratic) {
    case Rejection::too_few:
      return "quadratic: fewer nodes than min_quadratic";
    case Rejection::ill_conditioned:
      return "quadratic: moment matrix ill-conditioned";
    case Rejection::not_tried:
      break;
  }
  return "";
}

std::string_view shepard_reason(Rejection quadratic, Rejection linear) {
  const bool few = linear == Rejection::too_few;
  switch (quadratic) {
    case Rejection::not_tried:
      return few ? "linear: fewer nodes than min_linear" : "linear: moment matrix ill-conditioned";
    case Rejection::too_few:
      return few ? "quadratic: fewer nodes than min_quadratic; linear: fewer nodes than min_linear"
                 : "quadratic: fewer nodes than min_quadratic; linear: moment matrix ill-conditioned";
    case Rejection::ill_conditioned:
      return few ? "quadratic: moment matrix ill-conditioned; linear: fewer nodes than min_linear"
                 : "quadratic: moment matrix ill-conditioned; linear: moment matrix ill-conditioned";
  }
  return "";
}

void check_output(std::span<double> out, std::size_t n, const char* name) {
  if (!out.empty() && out.size() != n) {
    throw InputError(std::string("mls_shape: ") + name + " has " + std::to_string(out.size()) +
                     " entries, expected 0 or " + std::to_string(n));
  }
}

}  // namespace

namespace detail {

// Cholesky factorisation B = L L^T of the Jacobi-scaled B = S A S, S = diag(A)^{-1/2} (van der Sluis: this
// scaling is within a factor M of the best diagonal one), then B^{-1} = L^{-T} L^{-1} and A^{-1} = S B^{-1}
// S. The test is the exact 1-norm condition ||B||_1 ||B^{-1}||_1, which is within a factor M of the 2-norm
// one
// (= lambda_max / lambda_min for SPD B) and costs nothing once B^{-1} is known. Plain loops over a fixed M:
// no allocation, and about M^3 flops.
template <int M>
bool invert_spd(const Eigen::Matrix<double, M, M>& a, double max_condition, Eigen::Matrix<double, M, M>& inv,
                double& condition) {
  Vec<M> s;
  for (int k = 0; k < M; ++k) {
    if (!(a(k, k) > 0.0) || !std::isfinite(a(k, k))) return false;  // e.g. eta = 0 at every node
    s[k] = 1.0 / std::sqrt(a(k, k));
  }
  Mat<M> l;  // lower triangle: the Cholesky factor of B
  double norm_b = 0.0;
  for (int c = 0; c < M; ++c) {
    double col = 0.0;
    for (int r = 0; r < M; ++r) col += std::abs(a(r, c)) * s[r] * s[c];
    norm_b = std::max(norm_b, col);
  }
  for (int c = 0; c < M; ++c) {
    double d = 1.0;  // B(c, c) = 1
    for (int k = 0; k < c; ++k) d -= l(c, k) * l(c, k);
    if (!(d > 0.0)) return false;
    const double lcc = std::sqrt(d);
    l(c, c) = lcc;
    for (int r = c + 1; r < M; ++r) {
      double v = a(r, c) * s[r] * s[c];
      for (int k = 0; k < c; ++k) v -= l(r, k) * l(c, k);
      l(r, c) = v / lcc;
    }
  }
  Mat<M> li = Mat<M>::Zero();  // L^{-1}, lower triangular
  for (int c = 0; c < M; ++c) {
    li(c, c) = 1.0 / l(c, c);
    for (int r = c + 1; r < M; ++r) {
      double v = 0.0;
      for (int k = c; k < r; ++k) v -= l(r, k) * li(k, c);
      li(r, c) = v / l(r, r);
    }
  }
  Mat<M> bi;  // B^{-1} = L^{-T} L^{-1}, symmetric
  for (int c = 0; c < M; ++c) {
    for (int r = c; r < M; ++r) {
      double v = 0.0;
      for (int k = r; k < M; ++k) v += li(k, r) * li(k, c);
      bi(r, c) = v;
      bi(c, r) = v;
    }
  }
  double norm_bi = 0.0;
  for (int c = 0; c < M; ++c) norm_bi = std::max(norm_bi, bi.col(c).cwiseAbs().sum());
  const double cond = norm_b * norm_bi;
  if (!(cond <= max_condition)) return false;
  inv = s.asDiagonal() * bi * s.asDiagonal();
  condition = cond;
  return true;
}

template bool invert_spd<3>(const Eigen::Matrix<double, 3, 3>&, double, Eigen::Matrix<double, 3, 3>&,
                            double&);
template bool invert_spd<5>(const Eigen::Matrix<double, 5, 5>&, double, Eigen::Matrix<double, 5, 5>&,
                            double&);
template bool invert_spd<6>(const Eigen::Matrix<double, 6, 6>&, double, Eigen::Matrix<double, 6, 6>&,
                            double&);

// Compiled three times, for x86-64's baseline SSE2 and for AVX2 and AVX-512F (2, 4 and 8 doubles a
// vector); the loader picks the widest the processor has. The lanes are independent, each is the
// same IEEE operations in the same order in every version, and mls.cpp is compiled with
// -ffp-contract=off (engine/CMakeLists.txt), so no version fuses a multiply and an add: all three
// give the same bytes. The MLS of bench_step at N = 1e4 took 30.4 / 31.1 ms per step with SSE2
// and 19.7 / 22.8 ms with the AVX-512F version (2026-12-24, 1 thread, a loaded machine).
__attribute__((target_clones("default", "avx2", "avx512f")))
void mls_quadratic_lanes(const double* ox, const double* oy, std::size_t n, double h, const MlsOptions& options,
                         double* phi, bool* ok) {
  // Each step below is the step of mls_shape -> invert_moment_matrix<6> -> invert_spd<6> ->
  // write_shape<6> of the same name, with the loop over lanes innermost (so that it vectorises) and the
  // same operations, in the same order, in every lane.
  constexpr int L = kMlsLanes;
  const double inv_h = 1.0 / h;
  double inside[L] = {};
  for (std::size_t j = 0; j < n; ++j) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double x = ox[j * L + l], y = oy[j * L + l];
      const double q = std::sqrt(x * x + y * y) * inv_h;  // Vec2::norm()
      // quartic_weight(q) without its branch: for q >= 1, max(1 - q, 0) = +0 gives its +0 (and NaN stays NaN).
      const double r = std::max(1.0 - q, 0.0);
      const double w = r * r * r * (1.0 + 3.0 * q);
      phi[j * L + l] = w;
      inside[l] += static_cast<double>(w > 0.0);
    }
  }

  // Moments m_ab = sum_j w_j xi^a eta^b, a + b <= 4. mls_shape skips the nodes with w_j = 0; here
  // they add +-0, which leaves every sum as it is (a sum that starts at +0 never becomes -0).
  double m[5][5][L] = {};
  for (std::size_t j = 0; j < n; ++j) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double xi = ox[j * L + l] * inv_h, eta = oy[j * L + l] * inv_h;
      double wx = phi[j * L + l];
#pragma GCC unroll 5
      for (int a = 0; a <= 4; ++a) {
        double t = wx;
#pragma GCC unroll 5
        for (int b = 0; b <= 4 - a; ++b) {
          m[a][b][l] += t;
          t *= eta;
        }
        wx *= xi;
      }
    }
  }
  constexpr int ex[6] = {0, 1, 0, 2, 1, 0};
  constexpr int ey[6] = {0, 0, 1, 0, 1, 2};
  const auto a = [&](int r, int c) -> const double* { return m[ex[r] + ex[c]][ey[r] + ey[c]]; };

  // invert_spd<6>, lane by lane (spd_lanes.hpp); a lane that fails a test is declined.
  int good[L];
  for (int l = 0; l < L; ++l) good[l] = inside[l] > 0.0 && inside[l] >= options.min_quadratic ? 1 : 0;
  double s[6][L], bi[6][6][L];
  invert_spd_lanes<6, L>(a, options.max_condition, good, s, bi);
  double inv0[6][L];  // row 0 of A^{-1} = S B^{-1} S
  for (int c = 0; c < 6; ++c) {
#pragma omp simd
    for (int l = 0; l < L; ++l) inv0[c][l] = s[0][l] * bi[0][c][l] * s[c][l];
  }
  // write_shape<6> without derivatives: Phi_j = w_j inv.row(0) . p_j, the dot product summed as Eigen
  // sums a fixed-size 6-term strided reduction: (t0 + (t1 + t2)) + (t3 + (t4 + t5)).
  for (std::size_t j = 0; j < n; ++j) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double w = phi[j * L + l];
      const double xi = ox[j * L + l] * inv_h, eta = oy[j * L + l] * inv_h;
      const double dot = (inv0[0][l] * 1.0 + (inv0[1][l] * xi + inv0[2][l] * eta)) +
                         (inv0[3][l] * (xi * xi) + (inv0[4][l] * (xi * eta) + inv0[5][l] * (eta * eta)));
      phi[j * L + l] = w == 0.0 ? w : w * dot;
    }
  }
  for (int l = 0; l < L; ++l) ok[l] = good[l] != 0;
}

}  // namespace detail

MlsReport mls_shape(std::span<const Vec2> offsets, double h, const MlsOptions& options, std::span<double> phi,
                    std::span<double> dphi_x, std::span<double> dphi_y, std::span<double> lap_phi) {
  const std::size_t n = offsets.size();
  if (!(h > 0.0) || !std::isfinite(h)) {
    throw InputError("mls_shape: support radius h must be positive and finite, got " + std::to_string(h));
  }
  if (phi.size() != n) {
    throw InputError("mls_shape: phi has " + std::to_string(phi.size()) + " entries, expected " +
                     std::to_string(n));
  }
  check_output(dphi_x, n, "dphi_x");
  check_output(dphi_y, n, "dphi_y");
  check_output(lap_phi, n, "lap_phi");
  if (options.highest == MlsBasis::none) throw InputError("mls_shape: options.highest must not be none");

  const double inv_h = 1.0 / h;
  int inside = 0;
  for (std::size_t j = 0; j < n; ++j) {
    phi[j] = quartic_weight(offsets[j].norm() * inv_h);  // phi holds w_j until the shapes are written
    if (phi[j] > 0.0) ++inside;
  }

  MlsReport report;
  if (inside == 0) {
    for (std::size_t j = 0; j < n; ++j) {
      if (!dphi_x.empty()) dphi_x[j] = 0.0;
      if (!dphi_y.empty()) dphi_y[j] = 0.0;
      if (!lap_phi.empty()) lap_phi[j] = 0.0;
    }
    report.basis = MlsBasis::none;
    report.reason = "no node inside the support";
    return report;
  }

  Rejection quadratic = Rejection::not_tried;
  if (options.highest == MlsBasis::quadratic) {
    Mat<6> inv;
    if (inside < options.min_quadratic) {
      quadratic = Rejection::too_few;
    } else if (invert_moment_matrix<6>(offsets, phi, inv_h, options.max_condition, inv, report.condition)) {
      write_shape<6>(offsets, inv_h, inv, phi, dphi_x, dphi_y, lap_phi);
      report.basis = MlsBasis::quadratic;
      return report;
    } else {
      quadratic = Rejection::ill_conditioned;
    }
  }

  Rejection linear = Rejection::not_tried;
  if (options.highest != MlsBasis::shepard) {
    Mat<3> inv;
    if (inside < options.min_linear) {
      linear = Rejection::too_few;
    } else if (invert_moment_matrix<3>(offsets, phi, inv_h, options.max_condition, inv, report.condition)) {
      write_shape<3>(offsets, inv_h, inv, phi, dphi_x, dphi_y, lap_phi);
      report.basis = MlsBasis::linear;
      report.reason = linear_reason(quadratic);
      return report;
    } else {
      linear = Rejection::ill_conditioned;
    }
  }

  // Shepard functions w_j / sum w (method-notes §3.3 fallback); the fit is a constant, so its derivatives are
  // 0.
  double sum_w = 0.0;
  for (std::size_t j = 0; j < n; ++j) sum_w += phi[j];
  const double inv_sum = 1.0 / sum_w;
  for (std::size_t j = 0; j < n; ++j) {
    phi[j] *= inv_sum;
    if (!dphi_x.empty()) dphi_x[j] = 0.0;
    if (!dphi_y.empty()) dphi_y[j] = 0.0;
    if (!lap_phi.empty()) lap_phi[j] = 0.0;
  }
  report.basis = MlsBasis::shepard;
  report.reason =
      options.highest == MlsBasis::shepard ? std::string_view{} : shepard_reason(quadratic, linear);
  report.condition = 1.0;
  return report;
}

}  // namespace mlpgr
