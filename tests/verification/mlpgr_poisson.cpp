// Verification of the MLPG_R pressure equation (method-notes §3, MLPG_R-1) on a manufactured
// solution, ../shared/spec/validation.md "MLPG_R Poisson": p = sin(x+0.3)cos(0.8y) + 0.3x^2y on
// [0,1]^2, interior particles jittered by +-15 % of dx, max-norm order >= 1.7 over dx = 1/16, 1/32, 1/64.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "mlpgr/linear_solver.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/pressure_equation.hpp"
#include "mlpgr/wls.hpp"

namespace {

using mlpgr::Vec2;

double exact(const Vec2& x) { return std::sin(x.x() + 0.3) * std::cos(0.8 * x.y()) + 0.3 * x.x() * x.x() * x.y(); }
double laplacian(const Vec2& x) { return -1.64 * std::sin(x.x() + 0.3) * std::cos(0.8 * x.y()) + 0.6 * x.y(); }
Vec2 gradient(const Vec2& x) {
  return {std::cos(x.x() + 0.3) * std::cos(0.8 * x.y()) + 0.6 * x.x() * x.y(),
          -0.8 * std::sin(x.x() + 0.3) * std::sin(0.8 * x.y()) + 0.3 * x.x() * x.x()};
}

enum class Side { none, dirichlet, neumann };

struct Problem {
  std::vector<Vec2> x;
  std::vector<Side> side;
  std::vector<Vec2> normal;
};

/// Lattice on [0,1]^2 with boundary particles on the sides; `neumann_left_bottom` puts Neumann rows
/// on the left and bottom sides (corners stay Dirichlet where they touch a Dirichlet side).
Problem make_problem(int n, bool neumann_left_bottom, unsigned seed) {
  Problem p;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.15, 0.15);
  const double dx = 1.0 / n;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      const bool left = i == 0, right = i == n, bottom = j == 0, top = j == n;
      Vec2 x(i * dx, j * dx);
      Side s = Side::none;
      Vec2 nrm = Vec2::Zero();
      if (left || right || bottom || top) {
        s = Side::dirichlet;
        if (neumann_left_bottom && (left || bottom) && !right && !top) {
          s = Side::neumann;
          nrm = Vec2(left ? -1.0 : 0.0, bottom ? -1.0 : 0.0).normalized();
        }
      } else {
        x += dx * Vec2(jitter(rng), jitter(rng));
      }
      p.x.push_back(x);
      p.side.push_back(s);
      p.normal.push_back(nrm);
    }
  }
  return p;
}

