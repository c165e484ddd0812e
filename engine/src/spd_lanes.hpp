#pragma once
/// detail::invert_spd (mls.hpp) in lanes: the shared core of the MLS and WLS lanes
/// (mls_quadratic_lanes, wls_quadratic_lanes), private to the engine.
#include <algorithm>
#include <cmath>
#include <limits>

namespace mlpgr::detail {

/// The steps of invert_spd<M> for L symmetric M x M matrices at once, lane l of entry (r, c) at
/// a(r, c)[l] (r, c < M, a(r, c) == a(c, r)): Jacobi scaling s, the 1-norm of B = S A S, Cholesky
/// B = L L^T, L^{-1}, B^{-1} = L^{-T} L^{-1} into bi, and the condition test against
/// max_condition (1 - 1e-9). The operations are invert_spd's, in its order, with the loop over
/// lanes innermost, so a lane's s and bi are its bits. good[l] is cleared where invert_spd would
/// decline (a diagonal not > 0 and finite, a Cholesky pivot not > 0, the condition above the
/// bound) and where the condition is within 1e-9 of the bound: invert_spd sums the |B^{-1}|
/// columns in Eigen's order, this in row order, and the two can differ in the last bits. A lane
/// that fails a test goes on with harmless values (1 under the square roots).
///
/// Always inlined, so that each target clone of its caller compiles it for its own vectors.
template <int M, int L, class Entry>
[[gnu::always_inline]] inline void invert_spd_lanes(const Entry& a, double max_condition, int (&good)[L],
                                                    double (&s)[M][L], double (&bi)[M][M][L]) {
  // The diagonal copied out, then tested and scaled in loops of their own: read through a(k, k)
  // inside the loop, with good updated in it, GCC left the square roots and divisions scalar (a
  // sixth of mls_quadratic_lanes' time, perf, bubble 1/80).
  double diag[M][L];
  for (int k = 0; k < M; ++k) {
    for (int l = 0; l < L; ++l) diag[k][l] = a(k, k)[l];
  }
  for (int k = 0; k < M; ++k) {
#pragma omp simd
    for (int l = 0; l < L; ++l) {
      const double dl = diag[k][l];
      const bool fine = (dl > 0.0) & (dl <= std::numeric_limits<double>::max());  // > 0 and finite
      s[k][l] = 1.0 / std::sqrt(fine ? dl : 1.0);
    }
  }
  for (int k = 0; k < M; ++k) {
    for (int l = 0; l < L; ++l) {
      good[l] &= (diag[k][l] > 0.0) & (diag[k][l] <= std::numeric_limits<double>::max()) ? 1 : 0;
    }
  }
  double norm_b[L] = {};
  for (int c = 0; c < M; ++c) {
    double col[L] = {};
    for (int r = 0; r < M; ++r) {
      const double* arc = a(r, c);
#pragma omp simd
      for (int l = 0; l < L; ++l) col[l] += std::abs(arc[l]) * s[r][l] * s[c][l];
    }
#pragma omp simd
    for (int l = 0; l < L; ++l) norm_b[l] = std::max(norm_b[l], col[l]);
  }
  double lo[M][M][L];  // lower triangle of the Cholesky factor
  for (int c = 0; c < M; ++c) {
    double d[L];
#pragma omp simd
    for (int l = 0; l < L; ++l) d[l] = 1.0;
    for (int k = 0; k < c; ++k) {
#pragma omp simd
      for (int l = 0; l < L; ++l) d[l] -= lo[c][k][l] * lo[c][k][l];
    }
#pragma omp simd
    for (int l = 0; l < L; ++l) lo[c][c][l] = std::sqrt(d[l] > 0.0 ? d[l] : 1.0);
    for (int l = 0; l < L; ++l) good[l] &= d[l] > 0.0 ? 1 : 0;  // apart, as above
    for (int r = c + 1; r < M; ++r) {
      const double* arc = a(r, c);
      double v[L];
#pragma omp simd
      for (int l = 0; l < L; ++l) v[l] = arc[l] * s[r][l] * s[c][l];
      for (int k = 0; k < c; ++k) {
#pragma omp simd
        for (int l = 0; l < L; ++l) v[l] -= lo[r][k][l] * lo[c][k][l];
      }
#pragma omp simd
      for (int l = 0; l < L; ++l) lo[r][c][l] = v[l] / lo[c][c][l];
    }
  }
  double li[M][M][L];  // L^{-1}, lower triangle
  for (int c = 0; c < M; ++c) {
#pragma omp simd
    for (int l = 0; l < L; ++l) li[c][c][l] = 1.0 / lo[c][c][l];
    for (int r = c + 1; r < M; ++r) {
      double v[L] = {};
      for (int k = c; k < r; ++k) {
#pragma omp simd
        for (int l = 0; l < L; ++l) v[l] -= lo[r][k][l] * li[k][c][l];
      }
#pragma omp simd
      for (int l = 0; l < L; ++l) li[r][c][l] = v[l] / lo[r][r][l];
    }
  }
  for (int c = 0; c < M; ++c) {
    for (int r = c; r < M; ++r) {
      double v[L] = {};
      for (int k = r; k < M; ++k) {
#pragma omp simd
        for (int l = 0; l < L; ++l) v[l] += li[k][r][l] * li[k][c][l];
      }
#pragma omp simd
      for (int l = 0; l < L; ++l) {
        bi[r][c][l] = v[l];
        bi[c][r][l] = v[l];
      }
    }
  }
  double norm_bi[L] = {};
  for (int c = 0; c < M; ++c) {
    double col[L] = {};
    for (int r = 0; r < M; ++r) {
#pragma omp simd
      for (int l = 0; l < L; ++l) col[l] += std::abs(bi[r][c][l]);
    }
#pragma omp simd
    for (int l = 0; l < L; ++l) norm_bi[l] = std::max(norm_bi[l], col[l]);
  }
  const double threshold = max_condition * (1.0 - 1e-9);
  for (int l = 0; l < L; ++l) good[l] &= norm_b[l] * norm_bi[l] <= threshold ? 1 : 0;
}

}  // namespace mlpgr::detail
