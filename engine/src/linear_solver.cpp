#include "mlpgr/linear_solver.hpp"

#include <Eigen/Dense>
#include <Eigen/IterativeLinearSolvers>
#include <Eigen/UmfPackSupport>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

namespace mlpgr {

namespace {

std::string scientific(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3e", v);
  return buf;
}

/// Loops over rows go parallel above this many rows. Below it a fork and its barrier cost more than
/// the loop saves (measured on the bench/step.cpp systems, docs/performance.md); the result does not
/// depend on it. 1500 (was 4000) puts the first coarse AMG level at N = 1e4 (1701 rows) on both
/// threads: 2-thread step 157 / 167 / 156 ms against 180 / 179 / 169 in three interleaved pairs.
constexpr Eigen::Index kParallelRows = 1500;

/// Reductions (dot products, norms) sum over fixed blocks of kReductionBlock entries (block_dot),
/// then the block sums in block order: the partition depends on the length only, so the bytes do not
/// depend on the thread count.
constexpr Eigen::Index kReductionBlock = 1024;

Eigen::Index reduction_blocks(Eigen::Index n) { return std::max<Eigen::Index>(1, (n + kReductionBlock - 1) / kReductionBlock); }

/// sum_i x_i y_i over one block, in four interleaved partial sums (i mod 4, added pairwise at the
/// end): a fixed order, and no single chain of dependent additions.
double block_dot(const double* __restrict x, const double* __restrict y, Eigen::Index n) {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  Eigen::Index i = 0;
  for (; i + 4 <= n; i += 4) {
    s0 += x[i] * y[i];
    s1 += x[i + 1] * y[i + 1];
    s2 += x[i + 2] * y[i + 2];
    s3 += x[i + 3] * y[i + 3];
  }
  for (; i < n; ++i) s0 += x[i] * y[i];
  return (s0 + s1) + (s2 + s3);
}

double dot(const double* x, const double* y, Eigen::Index n) {
  const Eigen::Index blocks = reduction_blocks(n);
  std::vector<double> partial(static_cast<std::size_t>(blocks));
#pragma omp parallel for schedule(static) if (n > kParallelRows)
  for (Eigen::Index blk = 0; blk < blocks; ++blk) {
    const Eigen::Index lo = blk * kReductionBlock;
    partial[blk] = block_dot(x + lo, y + lo, std::min(n, lo + kReductionBlock) - lo);
  }
  double s = 0.0;
  for (const double p : partial) s += p;
  return s;
}

double norm(const Eigen::VectorXd& x) { return std::sqrt(dot(x.data(), x.data(), x.size())); }

/// sum_k a_ik v(k) over row i of A, with v(k) = get(column k): by one thread whatever the thread
/// count, in four interleaved partial sums over the row's entries (entry k of the row into sum
/// k mod 4, added pairwise at the end). A fixed order, and not one chain of dependent additions,
/// whose latency bounded the products and the Gauss-Seidel sweeps (bench_solve, vortex box at
/// N = 1e4, 1 thread: 135 -> 118 ms per solve, the same 22 iterations).
template <class Get>
double row_sum(const SparseMatrix& a, Eigen::Index i, const Get& get) {
  const auto* inner = a.innerIndexPtr();
  const double* value = a.valuePtr();
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  auto k = a.outerIndexPtr()[i];
  const auto end = a.outerIndexPtr()[i + 1];
  for (; k + 4 <= end; k += 4) {
    s0 += value[k] * get(inner[k]);
    s1 += value[k + 1] * get(inner[k + 1]);
    s2 += value[k + 2] * get(inner[k + 2]);
    s3 += value[k + 3] * get(inner[k + 3]);
  }
  for (; k < end; ++k) s0 += value[k] * get(inner[k]);
  return (s0 + s1) + (s2 + s3);
}

/// row_sum(a, i, x) for an x that is zero outside the columns of entries [from, to) of row i
/// (entry indices, within the row), bit for bit: each entry goes into the partial sum row_sum gives
/// it (entry p of the row into sum p mod 4, the last len mod 4 entries into sum 0), in the same
/// order. The entries left out would add a_ij x 0 = +-0, which leaves a sum as it is: a sum that
/// starts at +0 never becomes -0.
double row_sum_part(const SparseMatrix& a, Eigen::Index i, Eigen::Index from, Eigen::Index to,
                    const double* x) {
  const auto* inner = a.innerIndexPtr();
  const double* value = a.valuePtr();
  const Eigen::Index begin = a.outerIndexPtr()[i];
  const Eigen::Index full = begin + (a.outerIndexPtr()[i + 1] - begin) / 4 * 4;  // end of the groups of 4
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  Eigen::Index k = from;
  for (; k < to && k < full && ((k - begin) & 3) != 0; ++k) s[(k - begin) & 3] += value[k] * x[inner[k]];
  double s0 = s[0], s1 = s[1], s2 = s[2], s3 = s[3];
  for (; k + 4 <= to && k + 4 <= full; k += 4) {
    s0 += value[k] * x[inner[k]];
    s1 += value[k + 1] * x[inner[k + 1]];
    s2 += value[k + 2] * x[inner[k + 2]];
    s3 += value[k + 3] * x[inner[k + 3]];
  }
  s[0] = s0;
  s[1] = s1;
  s[2] = s2;
  s[3] = s3;
  for (; k < to; ++k) s[k < full ? (k - begin) & 3 : 0] += value[k] * x[inner[k]];
  return (s[0] + s[1]) + (s[2] + s[3]);
}

/// Row i of A times x (row_sum).
double row_product(const SparseMatrix& a, Eigen::Index i, const Eigen::VectorXd& x) {
  const double* xv = x.data();
  return row_sum(a, i, [xv](Eigen::Index j) { return xv[j]; });
}

/// y = A x, one row per iteration (row_product): the bytes do not depend on the thread count.
void multiply(const SparseMatrix& a, const Eigen::VectorXd& x, Eigen::VectorXd& y) {
  const Eigen::Index n = a.rows();
  y.resize(n);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
  for (Eigen::Index i = 0; i < n; ++i) y[i] = row_product(a, i, x);
}

/// r = b - A x (r and x distinct), row by row as multiply.
void residual(const SparseMatrix& a, const Eigen::VectorXd& b, const Eigen::VectorXd& x, Eigen::VectorXd& r) {
  const Eigen::Index n = a.rows();
  r.resize(n);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
  for (Eigen::Index i = 0; i < n; ++i) r[i] = b[i] - row_product(a, i, x);
}

/// C = diag(scale) A B (+ plus), row-major, for the AMG setup (A P, R (A P), the smoothed
/// prolongation). Row i of C gathers a_ik b_kj over A's row in order, then each B row in order,
/// into a dense accumulator; its columns are written sorted. One thread computes a whole row, so the
/// bytes do not depend on the thread count. Exact zeros are dropped only with drop_zeros.
SparseMatrix product(const SparseMatrix& a, const SparseMatrix& b, const Eigen::VectorXd* scale = nullptr,
                     const SparseMatrix* plus = nullptr, bool drop_zeros = false) {
  const Eigen::Index n = a.rows(), m = b.cols();
  const auto* a_outer = a.outerIndexPtr();
  const auto* a_inner = a.innerIndexPtr();
  const double* a_value = a.valuePtr();
  const auto* b_outer = b.outerIndexPtr();
  const auto* b_inner = b.innerIndexPtr();
  const double* b_value = b.valuePtr();
  // Rows in fixed chunks, each with its own output, concatenated in row order afterwards.
  constexpr Eigen::Index kChunk = 256;  // small enough to balance two threads on a coarse level of ~2000 rows
  const Eigen::Index chunks = (n + kChunk - 1) / kChunk;
  std::vector<std::vector<std::int64_t>> chunk_columns(static_cast<std::size_t>(chunks));
  std::vector<std::vector<double>> chunk_values(static_cast<std::size_t>(chunks));
  std::vector<std::int64_t> count(static_cast<std::size_t>(n) + 1, 0);
#pragma omp parallel if (n > kParallelRows)
  {
    // sum is +0 outside the columns of the row being gathered (each row resets its own), so an
    // entry is added without a test (+0 + x is x, as x alone was); a column is listed at its
    // first entry by a branch-free append: whether an entry is its column's first is not
    // predictable (AP at dx = 1/80 on 1 thread: 12 % faster than with the branch).
    std::vector<std::int64_t> mark(static_cast<std::size_t>(m), -1);
    std::vector<double> sum(static_cast<std::size_t>(m), 0.0);
    std::vector<std::int64_t> columns;
#pragma omp for schedule(static)
    for (Eigen::Index chunk = 0; chunk < chunks; ++chunk) {
      auto& out_columns = chunk_columns[chunk];
      auto& out_values = chunk_values[chunk];
      for (Eigen::Index i = chunk * kChunk, end = std::min(n, i + kChunk); i < end; ++i) {
        std::size_t most =
            plus ? static_cast<std::size_t>(plus->outerIndexPtr()[i + 1] - plus->outerIndexPtr()[i]) : 0;
        for (auto k = a_outer[i]; k < a_outer[i + 1]; ++k) {
          const auto r = a_inner[k];
          most += static_cast<std::size_t>(b_outer[r + 1] - b_outer[r]);
        }
        if (columns.size() < most) columns.resize(most);
        std::int64_t* listed = columns.data();
        std::size_t count_listed = 0;
        for (auto k = a_outer[i]; k < a_outer[i + 1]; ++k) {
          const auto r = a_inner[k];
          const double av = a_value[k];
          for (auto l = b_outer[r]; l < b_outer[r + 1]; ++l) {
            const auto j = b_inner[l];
            listed[count_listed] = j;
            count_listed += mark[j] != i ? 1 : 0;
            mark[j] = i;
            sum[j] += av * b_value[l];
          }
        }
        if (scale)
          for (std::size_t c = 0; c < count_listed; ++c) sum[listed[c]] *= (*scale)[i];
        if (plus) {
          for (SparseMatrix::InnerIterator it(*plus, i); it; ++it) {
            const auto j = it.col();
            if (mark[j] != i) {
              mark[j] = i;
              sum[j] = it.value();
              listed[count_listed++] = j;
            } else {
              sum[j] = it.value() + sum[j];
            }
          }
        }
        std::sort(listed, listed + count_listed);
        const std::size_t before = out_columns.size();
        for (std::size_t c = 0; c < count_listed; ++c) {
          const auto j = listed[c];
          const double v = sum[j];
          sum[j] = 0.0;
          if (drop_zeros && v == 0.0) continue;
          out_columns.push_back(j);
          out_values.push_back(v);
        }
        count[i + 1] = static_cast<std::int64_t>(out_columns.size() - before);
      }
    }
  }
  for (Eigen::Index i = 0; i < n; ++i) count[i + 1] += count[i];
  SparseMatrix c(n, m);
  c.resizeNonZeros(count[n]);
  std::copy(count.begin(), count.end(), c.outerIndexPtr());
  auto* c_inner = c.innerIndexPtr();
  double* c_value = c.valuePtr();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
  for (Eigen::Index chunk = 0; chunk < chunks; ++chunk) {
    const auto at = count[chunk * kChunk];
    std::copy(chunk_columns[chunk].begin(), chunk_columns[chunk].end(), c_inner + at);
    std::copy(chunk_values[chunk].begin(), chunk_values[chunk].end(), c_value + at);
  }
  return c;
}

/// r = b - A x of the current iterate, when `valid`: the solve's first residual, which GMRES starts
/// from, and GMRES's last, which the solve reports. Passing it on saves two products with A per
/// solve and gives the same bits as computing it again (the same function on the same x).
struct Residual {
  Eigen::VectorXd r;
  bool valid = false;
  /// ||b - A x|| / ||b|| (or ||b - A x|| for b = 0) for the x that r belongs to (r computed if it
  /// is not valid).
  double relative(const SparseMatrix& a, const Eigen::VectorXd& b, const Eigen::VectorXd& x) {
    if (!valid) {
      residual(a, b, x, r);
      valid = true;
    }
    const double nb = norm(b), nr = norm(r);
    return nb > 0.0 ? nr / nb : nr;
  }
};

/// Divides every row (and its right side) by the row's largest absolute coefficient, so that rows
/// of phases with very different densities, and Neumann against MLPG_R rows, weigh alike
/// (method-notes §4 "equilibrate the rows"; the public code divides by the diagonal).
void equilibrate_rows(SparseMatrix& a, Eigen::VectorXd& b) {
#pragma omp parallel for schedule(static) if (a.outerSize() > kParallelRows)
  for (Eigen::Index r = 0; r < a.outerSize(); ++r) {
    double biggest = 0.0;
    for (SparseMatrix::InnerIterator it(a, r); it; ++it) biggest = std::max(biggest, std::abs(it.value()));
    if (biggest == 0.0) continue;
    const double s = 1.0 / biggest;
    for (SparseMatrix::InnerIterator it(a, r); it; ++it) it.valueRef() *= s;
    b[r] *= s;
  }
}

/// Smoothed-aggregation algebraic multigrid (Vanek, Mandel & Brezina 1996, "Algebraic multigrid by
/// smoothed aggregation for second and fourth order elliptic problems"), used as a preconditioner:
/// one V-cycle per application. Null space: the constant vector (the PPE is a Poisson
/// equation). Smoother: hybrid Gauss-Seidel over a fixed number of row blocks (forward before, backward
/// after the coarse correction): within a block rows are swept in order, across blocks the previous
/// iterate is used, so the result does not depend on the thread count. Coarsest level (<= kCoarse
/// unknowns, below the finest): dense complete orthogonal decomposition, a least-squares solve, because the Neumann
/// PPE without its border is singular (constants).
///
/// Rows and columns with many more entries than the rest (the border of the closed system: the
/// mean-pressure row and the uniform-source column) are left out of the hierarchy: their rows act as
/// the identity in the preconditioner, and the Krylov solver deals with the rank-2 remainder.
/// Parameters (measured on the vortex box of bench/step.cpp at N = 1e4 and 1e5, GMRES(100)):
/// strength 0.25 and two sweeps took 32 and 58 iterations; one sweep 65 / 72+ (GMRES(50));
/// strength 0.1, or the unsmoothed (tentative) prolongation, took 39 to 2000.
/// Strength counts only the couplings of the sign opposite to the diagonal (Ruge & Stueben's
/// criterion): the quadratic MLS rows also have small couplings of the diagonal's sign, which do
/// not smooth along their direction. With it and strength 0.5, per solve (2026-12-18, 1 thread):
/// vortex box 1e4 33 iterations (32 before), 1e5 37 in 1.05 s (71 in 1.96 s with |a_ij| and 0.25);
/// bubble-hysing-tc1 at dx = 1/80 (first 15 steps) 32.8 (43.4); Rayleigh-Taylor 60 x 120 49.9
/// (49.7); capillary wave 16.9 (15.9). |a_ij| with 0.5 was as good on the bubble (30.9) but made the
/// hierarchy heavier at 1e5 (36 iterations in 1.70 s), and 0.6 took 67 there.
class AmgPreconditioner {
 public:
  static constexpr Eigen::Index kCoarse = 300;
  static constexpr int kMaxLevels = 12;

