#include "mlpgr/linear_solver.hpp"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/UmfPackSupport>
#include <cmath>
#include <cstdio>

namespace mlpgr {

namespace {

/// Divides every row (and its right side) by the row's largest absolute coefficient, so that rows
/// of phases with very different densities, and Neumann against MLPG_R rows, weigh alike
/// (method-notes §4 "equilibrate the rows"; the public code divides by the diagonal).
void equilibrate_rows(SparseMatrix& a, Eigen::VectorXd& b) {
  for (Eigen::Index r = 0; r < a.outerSize(); ++r) {
    double biggest = 0.0;
    for (SparseMatrix::InnerIterator it(a, r); it; ++it) biggest = std::max(biggest, std::abs(it.value()));
    if (biggest == 0.0) continue;
    const double s = 1.0 / biggest;
    for (SparseMatrix::InnerIterator it(a, r); it; ++it) it.valueRef() *= s;
    b[r] *= s;
  }
}

std::string scientific(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3e", v);
  return buf;
}

double relative_residual(const SparseMatrix& a, const Eigen::VectorXd& b, const Eigen::VectorXd& x) {
  const double nb = b.norm();
  const double nr = (a * x - b).norm();
  return nb > 0.0 ? nr / nb : nr;
}

}  // namespace

SolveReport solve_linear(SparseMatrix& a, Eigen::VectorXd& b, Eigen::VectorXd& x, const SolverOptions& options) {
  SolveReport report;
  equilibrate_rows(a, b);
  if (x.size() != b.size()) x = Eigen::VectorXd::Zero(b.size());
  if (b.size() == 0 || b.isZero(0.0)) {  // the exact solution is 0; Krylov solvers would report junk counts
    x.setZero();
    report.ok = true;
    return report;
  }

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
    Eigen::BiCGSTAB<SparseMatrix, Eigen::IncompleteLUT<double, std::int64_t>> solver;
    solver.preconditioner().setDroptol(options.ilut_drop_tolerance);
    solver.preconditioner().setFillfactor(options.ilut_fill_factor);
    solver.setTolerance(options.tolerance);
    solver.setMaxIterations(options.max_iterations);
    solver.compute(a);
    if (solver.info() != Eigen::Success) {
      report.message = "ILUT preconditioner failed";
      return report;
    }
    const Eigen::VectorXd guess = x;
    x = solver.solveWithGuess(b, guess);
    report.iterations = static_cast<int>(solver.iterations());
    if (solver.info() != Eigen::Success) {
      report.residual = relative_residual(a, b, x);
      report.message = "BiCGSTAB did not converge in " + std::to_string(report.iterations) +
                       " iterations (relative residual " + scientific(report.residual) + ")";
      return report;
    }
  }
  report.residual = relative_residual(a, b, x);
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
