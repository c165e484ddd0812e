// The pressure-system solvers of engine/src/linear_solver.cpp on a model of the engine's closed
// system: the 5-point Laplacian on an n x n grid with Neumann boundaries (rows sum to zero, so the
// constants are its null space), with wall-like rows of the opposite sign on the boundary, bordered
// as in Simulation::step by a uniform-source column and a mean-pressure row. Every solver must
// reach the manufactured solution, and GMRES + AMG must give the same bytes on 1, 2 and 3 threads.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "mlpgr/linear_solver.hpp"

namespace {

struct System {
  mlpgr::SparseMatrix a;
  Eigen::VectorXd b;
  Eigen::VectorXd exact;
};

System bordered_neumann(int n) {
  const std::int64_t np = static_cast<std::int64_t>(n) * n, nu = np + 1;
  std::vector<Eigen::Triplet<double, std::int64_t>> t;
  Eigen::VectorXd exact(nu);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const std::int64_t r = static_cast<std::int64_t>(j) * n + i;
      const bool boundary = i == 0 || j == 0 || i == n - 1 || j == n - 1;
      const double sign = boundary ? -1.0 : 1.0;  // Neumann-like rows: positive diagonal
      double diag = 0.0;
      const int di[] = {1, -1, 0, 0}, dj[] = {0, 0, 1, -1};
      for (int k = 0; k < 4; ++k) {
        const int ii = i + di[k], jj = j + dj[k];
        if (ii < 0 || jj < 0 || ii >= n || jj >= n) continue;
        t.emplace_back(r, static_cast<std::int64_t>(jj) * n + ii, sign * 1.0);
        diag -= sign * 1.0;
      }
      t.emplace_back(r, r, diag);
      t.emplace_back(r, np, -0.25 / (static_cast<double>(n) * n));  // uniform source
      t.emplace_back(np, r, 1.0 / static_cast<double>(np));          // mean pressure
      const double x = (i + 0.5) / n, y = (j + 0.5) / n;
      exact[r] = std::cos(M_PI * x) * std::cos(2.0 * M_PI * y) + 0.3 * x * y;
    }
  }
  exact.head(np).array() -= exact.head(np).mean();
  exact[np] = 0.7;
  System s;
  s.a.resize(nu, nu);
  s.a.setFromTriplets(t.begin(), t.end());
  s.b = s.a * exact;
  s.exact = exact;
  return s;
}

mlpgr::SolveReport solve(const System& s, const mlpgr::SolverOptions& o, Eigen::VectorXd& x) {
  mlpgr::SparseMatrix a = s.a;
  Eigen::VectorXd b = s.b;
  x = Eigen::VectorXd::Zero(b.size());
  return mlpgr::solve_linear(a, b, x, o);
}

TEST(LinearSolver, EverySolverReachesTheManufacturedSolution) {
  const System s = bordered_neumann(40);
  struct Case {
    mlpgr::LinearSolverKind kind;
    mlpgr::KrylovMethod krylov;
    mlpgr::Preconditioner preconditioner;
  };
  using K = mlpgr::KrylovMethod;
  using P = mlpgr::Preconditioner;
  const Case cases[] = {{mlpgr::LinearSolverKind::gmres_amg, K::gmres, P::amg},
                        {mlpgr::LinearSolverKind::gmres_amg, K::bicgstab, P::amg},
                        {mlpgr::LinearSolverKind::gmres_amg, K::gmres, P::ilut},
                        {mlpgr::LinearSolverKind::gmres_amg, K::bicgstab, P::ilut},
                        {mlpgr::LinearSolverKind::umfpack, K::gmres, P::amg}};
  for (const Case& c : cases) {
    mlpgr::SolverOptions o;
    o.kind = c.kind;
    o.krylov = c.krylov;
    o.preconditioner = c.preconditioner;
    o.tolerance = 1e-10;
    Eigen::VectorXd x;
    const mlpgr::SolveReport r = solve(s, o, x);
    SCOPED_TRACE(static_cast<int>(c.kind) * 100 + static_cast<int>(c.krylov) * 10 + static_cast<int>(c.preconditioner));
    ASSERT_TRUE(r.ok) << r.message;
    EXPECT_LE(r.residual, 1e-9);
    EXPECT_LT((x - s.exact).lpNorm<Eigen::Infinity>(), 1e-6 * s.exact.lpNorm<Eigen::Infinity>());
  }
}