  struct Parameters {
    /// j is a strong neighbour of i if -s a_ij >= strength * max_{k != i} (-s a_ik), s = sign(a_ii)
    double strength = 0.5;
    bool smooth_prolongation = true;
    int sweeps = 2;  ///< Gauss-Seidel sweeps before and after the coarse correction
    /// Jacobi weight of the prolongation smoothing, over rho(D^-1 A). 4/3 is the classical choice
    /// for symmetric problems; on these non-symmetric systems 1.2 took fewer GMRES iterations in
    /// every case measured (2026-12-21, 1 thread, warm starts at zero mean; 4/3 -> 1.2): vortex box
    /// (bench_solve) 1e4 32 -> 24, 1e5 34 -> 27; bubble-hysing-tc1 (first 19 steps) dx = 1/80
    /// 18.7 -> 12.5, 1/40 15.5 -> 13.5; capillary wave 15.6 -> 13.1; Rayleigh-Taylor 60 x 120
    /// 45.6 -> 38.0. 1.0 was better on the bubble (11.6 at 1/80) and worse on the vortex box (31 and
    /// 40); 1.1, 1.15, 1.25 and 1.3 lay between, none better than 1.2 on all of them.
    double omega = 1.2;
  };

  AmgPreconditioner() = default;

  AmgPreconditioner& compute(const SparseMatrix& a) {
    setup(a);
    return *this;
  }
  Eigen::ComputationInfo info() const { return info_; }