/// Max-norm error of p^h at the particles.
double solve_error(int n, bool neumann, mlpgr::LinearSolverKind kind, mlpgr::CentreTerm centre_term,
                   int* iterations = nullptr) {
  const Problem prob = make_problem(n, neumann, 12345u + static_cast<unsigned>(n));
  const double dx = 1.0 / n;
  const mlpgr::Domain domain{Vec2(0, 0), Vec2(1, 1), false, false};
  const mlpgr::MlpgrGeometry geo{2.5 * dx, 0.5 * dx, 8, {}, centre_term};
  const auto nb = mlpgr::find_neighbours(prob.x, domain, geo.support + geo.subdomain);
  const auto np = static_cast<std::int64_t>(prob.x.size());

  std::vector<Eigen::Triplet<double, std::int64_t>> a_t, c_t;
  Eigen::VectorXd b(np);
  mlpgr::MlpgrScratch scratch;
  std::vector<std::int32_t> nodes;
  std::vector<double> lhs, centre;
  std::vector<Vec2> offsets, grad;
  for (std::int64_t i = 0; i < np; ++i) {
    nodes.assign(1, static_cast<std::int32_t>(i));
    for (auto j : nb.of(i)) nodes.push_back(j);
    lhs.resize(nodes.size());
    centre.resize(nodes.size());
    if (prob.side[i] == Side::none) {
      mlpgr::mlpgr_row(prob.x[i], prob.x, domain, nodes, geo, scratch, lhs, centre, {});
      for (std::size_t k = 0; k < nodes.size(); ++k) a_t.emplace_back(i, nodes[k], lhs[k]);
      b[i] = mlpgr::mlpgr_source_integral(prob.x[i], geo.subdomain, geo.quadrature_points, laplacian);
    } else {
      mlpgr::mls_at(prob.x[i], prob.x, domain, nodes, geo.support, geo.mls, scratch, centre);
      if (prob.side[i] == Side::dirichlet) {
        for (std::size_t k = 0; k < nodes.size(); ++k) a_t.emplace_back(i, nodes[k], centre[k]);
        b[i] = exact(prob.x[i]);
      } else {
        offsets.clear();
        std::vector<std::int32_t> used;
        for (auto j : nb.of(i)) {
          const Vec2 d = prob.x[j] - prob.x[i];
          if (d.norm() < geo.support) {
            offsets.push_back(d);
            used.push_back(j);
          }
        }
        grad.resize(offsets.size());
        EXPECT_TRUE(mlpgr::wls_quadratic(offsets, geo.support, grad, {}));
        double diag = 0;
        for (std::size_t k = 0; k < used.size(); ++k) {
          a_t.emplace_back(i, used[k], grad[k].dot(prob.normal[i]));
          diag -= grad[k].dot(prob.normal[i]);
        }
        a_t.emplace_back(i, i, diag);
        b[i] = gradient(prob.x[i]).dot(prob.normal[i]);
      }
    }
    for (std::size_t k = 0; k < nodes.size(); ++k) c_t.emplace_back(i, nodes[k], centre[k]);
  }
  mlpgr::SparseMatrix a(np, np), c(np, np);
  a.setFromTriplets(a_t.begin(), a_t.end());
  c.setFromTriplets(c_t.begin(), c_t.end());
  Eigen::VectorXd x = Eigen::VectorXd::Zero(np);
  mlpgr::SolverOptions so;
  so.kind = kind;
  so.tolerance = 1e-12;
  const auto rep = mlpgr::solve_linear(a, b, x, so);
  EXPECT_TRUE(rep.ok) << rep.message;
  if (iterations) *iterations = rep.iterations;
  const Eigen::VectorXd p = c * x;
  double err = 0;
  for (std::int64_t i = 0; i < np; ++i) err = std::max(err, std::abs(p[i] - exact(prob.x[i])));
  return err;
}

void convergence(bool neumann, mlpgr::CentreTerm centre, double min_order) {
  const int ns[] = {16, 32, 64};
  double e[3];
  int it[3];
  std::printf("MLPG_R Poisson, %s, centre term %s: dx, max-norm error, order, GMRES+AMG iterations\n",
              neumann ? "Neumann on left and bottom, Dirichlet elsewhere" : "Dirichlet boundary",
              centre == mlpgr::CentreTerm::mls ? "by MLS" : "nodal");
  for (int k = 0; k < 3; ++k) {
    e[k] = solve_error(ns[k], neumann, mlpgr::LinearSolverKind::gmres_amg, centre, &it[k]);
    if (k == 0) {
      std::printf("  1/%-3d %.3e   -     %d\n", ns[k], e[k], it[k]);
    } else {
      std::printf("  1/%-3d %.3e  %.2f  %d\n", ns[k], e[k], std::log2(e[k - 1] / e[k]), it[k]);
    }
  }
  const double order = std::log(e[0] / e[2]) / std::log(4.0);
  std::printf("  fitted order over 1/16..1/64: %.2f\n", order);
  EXPECT_GE(order, min_order);
}

}  // namespace

// 1.7: acceptance of "MLPG_R Poisson", ../shared/spec/validation.md.
TEST(MlpgrPoisson, DirichletManufacturedSolutionConvergesAtOrderAtLeast1p7) {
  convergence(false, mlpgr::CentreTerm::mls, 1.7);
  convergence(false, mlpgr::CentreTerm::nodal, 1.7);
}

// The issue asks only that the Neumann variant converges; 1.0 is our bar (the one-sided Neumann rows
// are first-order consistent at worst).
TEST(MlpgrPoisson, NeumannOnTwoSidesConverges) {
  convergence(true, mlpgr::CentreTerm::mls, 1.0);
  convergence(true, mlpgr::CentreTerm::nodal, 1.0);
}

// The direct and the iterative solver must agree on the same system.
TEST(MlpgrPoisson, UmfpackAndBicgstabAgree) {
  const double e1 = solve_error(32, false, mlpgr::LinearSolverKind::gmres_amg, mlpgr::CentreTerm::mls);
  const double e2 = solve_error(32, false, mlpgr::LinearSolverKind::umfpack, mlpgr::CentreTerm::mls);
  EXPECT_NEAR(e1, e2, 1e-3 * e1);
}