TEST(LinearSolver, GmresAmgIterationsGrowSlowlyWithSize) {
  int iterations[2] = {0, 0};
  const int sizes[2] = {32, 128};
  for (int k = 0; k < 2; ++k) {
    Eigen::VectorXd x;
    const mlpgr::SolveReport r = solve(bordered_neumann(sizes[k]), mlpgr::SolverOptions{}, x);
    ASSERT_TRUE(r.ok) << r.message;
    iterations[k] = r.iterations;
  }
  std::printf("GMRES + AMG iterations: %d at 32^2, %d at 128^2 unknowns\n", iterations[0], iterations[1]);
  EXPECT_LE(iterations[1], 3 * iterations[0] + 10);  // ILU-type preconditioners grow ~4x here
}

// Every loop of the solver above 4000 rows runs in parallel, and its reductions sum over fixed
// blocks: 32 401 unknowns put the finest and the first coarse level (5445 rows) above that size, so
// every parallel path runs. 3 threads split the blocks unevenly.
TEST(LinearSolver, GmresAmgGivesTheSameBytesOnOneTwoAndThreeThreads) {
  const System s = bordered_neumann(180);
  const int saved = omp_get_max_threads();
  Eigen::VectorXd x[3];
  mlpgr::SolveReport r[3];
  for (int t = 0; t < 3; ++t) {
    omp_set_num_threads(t + 1);
    r[t] = solve(s, mlpgr::SolverOptions{}, x[t]);
  }
  omp_set_num_threads(saved);
  for (int t = 0; t < 3; ++t) {
    ASSERT_TRUE(r[t].ok) << r[t].message;
    EXPECT_LE(r[t].residual, 1e-8);
  }
  for (int t = 1; t < 3; ++t) {
    SCOPED_TRACE(t + 1);
    EXPECT_EQ(r[0].iterations, r[t].iterations);
    EXPECT_EQ(std::memcmp(&r[0].residual, &r[t].residual, sizeof(double)), 0);
    ASSERT_EQ(x[0].size(), x[t].size());
    EXPECT_EQ(std::memcmp(x[0].data(), x[t].data(), sizeof(double) * static_cast<std::size_t>(x[0].size())), 0);
  }
}

TEST(LinearSolver, NonConvergenceIsReportedNotAccepted) {
  mlpgr::SolverOptions o;
  o.max_iterations = 2;
  Eigen::VectorXd x;
  const mlpgr::SolveReport r = solve(bordered_neumann(40), o, x);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("GMRES(100) + AMG did not converge in 2 iterations"), std::string::npos) << r.message;
}

// The system of bordered_neumann with its grid coefficients varied smoothly by up to +-amplitude
// (a_ij -> a_ij (1 + amplitude sin(...)), diagonals kept as minus the row sums): the kind of change
// the pressure matrix sees between steps, and a way to make a far one.
System varied(int n, double amplitude) {
  System s = bordered_neumann(n);
  const Eigen::Index np = static_cast<Eigen::Index>(n) * n;
  for (Eigen::Index r = 0; r < np; ++r) {
    double off = 0.0;
    for (mlpgr::SparseMatrix::InnerIterator it(s.a, r); it; ++it) {
      if (it.col() == r || it.col() == np) continue;
      it.valueRef() *= 1.0 + amplitude * std::sin(0.37 * static_cast<double>(r + 3 * it.col()));
      off += it.value();
    }
    s.a.coeffRef(r, r) = -off;
  }
  s.b = s.a * s.exact;
  return s;
}

mlpgr::SolveReport solve_kept(const System& s, mlpgr::AmgHierarchy& h, bool reuse, Eigen::VectorXd& x,
                              int budget = 2000) {
  mlpgr::SolverOptions o;
  o.tolerance = 1e-10;
  o.hierarchy = &h;
  o.reuse_hierarchy = reuse;
  o.reuse_max_iterations = budget;
  mlpgr::SparseMatrix a = s.a;
  Eigen::VectorXd b = s.b;
  x = Eigen::VectorXd::Zero(b.size());
  return mlpgr::solve_linear(a, b, x, o);
}