  /// x = M^{-1} b, one V-cycle from x = 0 (Eigen's interface, for BiCGSTAB).
  template <class Rhs>
  Eigen::VectorXd solve(const Rhs& b) const {
    Eigen::VectorXd x;
    const Eigen::VectorXd rhs = b;
    apply(rhs.data(), x);
    return x;
  }

  /// x = M^{-1} b, one V-cycle from x = 0, in the levels' preallocated vectors (no allocation, so
  /// no page faults, per application); b has rows() entries.
  void apply(const double* b, Eigen::VectorXd& x) const {
    Level& l = levels_.front();
    const Eigen::Index n = l.a.rows();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      l.b[i] = row_scale_[i] * b[i];
      l.x[i] = 0.0;
    }
    cycle(0);
    x.resize(n);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) x[i] = l.x[i];
  }

  /// AmgHierarchy::remap: the finest level rebuilt from `input` (its border, row scaling,
  /// diagonal and Gauss-Seidel starts), its prolongation's row i copied from row origin[i] of the
  /// one setup() built (none for origin[i] < 0 and on the border), restriction its transpose; the
  /// coarser levels and the coarsest factorisation as they were. A hierarchy with one level (too
  /// small to coarsen) is set up from `input` instead.
  void remap(const SparseMatrix& input, const std::vector<std::int64_t>& origin) {
    if (levels_.size() < 2) {
      setup(input);
      return;
    }
    SparseMatrix a = without_border(input);
    const Eigen::Index n = a.rows();
    const auto* from_outer = built_p_.outerIndexPtr();
    const auto origin_of = [&](Eigen::Index i) {
      const std::int64_t o = border_[i] || i >= static_cast<Eigen::Index>(origin.size()) ? -1 : origin[i];
      return o >= 0 && o < built_p_.rows() ? o : -1;
    };
    SparseMatrix p(n, built_p_.cols());
    auto* outer = p.outerIndexPtr();
    outer[0] = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const std::int64_t o = origin_of(i);
      outer[i + 1] = outer[i] + (o >= 0 ? from_outer[o + 1] - from_outer[o] : 0);
    }
    p.resizeNonZeros(outer[n]);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      const std::int64_t o = origin_of(i);
      if (o < 0) continue;
      std::copy(built_p_.innerIndexPtr() + from_outer[o], built_p_.innerIndexPtr() + from_outer[o + 1],
                p.innerIndexPtr() + outer[i]);
      std::copy(built_p_.valuePtr() + from_outer[o], built_p_.valuePtr() + from_outer[o + 1],
                p.valuePtr() + outer[i]);
    }
    Level& l = levels_.front();
    l.a = std::move(a);
    l.inv_diag = inverse_diagonal(l.a);
    l.upper = upper_starts(l.a);
    l.r = p.transpose();
    l.p = std::move(p);
    l.b.setZero(n);
    l.x.setZero(n);
    l.residual.setZero(n);
    l.old.setZero(n);
  }

 private:
  struct Level {
    SparseMatrix a;            ///< operator of this level
    Eigen::VectorXd inv_diag;  ///< 1 / a_ii (0 where a_ii = 0)
    /// Per row, the first entry whose column is i or more (columns are sorted): where the
    /// Gauss-Seidel sweep from zero stops (gauss_seidel_from_zero).
    std::vector<std::int64_t> upper;
    SparseMatrix p;            ///< prolongation from the next coarser level (rows: this level)
    SparseMatrix r;            ///< restriction to it, p^T
    // Work vectors of a V-cycle, sized once in setup: right side, iterate, residual, the iterate
    // before a Gauss-Seidel sweep.
    Eigen::VectorXd b, x, residual, old;
  };

  void setup(const SparseMatrix& input) {
    levels_.clear();
    levels_.reserve(kMaxLevels);  // no reallocation: it would copy the levels (their matrices)
    info_ = Eigen::Success;
    SparseMatrix a = without_border(input);
    while (true) {
      Level level;
      level.a = std::move(a);
      level.inv_diag = inverse_diagonal(level.a);
      level.upper = upper_starts(level.a);
      const Eigen::Index n = level.a.rows();
      // The finest level is always coarsened once, so that on small systems the preconditioner stays
      // a multigrid cycle rather than a direct solve (that is UMFPACK's job).
      if ((n <= kCoarse && !levels_.empty()) || static_cast<int>(levels_.size()) + 1 == kMaxLevels) {
        levels_.push_back(std::move(level));
        break;
      }
      SparseMatrix p = prolongation(level.a, level.inv_diag);
      if (p.cols() == 0 || p.cols() > n * 9 / 10) {  // coarsening stalled
        levels_.push_back(std::move(level));
        break;
      }
      level.r = p.transpose();
      a = product(level.r, product(level.a, p));
      level.p = std::move(p);
      levels_.push_back(std::move(level));
    }
    built_p_ = levels_.size() > 1 ? levels_.front().p : SparseMatrix();
    // Least squares on the coarsest level, with a relative rank threshold well above round-off:
    // the Neumann PPE without its border is singular (constants), and a round-off singular value
    // kept by the decomposition would amplify that mode by its inverse. Eigen's blocked dense products
    // choose their blocking by thread count; one thread keeps the bytes independent of it. Eigen's
    // thread count is then reset to "follow OpenMP" (0), which is what the engine uses everywhere.
    for (Level& l : levels_) {
      const Eigen::Index n = l.a.rows();
      l.b.setZero(n);
      l.x.setZero(n);
      l.residual.setZero(n);
      l.old.setZero(n);
    }
    Eigen::setNbThreads(1);
    coarse_.setThreshold(1e-10);
    coarse_.compute(Eigen::MatrixXd(levels_.back().a));
    Eigen::setNbThreads(0);
    if (coarse_.info() != Eigen::Success) info_ = Eigen::NumericalIssue;
  }

  /// The matrix the hierarchy is built from: rows scaled to a unit diagonal, and rows and columns
  /// with more than max(64, 8 x mean) entries (the border of the closed system) taken out, i.e.
  /// their rows replaced by identity rows and their columns dropped from the other rows. The unit
  /// diagonal matters: the Neumann rows of wall particles have a positive, the MLPG_R rows a negative
  /// diagonal, and aggregates that mix them would cancel on the coarse diagonal.
  SparseMatrix without_border(const SparseMatrix& a) {
    const Eigen::Index n = a.rows();
    const auto* outer = a.outerIndexPtr();
    const auto* inner = a.innerIndexPtr();
    const double* value = a.valuePtr();
    const double limit = std::max(64.0, 8.0 * static_cast<double>(a.nonZeros()) / static_cast<double>(std::max<Eigen::Index>(n, 1)));
    std::vector<std::int64_t> column_count(n, 0);
    for (Eigen::Index i = 0; i < n; ++i)
      for (auto k = outer[i]; k < outer[i + 1]; ++k) ++column_count[inner[k]];
    border_.assign(n, 0);
    row_scale_.setOnes(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      if (static_cast<double>(outer[i + 1] - outer[i]) > limit || static_cast<double>(column_count[i]) > limit) border_[i] = 1;
    }
    std::vector<std::int64_t> count(n + 1, 0);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      if (border_[i]) {
        count[i + 1] = 1;
        continue;
      }
      for (auto k = outer[i]; k < outer[i + 1]; ++k) {
        if (border_[inner[k]] || value[k] == 0.0) continue;
        ++count[i + 1];
        if (inner[k] == i) row_scale_[i] = 1.0 / value[k];
      }
    }
    for (Eigen::Index i = 0; i < n; ++i) count[i + 1] += count[i];
    SparseMatrix b(n, n);
    b.resizeNonZeros(count[n]);
    std::copy(count.begin(), count.end(), b.outerIndexPtr());
    auto* b_inner = b.innerIndexPtr();
    double* b_value = b.valuePtr();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      auto at = count[i];
      if (border_[i]) {
        b_inner[at] = i;
        b_value[at] = 1.0;
        continue;
      }
      for (auto k = outer[i]; k < outer[i + 1]; ++k) {
        if (border_[inner[k]] || value[k] == 0.0) continue;
        b_inner[at] = inner[k];
        b_value[at++] = row_scale_[i] * value[k];
      }
    }
    return b;
  }

  static std::vector<std::int64_t> upper_starts(const SparseMatrix& a) {
    const Eigen::Index n = a.rows();
    std::vector<std::int64_t> upper(static_cast<std::size_t>(n));
    const auto* outer = a.outerIndexPtr();
    const auto* inner = a.innerIndexPtr();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      auto k = outer[i];
      while (k < outer[i + 1] && inner[k] < i) ++k;
      upper[i] = k;
    }
    return upper;
  }

  static Eigen::VectorXd inverse_diagonal(const SparseMatrix& a) {
    const Eigen::Index n = a.rows();
    Eigen::VectorXd d = Eigen::VectorXd::Zero(n);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      for (SparseMatrix::InnerIterator it(a, i); it; ++it)
        if (it.col() == i && it.value() != 0.0) d[i] = 1.0 / it.value();
    }
    return d;
  }

  /// Greedy aggregation over the strength graph, then the tentative (piecewise
  /// constant) prolongation, smoothed by one damped Jacobi step with omega = 1.2 / rho(D^-1 A).
  SparseMatrix prolongation(const SparseMatrix& a, const Eigen::VectorXd& inv_diag) const {
    const Eigen::Index n = a.rows();
    // Strength from the row alone (symmetrising |a_ij| + |a_ji| gave the same iterations at 1.6 times
    // the setup cost).
    std::vector<std::vector<std::int64_t>> strong(n);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      // Coupling -s a_ij with s the sign of the diagonal (unit on the finest level).
      double s = -1.0;
      for (SparseMatrix::InnerIterator it(a, i); it; ++it)
        if (it.col() == i) s = it.value() < 0.0 ? 1.0 : -1.0;
      double biggest = 0.0;
      for (SparseMatrix::InnerIterator it(a, i); it; ++it)
        if (it.col() != i) biggest = std::max(biggest, s * it.value());
      for (SparseMatrix::InnerIterator it(a, i); it; ++it)
        if (it.col() != i && it.value() != 0.0 && s * it.value() >= parameters_.strength * biggest) strong[i].push_back(it.col());
    }
    std::vector<std::int64_t> aggregate(n, -1);
    std::int64_t count = 0;
    // Pass 1: a node whose strong neighbours are all free starts an aggregate with them.
    for (Eigen::Index i = 0; i < n; ++i) {
      if (aggregate[i] >= 0 || strong[i].empty()) continue;
      bool free = true;
      for (const auto j : strong[i]) free = free && aggregate[j] < 0;
      if (!free) continue;
      aggregate[i] = count;
      for (const auto j : strong[i]) aggregate[j] = count;
      ++count;
    }
    // Pass 2: the rest joins the aggregate of a strong neighbour (the strongest one).
    std::vector<std::int64_t> joined = aggregate;
    for (Eigen::Index i = 0; i < n; ++i) {
      if (aggregate[i] >= 0) continue;
      for (const auto j : strong[i]) {
        if (aggregate[j] >= 0) {
          joined[i] = aggregate[j];
          break;
        }
      }
    }
    aggregate = std::move(joined);
    // Pass 3: what is still free and has strong neighbours forms aggregates of its own.
    for (Eigen::Index i = 0; i < n; ++i) {
      if (aggregate[i] >= 0 || strong[i].empty()) continue;
      aggregate[i] = count;
      for (const auto j : strong[i])
        if (aggregate[j] < 0) aggregate[j] = count;
      ++count;
    }
    // Isolated nodes (no strong neighbour, e.g. the border rows) stay out: the smoother handles them.
    // The tentative prolongation: row i holds 1 / sqrt(|aggregate|) in the column of its aggregate
    // (no entry for a node left out), written straight into compressed rows.
    std::vector<double> size(count, 0.0);
    for (Eigen::Index i = 0; i < n; ++i)
      if (aggregate[i] >= 0) size[aggregate[i]] += 1.0;
    SparseMatrix tentative(n, count);
    {
      auto* outer = tentative.outerIndexPtr();
      outer[0] = 0;
      for (Eigen::Index i = 0; i < n; ++i) outer[i + 1] = outer[i] + (aggregate[i] >= 0 ? 1 : 0);
      tentative.resizeNonZeros(outer[n]);
      auto* inner = tentative.innerIndexPtr();
      double* value = tentative.valuePtr();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
      for (Eigen::Index i = 0; i < n; ++i) {
        if (aggregate[i] < 0) continue;
        inner[outer[i]] = static_cast<SparseMatrix::StorageIndex>(aggregate[i]);
        value[outer[i]] = 1.0 / std::sqrt(size[aggregate[i]]);
      }
    }
    if (!parameters_.smooth_prolongation || count == 0) return tentative;

    // rho(D^-1 A) by 15 power iterations from a fixed vector (deterministic).
    Eigen::VectorXd v = Eigen::VectorXd::LinSpaced(n, 1.0, 2.0), w;
    double rho = 1.0;
    for (int it = 0; it < 15; ++it) {
      multiply(a, v, w);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
      for (Eigen::Index i = 0; i < n; ++i) w[i] *= inv_diag[i];
      const double nw = norm(w);
      rho = nw / norm(v);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
      for (Eigen::Index i = 0; i < n; ++i) v[i] = w[i] / nw;
    }
    const double omega = parameters_.omega / rho;
    Eigen::VectorXd scale(n);
    for (Eigen::Index i = 0; i < n; ++i) scale[i] = -omega * inv_diag[i];
    return product(a, tentative, &scale, &tentative, true);  // (I - omega D^-1 A) tentative
  }

  /// The row blocks of a Gauss-Seidel sweep on n rows: two on a level swept in parallel, one
  /// otherwise. With one, the first coarse level of the vortex box at N = 1e4 (1710 rows, a third
  /// of the finest level's entries) was swept by one thread while the other waited. With more, more
  /// rows reach outside their block (46 % of the bubble's finest rows at dx = 1/80 with the 12
  /// blocks of n / 1024, about 4 % with two), and such a row costs a select per entry and smooths
  /// less: bubble at 1/80 to t = 0.3, 2 threads, three alternating pairs (2026-12-25): 8.27
  /// instead of 8.50 GMRES iterations per step, a V-cycle 16 % shorter, the solve 10 % shorter;
  /// vortex box (bench_solve) 22 iterations at 1e4 both ways, 25 instead of 26 at 1e5. Two blocks
  /// keep the bytes the same on 1 and 2 threads; a third thread would find no block of its own here.
  static Eigen::Index sweep_blocks(Eigen::Index n) { return n > kParallelRows ? 2 : 1; }

  /// Hybrid Gauss-Seidel: sweep_blocks(n) fixed row blocks swept in parallel, in order inside a
  /// block. The sweep reads the iterate of the other blocks from l.old, a copy taken before it.
  static void gauss_seidel(Level& l, bool forward) {
    const Eigen::Index n = l.a.rows();
    const Eigen::Index blocks = sweep_blocks(n);
    const double* b = l.b.data();
    const double* inv_diag = l.inv_diag.data();
    double* x = l.x.data();
    double* old = l.old.data();
    const auto* outer = l.a.outerIndexPtr();
    const auto* inner = l.a.innerIndexPtr();
#pragma omp parallel if (n > kParallelRows)
    {
      if (blocks > 1) {  // one block reads only itself
#pragma omp for schedule(static)
        for (Eigen::Index i = 0; i < n; ++i) old[i] = x[i];
      }
#pragma omp for schedule(static)
      for (Eigen::Index blk = 0; blk < blocks; ++blk) {
        const Eigen::Index lo = n * blk / blocks, hi = n * (blk + 1) / blocks;
        // j is in the block when 0 <= j - lo < hi - lo: one unsigned comparison, and both loads
        // are valid, so the select needs no branch. A row whose columns (sorted) all lie in the
        // block reads x alone: the same values, summed in the same order.
        const auto width = static_cast<std::uint64_t>(hi - lo);
        for (Eigen::Index s = 0; s < hi - lo; ++s) {
          const Eigen::Index i = forward ? lo + s : hi - 1 - s;
          const auto begin = outer[i], end = outer[i + 1];
          const bool inside = begin == end || (inner[begin] >= lo && inner[end - 1] < hi);
          const double sum = inside ? row_sum(l.a, i, [x](Eigen::Index j) { return x[j]; })
                                    : row_sum(l.a, i, [&](Eigen::Index j) {  // sum_j a_ij x_j
                                        const double xj = x[j], oj = old[j];
                                        return static_cast<std::uint64_t>(j - lo) < width ? xj : oj;
                                      });
          x[i] += inv_diag[i] * (b[i] - sum);
        }
      }
    }
  }

  /// gauss_seidel(l, true) when l.x is zero on entry, in fewer operations and with the same bits:
  /// row i of a block [lo, hi) then sees x_j != 0 only for lo <= j < i (the rows of its block
  /// swept before it), so row_sum_part sums those entries alone, and the copy of the iterate (all
  /// zero) is not needed.
  static void gauss_seidel_from_zero(Level& l) {
    const Eigen::Index n = l.a.rows();
    const Eigen::Index blocks = sweep_blocks(n);
    const double* b = l.b.data();
    const double* inv_diag = l.inv_diag.data();
    double* x = l.x.data();
    const auto* outer = l.a.outerIndexPtr();
    const auto* inner = l.a.innerIndexPtr();
    const std::int64_t* upper = l.upper.data();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index blk = 0; blk < blocks; ++blk) {
      const Eigen::Index lo = n * blk / blocks, hi = n * (blk + 1) / blocks;
      for (Eigen::Index i = lo; i < hi; ++i) {
        auto from = outer[i];
        while (from < upper[i] && inner[from] < lo) ++from;
        x[i] += inv_diag[i] * (b[i] - row_sum_part(l.a, i, from, upper[i], x));
      }
    }
  }

  /// One V-cycle on levels_[level] for its b, from its x.
  void cycle(std::size_t level) const {
    Level& l = levels_[level];
    if (level + 1 == levels_.size()) {
      Eigen::setNbThreads(1);
      l.x = coarse_.solve(l.b);
      Eigen::setNbThreads(0);
      return;
    }
    // Every level's cycle starts from x = 0 (apply, and c.x below).
    for (int s = 0; s < parameters_.sweeps; ++s) {
      if (s == 0) {
        gauss_seidel_from_zero(l);
      } else {
        gauss_seidel(l, true);
      }
    }
    residual(l.a, l.b, l.x, l.residual);
    Level& c = levels_[level + 1];
    multiply(l.r, l.residual, c.b);
    c.x.setZero();
    cycle(level + 1);
    const Eigen::Index n = l.a.rows();
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) l.x[i] += row_product(l.p, i, c.x);  // prolongation
    for (int s = 0; s < parameters_.sweeps; ++s) gauss_seidel(l, false);
  }

  Parameters parameters_;
  mutable std::vector<Level> levels_;  ///< mutable: the work vectors of the V-cycle
  SparseMatrix built_p_;               ///< the finest level's prolongation as setup() built it (for remap)
  std::vector<char> border_;  ///< 1 for the rows (and columns) left out of the hierarchy
  Eigen::VectorXd row_scale_;  ///< 1 / a_ii of the input matrix (1 where a_ii = 0 or on the border)
  Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> coarse_;
  Eigen::ComputationInfo info_ = Eigen::Success;
};

