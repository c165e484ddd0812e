#pragma once
/// Sparse linear solves of the pressure system (method-notes §10): an iterative Krylov solver,
/// warm-started, or SuiteSparse UMFPACK (direct) through Eigen's wrapper. Rows are equilibrated
/// (divided by their largest coefficient) before either solver runs.
///
/// The default solver (`LinearSolverKind::gmres_amg`, the manifest's "gmres-amg") is restarted
/// flexible GMRES(100) (right preconditioning that keeps M^{-1} v_k), preconditioned by a
/// smoothed-aggregation algebraic multigrid V-cycle: chosen
/// by measurement (docs/performance.md). On the vortex box of bench/step.cpp it needed 32 and
/// 58 iterations at 1e4 and 1e5 particles (33 and 37 with the strength criterion of 2026-12-18,
/// linear_solver.cpp) and was 4 (1e4) to 10 (1e5) times faster than UMFPACK,
/// where BiCGSTAB + ILUT (the method-notes proposal, "bicgstab") needs ~60 iterations at
/// 1e4 and stalls at a true residual of 3e-5 at 4e4 to 1e5.
#include <Eigen/SparseCore>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mlpgr/case.hpp"

namespace mlpgr {

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::RowMajor, std::int32_t>;

struct SolveReport {
  bool ok = false;
  int iterations = 0;      ///< Krylov iterations (0 for the direct solver)
  double residual = 0.0;   ///< ||A x - b|| / ||b|| of the equilibrated system (||b|| = 0: absolute)
  double initial_residual = 0.0;  ///< the same for the guess x had on entry (0 when b = 0)
  std::string message;     ///< why it failed, when it failed (or why the stepper fell back)
  bool fell_back = false;  ///< the iterative solver failed and the stepper solved directly instead
  /// GMRES + AMG: the multigrid hierarchy was built from this solve's (equilibrated) matrix; false
  /// when the one kept in SolverOptions::hierarchy from an earlier solve served.
  bool hierarchy_built = false;
  /// ... and it was built after the kept one had not converged within reuse_max_iterations.
  bool hierarchy_rebuilt = false;
};

enum class KrylovMethod { gmres, bicgstab };
enum class Preconditioner { amg, ilut };

/// A smoothed-aggregation multigrid hierarchy kept between solves (method.preconditioner_reuse):
/// its setup (strength graph, aggregation, smoothed prolongation, Galerkin products) is about half
/// of a GMRES + AMG solve, and the pressure matrix of the next few steps is close to the one it was
/// built from. The setup is deterministic and independent of the thread count, so a hierarchy built
/// again from the same matrix (a resumed run, State::preconditioner) is the same bytes.
class AmgHierarchy {
 public:
  AmgHierarchy();
  ~AmgHierarchy();
  AmgHierarchy(AmgHierarchy&&) noexcept;
  AmgHierarchy& operator=(AmgHierarchy&&) noexcept;
  /// Builds it from an equilibrated matrix (as solve_linear leaves it). Returns false when the
  /// coarsest level cannot be factorised; the hierarchy is then empty.
  bool build(const SparseMatrix& equilibrated);
  [[nodiscard]] bool empty() const;
  /// Carries a built hierarchy over to a system on other unknowns (after a remeshing, or when the
  /// interface particles change the pressure slots), in place of a new build: the finest level
  /// becomes the equilibrated matrix given (its smoother, border and row scaling are that
  /// matrix's), its prolongation's row i is row origin[i] of the prolongation the build made (an
  /// unknown of the build's system near unknown i; none for origin[i] < 0), and the coarser levels
  /// stay the build's. The coarse correction is then not the Galerkin one of the new matrix, only
  /// close to it while the unknowns stay close to the build's. A hierarchy too small to coarsen is
  /// built from the matrix instead. Deterministic and independent of the thread count.
  void remap(const SparseMatrix& equilibrated, const std::vector<std::int64_t>& origin);

 private:
  friend struct AmgAccess;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct SolverOptions {
  /// umfpack: direct; otherwise the iterative solver given by krylov and preconditioner
  /// (solver_options sets them from the kind).
  LinearSolverKind kind = LinearSolverKind::gmres_amg;
  KrylovMethod krylov = KrylovMethod::gmres;
  Preconditioner preconditioner = Preconditioner::amg;
  int gmres_restart = 100;  ///< 50 took 72 instead of 58 iterations at N = 1e5
  double tolerance = 1e-8;  ///< relative residual ||b - A x|| / ||b|| of the equilibrated system
  int max_iterations = 2000;
  double ilut_drop_tolerance = 1e-4;
  int ilut_fill_factor = 4;
  /// GMRES + AMG only. nullptr: a hierarchy is built for the solve and dropped. Otherwise the
  /// hierarchy kept here: with reuse_hierarchy and a non-empty one it preconditions this solve as
  /// it is, for at most reuse_max_iterations; if that does not converge (or without
  /// reuse_hierarchy, or when it is empty) it is built from this matrix and GMRES goes on (from
  /// where it stopped) with the rest of max_iterations. SolveReport::hierarchy_built says which.
  AmgHierarchy* hierarchy = nullptr;
  bool reuse_hierarchy = false;
  int reuse_max_iterations = 2000;
  /// With reuse_hierarchy: the kept hierarchy is first remapped (AmgHierarchy::remap) onto this
  /// solve's matrix with these origins, one per row; nullptr: it serves as it is.
  const std::vector<std::int64_t>* remap = nullptr;
};

/// The options of a solver kind: GMRES + AMG, BiCGSTAB + ILUT or UMFPACK, other fields at their defaults.
SolverOptions solver_options(LinearSolverKind kind);

/// Solves A x = b; x holds the initial guess on entry (warm start) and the solution on exit.
/// A and b are equilibrated in place. Never throws on non-convergence: the caller decides (the
/// stepper turns !ok into a NumericalError naming step and time).
SolveReport solve_linear(SparseMatrix& a, Eigen::VectorXd& b, Eigen::VectorXd& x, const SolverOptions& options);

}  // namespace mlpgr