// Two kept hierarchies that must be the same: each preconditions the solve of s (neither is built
// again), in the same iterations, to the same bytes.
void expect_same_solves(const System& s, mlpgr::AmgHierarchy& h1, mlpgr::AmgHierarchy& h2) {
  Eigen::VectorXd x1, x2;
  const mlpgr::SolveReport r1 = solve_kept(s, h1, true, x1);
  const mlpgr::SolveReport r2 = solve_kept(s, h2, true, x2);
  ASSERT_TRUE(r1.ok && r2.ok);
  EXPECT_FALSE(r1.hierarchy_built || r2.hierarchy_built);
  EXPECT_EQ(r1.iterations, r2.iterations);
  ASSERT_EQ(x1.size(), x2.size());
  EXPECT_EQ(std::memcmp(x1.data(), x2.data(), sizeof(double) * static_cast<std::size_t>(x1.size())), 0);
}

// method.preconditioner_reuse: a hierarchy built from one matrix preconditions the solve of a
// nearby one to the same tolerance and the same solution, in about as many iterations.
TEST(LinearSolver, AKeptHierarchySolvesANearbySystem) {
  const System first = bordered_neumann(60), second = varied(60, 0.1);
  mlpgr::AmgHierarchy h;
  EXPECT_TRUE(h.empty());
  Eigen::VectorXd x;
  const mlpgr::SolveReport built = solve_kept(first, h, true, x);  // empty: built
  ASSERT_TRUE(built.ok) << built.message;
  EXPECT_TRUE(built.hierarchy_built);
  EXPECT_FALSE(built.hierarchy_rebuilt);
  EXPECT_FALSE(h.empty());

  const mlpgr::SolveReport kept = solve_kept(second, h, true, x);
  ASSERT_TRUE(kept.ok) << kept.message;
  EXPECT_FALSE(kept.hierarchy_built);
  EXPECT_LE(kept.residual, 1e-9);
  EXPECT_LT((x - second.exact).lpNorm<Eigen::Infinity>(), 1e-6 * second.exact.lpNorm<Eigen::Infinity>());
  mlpgr::AmgHierarchy fresh;
  const mlpgr::SolveReport own = solve_kept(second, fresh, false, x);
  ASSERT_TRUE(own.ok) << own.message;
  std::printf("GMRES + AMG iterations on a +-10 %% varied 60^2 system: %d with its own hierarchy, %d with the "
              "unvaried system's\n",
              own.iterations, kept.iterations);
  EXPECT_LE(kept.iterations, 2 * own.iterations + 10);
}

// A kept hierarchy that does not converge within its budget is built again from the matrix at hand,
// and GMRES goes on from where it stopped: the solve still converges, and the report says so.
TEST(LinearSolver, AKeptHierarchyOverItsBudgetIsBuiltAgain) {
  const System first = bordered_neumann(60), far = varied(60, 0.9);
  mlpgr::AmgHierarchy h;
  Eigen::VectorXd x;
  ASSERT_TRUE(solve_kept(first, h, false, x).ok);
  const mlpgr::SolveReport r = solve_kept(far, h, true, x, 2);
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_TRUE(r.hierarchy_built);
  EXPECT_TRUE(r.hierarchy_rebuilt);
  EXPECT_GT(r.iterations, 2);
  EXPECT_LE(r.residual, 1e-9);
  EXPECT_LT((x - far.exact).lpNorm<Eigen::Infinity>(), 1e-6 * far.exact.lpNorm<Eigen::Infinity>());
}

// What a resumed run relies on (State::preconditioner): a hierarchy built again from the stored
// equilibrated matrix is the same, so the solves it preconditions give the same bytes.
TEST(LinearSolver, AHierarchyBuiltAgainFromItsMatrixGivesTheSameBytes) {
  const System first = bordered_neumann(60), second = varied(60, 0.1);
  mlpgr::AmgHierarchy kept;
  Eigen::VectorXd x;
  mlpgr::SolverOptions o;
  o.tolerance = 1e-10;
  o.hierarchy = &kept;
  mlpgr::SparseMatrix equilibrated = first.a;  // solve_linear leaves it equilibrated
  Eigen::VectorXd b = first.b;
  x = Eigen::VectorXd::Zero(b.size());
  ASSERT_TRUE(mlpgr::solve_linear(equilibrated, b, x, o).ok);
  mlpgr::AmgHierarchy again;
  ASSERT_TRUE(again.build(equilibrated));
  expect_same_solves(second, kept, again);
}