/// z = M^{-1} b: the AMG cycles in its own vectors, other preconditioners (ILUT) through Eigen's solve.
template <class Preconditioner>
void apply(const Preconditioner& m, const double* b, Eigen::VectorXd& z) {
  z = m.solve(Eigen::Map<const Eigen::VectorXd>(b, z.size()));
}
void apply(const AmgPreconditioner& m, const double* b, Eigen::VectorXd& z) { m.apply(b, z); }

/// Modified Gram-Schmidt of w against the basis vectors v[0..k]:
/// h[0..k] gets the coefficients, and ||w|| after it is returned. Each row of w sees the same
/// operations as in the textbook loop (w -= h_j v_j for j = 0..k, in order); the subtraction of
/// column j and the dot product with column j + 1 share one sweep over the rows, so there is one
/// barrier per column. The dot products are fixed-block reductions (block_dot), so the bytes do not
/// depend on the thread count.
double orthogonalise(const std::vector<Eigen::VectorXd>& v, int k, Eigen::VectorXd& w, double* h,
                     std::vector<double>& partial) {
  const Eigen::Index n = w.size();
  const Eigen::Index blocks = reduction_blocks(n);
  partial.resize(static_cast<std::size_t>(2 * blocks));
  double* const buffer[2] = {partial.data(), partial.data() + blocks};  // alternate: no race with readers
  double* const wp = w.data();
  double squared = 0.0;
#pragma omp parallel if (n > kParallelRows)
  {
#pragma omp for schedule(static)
    for (Eigen::Index blk = 0; blk < blocks; ++blk) {
      const Eigen::Index lo = blk * kReductionBlock, hi = std::min(n, lo + kReductionBlock);
      buffer[0][blk] = block_dot(v[0].data() + lo, wp + lo, hi - lo);
    }
    double c = 0.0;  // h_j, summed by every thread in the same order
    for (Eigen::Index blk = 0; blk < blocks; ++blk) c += buffer[0][blk];
    for (int j = 0; j <= k; ++j) {
#pragma omp master
      h[j] = c;
      const double* vj = v[j].data();
      const double* next = j < k ? v[j + 1].data() : wp;  // after the last column: ||w||^2
      double* out = buffer[(j + 1) % 2];
#pragma omp for schedule(static)
      for (Eigen::Index blk = 0; blk < blocks; ++blk) {
        const Eigen::Index lo = blk * kReductionBlock, hi = std::min(n, lo + kReductionBlock);
        for (Eigen::Index i = lo; i < hi; ++i) wp[i] -= c * vj[i];
        out[blk] = block_dot(next + lo, wp + lo, hi - lo);
      }
      c = 0.0;
      for (Eigen::Index blk = 0; blk < blocks; ++blk) c += out[blk];
    }
#pragma omp master
    squared = c;
  }
  return std::sqrt(squared);
}

