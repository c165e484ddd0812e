#pragma once
/// Sparse linear solves of the pressure system (method-notes §10): BiCGSTAB with an incomplete-LU
/// (ILUT) preconditioner, warm-started, or SuiteSparse UMFPACK (direct) through Eigen's wrapper.
/// Rows are equilibrated (divided by their largest coefficient) before either solver runs.
#include <Eigen/SparseCore>
#include <string>

#include "mlpgr/case.hpp"

namespace mlpgr {

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor, std::int64_t>;

struct SolveReport {
  bool ok = false;
  int iterations = 0;      ///< Krylov iterations (0 for the direct solver)
  double residual = 0.0;   ///< ||A x - b|| / ||b|| of the equilibrated system (||b|| = 0: absolute)
  std::string message;     ///< why it failed, when it failed (or why the stepper fell back)
  bool fell_back = false;  ///< the iterative solver failed and the stepper solved directly instead
};

struct SolverOptions {
  LinearSolverKind kind = LinearSolverKind::bicgstab;
  double tolerance = 1e-8;
  int max_iterations = 2000;
  double ilut_drop_tolerance = 1e-4;
  int ilut_fill_factor = 4;
};

/// Solves A x = b; x holds the initial guess on entry (warm start) and the solution on exit.
/// A and b are equilibrated in place. Never throws on non-convergence: the caller decides (the
/// stepper turns !ok into a NumericalError naming step and time).
SolveReport solve_linear(SparseMatrix& a, Eigen::VectorXd& b, Eigen::VectorXd& x, const SolverOptions& options);

}  // namespace mlpgr