// AmgHierarchy::remap (what the stepper does after a remeshing): a hierarchy built on a 60 x 60
// grid, carried over to a 64 x 64 grid by giving each new unknown the prolongation row of the old
// unknown whose cell holds its centre, preconditions the new system to the same tolerance and
// solution within the budget the stepper gives a kept hierarchy (twice its own hierarchy's
// iterations plus 10; beyond it a new one is built). Measured: 29 against 13 iterations; the
// aggregates hold 14 % more unknowns than they were built for, which a remeshing that keeps the
// spacing does not do (docs/method.md §3 has the bubble's counts).
TEST(LinearSolver, ARemappedHierarchySolvesASystemOnOtherUnknowns) {
  const int n0 = 60, n1 = 64;
  const System first = bordered_neumann(n0), other = bordered_neumann(n1);
  mlpgr::AmgHierarchy h;
  Eigen::VectorXd x;
  ASSERT_TRUE(solve_kept(first, h, false, x).ok);
  std::vector<std::int64_t> origin(static_cast<std::size_t>(n1) * n1 + 1);
  for (int j = 0; j < n1; ++j) {
    for (int i = 0; i < n1; ++i) {
      const auto old_cell = [&](int k) { return std::min(n0 - 1, static_cast<int>((k + 0.5) / n1 * n0)); };
      origin[static_cast<std::size_t>(j) * n1 + i] =
          static_cast<std::int64_t>(old_cell(j)) * n0 + old_cell(i);
    }
  }
  origin.back() = static_cast<std::int64_t>(n0) * n0;  // the mean's row (on the border: no prolongation)
  mlpgr::SolverOptions o;
  o.tolerance = 1e-10;
  o.hierarchy = &h;
  o.reuse_hierarchy = true;
  o.remap = &origin;
  mlpgr::SparseMatrix a = other.a;
  Eigen::VectorXd b = other.b;
  x = Eigen::VectorXd::Zero(b.size());
  const mlpgr::SolveReport remapped = mlpgr::solve_linear(a, b, x, o);
  ASSERT_TRUE(remapped.ok) << remapped.message;
  EXPECT_FALSE(remapped.hierarchy_built);
  EXPECT_LE(remapped.residual, 1e-9);
  EXPECT_LT((x - other.exact).lpNorm<Eigen::Infinity>(), 1e-6 * other.exact.lpNorm<Eigen::Infinity>());
  mlpgr::AmgHierarchy fresh;
  const mlpgr::SolveReport own = solve_kept(other, fresh, false, x);
  ASSERT_TRUE(own.ok) << own.message;
  std::printf(
      "GMRES + AMG iterations on the 64^2 system: %d with its own hierarchy, %d with the 60^2 one's "
      "remapped\n",
      own.iterations, remapped.iterations);
  EXPECT_LE(remapped.iterations, 2 * own.iterations + 10);
}

// A remap onto the unknowns the hierarchy was built for, with its own matrix, changes nothing: the
// solves it preconditions give the same bytes (the finest level is rebuilt as the build made it).
TEST(LinearSolver, AHierarchyRemappedOntoItsOwnUnknownsGivesTheSameBytes) {
  const System first = bordered_neumann(60), second = varied(60, 0.1);
  mlpgr::AmgHierarchy kept, remapped;
  mlpgr::SparseMatrix equilibrated = first.a;
  Eigen::VectorXd b = first.b, x = Eigen::VectorXd::Zero(b.size());
  mlpgr::SolverOptions o;
  o.hierarchy = &kept;
  ASSERT_TRUE(mlpgr::solve_linear(equilibrated, b, x, o).ok);
  ASSERT_TRUE(remapped.build(equilibrated));
  std::vector<std::int64_t> identity(static_cast<std::size_t>(equilibrated.rows()));
  for (std::size_t i = 0; i < identity.size(); ++i) identity[i] = static_cast<std::int64_t>(i);
  remapped.remap(equilibrated, identity);
  expect_same_solves(second, kept, remapped);
}

}  // namespace