/// Restarted flexible GMRES(m) (Saad, "Iterative methods for sparse linear systems", Alg. 9.6: right
/// preconditioning that keeps z_k = M^{-1} v_k): its residual estimate is the true residual
/// ||b - A x|| up to round-off, so the stopping test is on the unpreconditioned system. Keeping the
/// z_k makes the update x += Z_k y, where Alg. 9.5 applies M^{-1} once more to V_k y: one V-cycle of
/// the about nine per solve of the bubble at dx = 1/80, for k more vectors. Modified Gram-Schmidt
/// (orthogonalise above), Givens rotations. Every vector operation is a
/// row-parallel loop or a fixed-block reduction, so the bytes do not depend on the thread count.
/// Returns the iterations used; x holds the initial guess on entry.
template <class Preconditioner>
int gmres(const SparseMatrix& a, const Eigen::VectorXd& b, Eigen::VectorXd& x, const Preconditioner& m,
          int restart, int max_iterations, double tolerance, bool& converged, Residual& res) {
  const Eigen::Index n = b.size();
  const double target = tolerance * norm(b);
  // The basis vectors are allocated as they are needed (73 of the 101 at N = 1e5), each from the
  // heap: one (n x 101) matrix was 80 MB at 1e5, above glibc's mmap threshold, so every solve
  // mapped it afresh and took 14 000 page faults writing into it.
  std::vector<Eigen::VectorXd> v, zs;
  v.reserve(static_cast<std::size_t>(restart) + 1);
  zs.reserve(static_cast<std::size_t>(restart));
  const auto column = [&](int k) -> double* {
    while (static_cast<int>(v.size()) <= k) v.emplace_back(n);
    return v[static_cast<std::size_t>(k)].data();
  };
  const auto preconditioned = [&](int k) -> Eigen::VectorXd& {
    while (static_cast<int>(zs.size()) <= k) zs.emplace_back(n);
    return zs[static_cast<std::size_t>(k)];
  };
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(restart + 1, restart);
  Eigen::VectorXd cs(restart), sn(restart), g(restart + 1);
  // w is the residual of x at the start of each cycle and at the end (res.r, which the caller
  // may have computed for this x already), the new Krylov vector in between.
  Eigen::VectorXd& w = res.r;
  if (!res.valid) residual(a, b, x, w);
  res.valid = false;
  std::vector<double> partial;
  int total = 0;
  converged = false;
  bool first = true;
  while (total < max_iterations) {
    if (!first) residual(a, b, x, w);
    first = false;
    const double beta = norm(w);
    if (beta <= target) {
      converged = true;
      res.valid = true;
      return total;
    }
    {
      double* v0 = column(0);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
      for (Eigen::Index i = 0; i < n; ++i) v0[i] = w[i] / beta;
    }
    g.setZero();
    g[0] = beta;
    int k = 0;
    for (; k < restart && total < max_iterations; ++k, ++total) {
      Eigen::VectorXd& z = preconditioned(k);
      apply(m, column(k), z);
      multiply(a, z, w);
      h(k + 1, k) = orthogonalise(v, k, w, h.col(k).data(), partial);
      if (h(k + 1, k) != 0.0) {
        const double hk = h(k + 1, k);
        double* vk = column(k + 1);
#pragma omp parallel for schedule(static) if (n > kParallelRows)
        for (Eigen::Index i = 0; i < n; ++i) vk[i] = w[i] / hk;
      }
      for (int j = 0; j < k; ++j) {
        const double t = cs[j] * h(j, k) + sn[j] * h(j + 1, k);
        h(j + 1, k) = -sn[j] * h(j, k) + cs[j] * h(j + 1, k);
        h(j, k) = t;
      }
      const double d = std::hypot(h(k, k), h(k + 1, k));
      cs[k] = h(k, k) / d;
      sn[k] = h(k + 1, k) / d;
      h(k, k) = d;
      h(k + 1, k) = 0.0;
      g[k + 1] = -sn[k] * g[k];
      g[k] = cs[k] * g[k];
      if (std::abs(g[k + 1]) <= target) {
        ++k;
        ++total;
        break;
      }
    }
    // x += Z_k y with H_k y = g_k (upper triangular); Z_k y row by row, columns in order.
    const Eigen::VectorXd y = h.topLeftCorner(k, k).triangularView<Eigen::Upper>().solve(g.head(k));
#pragma omp parallel for schedule(static) if (n > kParallelRows)
    for (Eigen::Index i = 0; i < n; ++i) {
      double s = 0.0;
      for (int j = 0; j < k; ++j) s += zs[static_cast<std::size_t>(j)][i] * y[j];
      x[i] += s;
    }
  }
  if (!first) residual(a, b, x, w);  // (first: no iteration was allowed, w is x's residual)
  res.valid = true;
  converged = norm(w) <= target;
  return total;
}

/// The iterative solve with a set-up preconditioner, from the guess in x, for at most
/// max_iterations: restarted GMRES (above) or Eigen's BiCGSTAB (van der Vorst 1992). Returns
/// whether it converged.
template <class Preconditioner>
bool krylov_iterate(const SparseMatrix& a, const Eigen::VectorXd& b, Eigen::VectorXd& x,
                    const SolverOptions& options, const Preconditioner& preconditioner, int max_iterations,
                    int& iterations, Residual& res) {
  if (options.krylov == KrylovMethod::gmres) {
    bool converged = false;
    iterations = gmres(a, b, x, preconditioner, options.gmres_restart, max_iterations, options.tolerance,
                       converged, res);
    return converged;
  }
  res.valid = false;  // BiCGSTAB moves x
  Eigen::Index iters = max_iterations;
  double error = options.tolerance;
  const bool ok = Eigen::internal::bicgstab(a, b, x, preconditioner, iters, error);
  iterations = static_cast<int>(iters);
  return ok && error <= options.tolerance;
}

/// The same with the preconditioner set up from A first. Returns whether it converged; false also
/// when the preconditioner could not be set up (its info() then says so).
template <class Preconditioner>
bool krylov_solve(const SparseMatrix& a, const Eigen::VectorXd& b, Eigen::VectorXd& x,
                  const SolverOptions& options, Preconditioner& preconditioner, int& iterations,
                  Residual& res) {
  preconditioner.compute(a);
  if (preconditioner.info() != Eigen::Success) return false;
  return krylov_iterate(a, b, x, options, preconditioner, options.max_iterations, iterations, res);
}

std::string method_name(const SolverOptions& o) {
  return std::string(o.krylov == KrylovMethod::gmres ? "GMRES(" + std::to_string(o.gmres_restart) + ")" : "BiCGSTAB") +
         (o.preconditioner == Preconditioner::amg ? " + AMG" : " + ILUT");
}

}  // namespace

struct AmgHierarchy::Impl {
  AmgPreconditioner amg;
  bool built = false;
};

AmgHierarchy::AmgHierarchy() : impl_(std::make_unique<Impl>()) {}
AmgHierarchy::~AmgHierarchy() = default;
AmgHierarchy::AmgHierarchy(AmgHierarchy&&) noexcept = default;
AmgHierarchy& AmgHierarchy::operator=(AmgHierarchy&&) noexcept = default;

bool AmgHierarchy::build(const SparseMatrix& equilibrated) {
  impl_->amg.compute(equilibrated);
  impl_->built = impl_->amg.info() == Eigen::Success;
  if (!impl_->built) impl_->amg = AmgPreconditioner();
  return impl_->built;
}

bool AmgHierarchy::empty() const { return !impl_->built; }

void AmgHierarchy::remap(const SparseMatrix& equilibrated, const std::vector<std::int64_t>& origin) {
  if (!impl_->built) return;
  impl_->amg.remap(equilibrated, origin);
  impl_->built = impl_->amg.info() == Eigen::Success;
  if (!impl_->built) impl_->amg = AmgPreconditioner();
}

struct AmgAccess {
  static const AmgPreconditioner& of(const AmgHierarchy& h) { return h.impl_->amg; }
};

SolverOptions solver_options(LinearSolverKind kind) {
  SolverOptions o;
  o.kind = kind;
  if (kind == LinearSolverKind::bicgstab_ilut) {
    o.krylov = KrylovMethod::bicgstab;
    o.preconditioner = Preconditioner::ilut;
  }
  return o;
}

SolveReport solve_linear(SparseMatrix& a, Eigen::VectorXd& b, Eigen::VectorXd& x, const SolverOptions& options) {
  SolveReport report;
  equilibrate_rows(a, b);
  if (x.size() != b.size()) x = Eigen::VectorXd::Zero(b.size());
  if (b.size() == 0 || b.isZero(0.0)) {  // the exact solution is 0; Krylov solvers would report junk counts
    x.setZero();
    report.ok = true;
    return report;
  }
  Residual res;  // of x, carried through the Krylov solves
  report.initial_residual = res.relative(a, b, x);

  if (options.kind == LinearSolverKind::umfpack) {
    Eigen::SparseMatrix<double, Eigen::ColMajor, int> ac = a.cast<double>();
    Eigen::UmfPackLU<Eigen::SparseMatrix<double, Eigen::ColMajor, int>> lu;
    lu.compute(ac);
    if (lu.info() != Eigen::Success) {
      report.message = "UMFPACK factorisation failed (singular matrix?)";
      return report;
    }
    x = lu.solve(b);
    if (lu.info() != Eigen::Success) {
      report.message = "UMFPACK solve failed";
      return report;
    }
  } else {
    bool converged = false, set_up = false;
    if (options.preconditioner == Preconditioner::amg && options.hierarchy != nullptr) {
      // The kept hierarchy first (when asked), within its own iteration budget; then, if that did
      // not converge, one built from this matrix, continuing from where the first stopped.
      AmgHierarchy& hierarchy = *options.hierarchy;
      set_up = true;
      if (options.reuse_hierarchy && options.remap != nullptr) hierarchy.remap(a, *options.remap);
      if (options.reuse_hierarchy && !hierarchy.empty()) {
        const int budget = std::min(options.max_iterations, std::max(options.reuse_max_iterations, 1));
        converged =
            krylov_iterate(a, b, x, options, AmgAccess::of(hierarchy), budget, report.iterations, res);
        report.hierarchy_rebuilt = !converged;
      }
      if (!converged) {
        report.hierarchy_built = true;
        set_up = hierarchy.build(a);
        int more = 0;
        if (set_up) {
          converged = krylov_iterate(a, b, x, options, AmgAccess::of(hierarchy),
                                     std::max(options.max_iterations - report.iterations, 0), more, res);
        }
        report.iterations += more;
      }
    } else if (options.preconditioner == Preconditioner::amg) {
      AmgPreconditioner amg;
      converged = krylov_solve(a, b, x, options, amg, report.iterations, res);
      set_up = amg.info() == Eigen::Success;
      report.hierarchy_built = true;
    } else {
      Eigen::IncompleteLUT<double, SparseMatrix::StorageIndex> ilut;
      ilut.setDroptol(options.ilut_drop_tolerance);
      ilut.setFillfactor(options.ilut_fill_factor);
      converged = krylov_solve(a, b, x, options, ilut, report.iterations, res);
      set_up = ilut.info() == Eigen::Success;
    }
    if (!set_up) {
      report.message = method_name(options) + ": the preconditioner could not be set up";
      return report;
    }
    if (!converged) {
      report.residual = res.relative(a, b, x);
      report.message = method_name(options) + " did not converge in " + std::to_string(report.iterations) +
                       " iterations (relative residual " + scientific(report.residual) + ")";
      return report;
    }
  }
  if (options.kind == LinearSolverKind::umfpack) res.valid = false;  // x is the direct solve's
  report.residual = res.relative(a, b, x);
  if (!std::isfinite(report.residual)) {
    report.message = "linear solve produced a non-finite solution";
    return report;
  }
  // A direct solve is judged by a fixed bound: a larger residual means a (nearly) singular matrix.
  const double bound = options.kind == LinearSolverKind::umfpack ? 1e-6 : std::max(10.0 * options.tolerance, 1e-10);
  report.ok = report.residual <= bound;
  if (!report.ok) report.message = "relative residual " + scientific(report.residual) + " above the bound " + scientific(bound);
  return report;
}

}  // namespace mlpgr
