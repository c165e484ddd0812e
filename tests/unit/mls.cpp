// MLS approximation (method-notes §3.3): polynomial reproduction of the centred quadratic basis with its
// diffuse derivatives, translation invariance, partition of unity, and the linear / Shepard / none fallbacks.
#include "mlpgr/mls.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <vector>

#include "../common/quadratics.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/pressure_equation.hpp"

namespace mlpgr {
namespace {

using testing::kQuadratics;
using testing::Quadratic;

/// n x n square lattice of spacing dx from origin, each node moved by a uniform random +-15 % of dx per axis.
std::vector<Vec2> jittered_lattice(int n, double dx, const Vec2& origin, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.15 * dx, 0.15 * dx);
  std::vector<Vec2> nodes;
  nodes.reserve(static_cast<std::size_t>(n) * n);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const double jx = jitter(rng);
      const double jy = jitter(rng);
      nodes.push_back(origin + Vec2(i * dx + jx, j * dx + jy));
    }
  }
  return nodes;
}

/// Candidate list for x: every node within 1.5 h (so some candidates lie outside the support and must get 0).
void candidates(const std::vector<Vec2>& nodes, const Vec2& x, double h, std::vector<int>& index,
                std::vector<Vec2>& offsets) {
  index.clear();
  offsets.clear();
  for (std::size_t j = 0; j < nodes.size(); ++j) {
    const Vec2 d = nodes[j] - x;
    if (d.norm() < 1.5 * h) {
      index.push_back(static_cast<int>(j));
      offsets.push_back(d);
    }
  }
}

/// Max-norm errors over a set of evaluation points, each divided by the max norm of the exact quantity.
struct Errors {
  double value = 0, value_scale = 0, grad = 0, grad_scale = 0, lap = 0, lap_scale = 0;
  double lap_vs_terms = 0;  ///< max of |lap error| / sum_j |lap Phi_j f_j|, the size of what is summed
  double max_condition = 0;
  void add(double fv, double ev, const Vec2& fg, const Vec2& eg, double fl, double el, double lap_terms) {
    lap_vs_terms = std::max(lap_vs_terms, std::abs(fl - el) / lap_terms);
    value = std::max(value, std::abs(fv - ev));
    value_scale = std::max(value_scale, std::abs(ev));
    grad = std::max(grad, (fg - eg).norm());
    grad_scale = std::max(grad_scale, eg.norm());
    lap = std::max(lap, std::abs(fl - el));
    lap_scale = std::max(lap_scale, std::abs(el));
  }
  [[nodiscard]] double rel_value() const { return value / value_scale; }
  [[nodiscard]] double rel_grad() const { return grad / grad_scale; }
  [[nodiscard]] double rel_lap() const { return lap / lap_scale; }
};

/// Evaluation points: n_random uniform points in [lo, hi]^2 plus every node inside that square.
std::vector<Vec2> evaluation_points(const std::vector<Vec2>& nodes, const Vec2& lo, const Vec2& hi,
                                    int n_random, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(lo.x(), hi.x()), uy(lo.y(), hi.y());
  std::vector<Vec2> pts;
  for (int k = 0; k < n_random; ++k) pts.emplace_back(ux(rng), uy(rng));
  for (const Vec2& p : nodes) {
    if (p.x() >= lo.x() && p.x() <= hi.x() && p.y() >= lo.y() && p.y() <= hi.y()) pts.push_back(p);
  }
  return pts;
}

/// Reproduction errors of the quadratic q (in coordinates relative to shift) at pts.
Errors reproduction_errors(const std::vector<Vec2>& nodes, const std::vector<Vec2>& pts, double h,
                           const Quadratic& q, const Vec2& shift, MlsBasis expected_basis,
                           const MlsOptions& options = {}) {
  Errors e;
  std::vector<int> index;
  std::vector<Vec2> offsets;
  std::vector<double> phi, dx, dy, lap;
  for (const Vec2& x : pts) {
    candidates(nodes, x, h, index, offsets);
    const std::size_t n = offsets.size();
    phi.assign(n, -1.0);
    dx.assign(n, -1.0);
    dy.assign(n, -1.0);
    lap.assign(n, -1.0);
    const MlsReport r = mls_shape(offsets, h, options, phi, dx, dy, lap);
    EXPECT_EQ(r.basis, expected_basis) << "at (" << x.x() << ", " << x.y() << "): " << r.reason;
    e.max_condition = std::max(e.max_condition, r.condition);
    double fv = 0, fl = 0, lap_terms = 0;
    Vec2 fg = Vec2::Zero();
    for (std::size_t j = 0; j < n; ++j) {
      if (offsets[j].norm() >= h) {
        EXPECT_EQ(phi[j], 0.0);
        EXPECT_EQ(dx[j], 0.0);
        EXPECT_EQ(lap[j], 0.0);
      }
      const double f = q.value(nodes[index[j]] - shift);
      fv += phi[j] * f;
      fg += Vec2(dx[j], dy[j]) * f;
      fl += lap[j] * f;
      lap_terms += std::abs(lap[j] * f);
    }
    e.add(fv, q.value(x - shift), fg, q.gradient(x - shift), fl, q.laplacian(), lap_terms);
  }
  return e;
}

constexpr double kDx = 0.05;
constexpr double kSupport = 2.5 * kDx;  // r_s = 2.5 dx, method-notes §3.3
constexpr int kLattice = 20;

// 1e-10 relative: acceptance of "MLS reproduction", ../shared/spec/validation.md (engine table).
TEST(MlsReproduction, QuadraticBasisReproducesQuadraticsWithGradientAndLaplacianOnJitteredLattice) {
  const auto nodes = jittered_lattice(kLattice, kDx, Vec2::Zero(), 11);
  // Interior square: every point there has its full support disc covered by the lattice.
  const auto pts =
      evaluation_points(nodes, Vec2::Constant(3 * kDx), Vec2::Constant((kLattice - 4) * kDx), 300, 5);
  for (const Quadratic& q : kQuadratics) {
    const Errors e = reproduction_errors(nodes, pts, kSupport, q, Vec2::Zero(), MlsBasis::quadratic);
    std::printf(
        "origin lattice: rel. errors value %.2e gradient %.2e Laplacian %.2e (%zu points, max cond %.1f)\n",
        e.rel_value(), e.rel_grad(), e.rel_lap(), pts.size(), e.max_condition);
    EXPECT_LT(e.rel_value(), 1e-10);
    EXPECT_LT(e.rel_grad(), 1e-10);
    EXPECT_LT(e.rel_lap(), 1e-10);
  }
}

// Reproduction holds for any unisolvent stencil, so also near the lattice edge where the support is one-sided
// (a wall or free surface); points whose stencil is too thin must fall back instead of being wrong.
TEST(MlsReproduction, QuadraticReproductionHoldsOnTruncatedSupportNearTheEdge) {
  const auto nodes = jittered_lattice(kLattice, kDx, Vec2::Zero(), 12);
  std::vector<Vec2> pts;
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> along(2 * kDx, (kLattice - 3) * kDx), across(0.0, kDx);
  for (int k = 0; k < 200; ++k) pts.emplace_back(along(rng), across(rng));  // strip along the bottom edge
  const Errors e =
      reproduction_errors(nodes, pts, kSupport, kQuadratics[0], Vec2::Zero(), MlsBasis::quadratic);
  std::printf("edge strip: rel. errors value %.2e gradient %.2e Laplacian %.2e\n", e.rel_value(),
              e.rel_grad(), e.rel_lap());
  EXPECT_LT(e.rel_value(), 1e-10);  // 1e-10: validation.md engine table, as above
  EXPECT_LT(e.rel_grad(), 1e-10);
  EXPECT_LT(e.rel_lap(), 1e-10);
}

// The defect of method-notes §3.3 (absolute-coordinate basis, ~1e-4 error at (500, 500)) must be absent: the
// same lattice moved to x, y ~ 500 gives the same shape functions up to the rounding of the offsets, and
// reproduces quadratics centred there to the same 1e-10.
TEST(MlsReproduction, TranslationInvariantFarFromOrigin) {
  const Vec2 far(500.0, 500.0);
  const auto near_nodes = jittered_lattice(kLattice, kDx, Vec2::Zero(), 13);
  std::vector<Vec2> far_nodes;
  for (const Vec2& p : near_nodes) far_nodes.push_back(p + far);
  const auto near_pts =
      evaluation_points(near_nodes, Vec2::Constant(3 * kDx), Vec2::Constant((kLattice - 4) * kDx), 200, 6);
  std::vector<Vec2> far_pts;
  for (const Vec2& p : near_pts) far_pts.push_back(p + far);

  for (const Quadratic& q : kQuadratics) {
    // q in coordinates relative to (500, 500): O(1) values, the test of the basis alone.
    const Errors e = reproduction_errors(far_nodes, far_pts, kSupport, q, far, MlsBasis::quadratic);
    std::printf(
        "lattice at (500,500), centred polynomial: rel. errors value %.2e gradient %.2e Laplacian %.2e\n",
        e.rel_value(), e.rel_grad(), e.rel_lap());
    EXPECT_LT(e.rel_value(), 1e-10);  // 1e-10: validation.md engine table
    EXPECT_LT(e.rel_grad(), 1e-10);
    EXPECT_LT(e.rel_lap(), 1e-10);
    // q in absolute coordinates: values ~1e5 there. Value and gradient keep 1e-10; the Laplacian, an O(1)
    // difference of nodal data of size 1e5 with coefficients ~1/h^2, carries the rounding eps sum_j |lap
    // Phi_j f_j| whatever the basis, so its 1e-10 is taken relative to that sum rather than to its own O(1)
    // size.
    const Errors a = reproduction_errors(far_nodes, far_pts, kSupport, q, Vec2::Zero(), MlsBasis::quadratic);
    std::printf(
        "lattice at (500,500), absolute polynomial: rel. errors value %.2e gradient %.2e Laplacian %.2e"
        " (%.2e of sum |lap Phi_j f_j|)\n",
        a.rel_value(), a.rel_grad(), a.rel_lap(), a.lap_vs_terms);
    EXPECT_LT(a.rel_value(), 1e-10);
    EXPECT_LT(a.rel_grad(), 1e-10);
    EXPECT_LT(a.lap_vs_terms, 1e-10);
  }

  std::vector<int> index;
  std::vector<Vec2> off_near, off_far;
  double max_diff = 0;
  for (std::size_t k = 0; k < near_pts.size(); ++k) {
    candidates(near_nodes, near_pts[k], kSupport, index, off_near);
    candidates(far_nodes, far_pts[k], kSupport, index, off_far);
    ASSERT_EQ(off_near.size(), off_far.size());
    std::vector<double> pn(off_near.size()), pf(off_far.size()), dn(off_near.size()), df(off_far.size());
    mls_shape(off_near, kSupport, {}, pn, dn);
    mls_shape(off_far, kSupport, {}, pf, df);
    for (std::size_t j = 0; j < pn.size(); ++j) {
      max_diff = std::max({max_diff, std::abs(pn[j] - pf[j]), std::abs(dn[j] - df[j]) * kSupport});
    }
  }
  std::printf("shape functions near vs far: max |dPhi| %.2e\n", max_diff);
  // Offsets at 500 carry 500 eps ~ 1e-13 absolute, i.e. 1e-12 of h; amplified by the (small) condition: 1e-9.
  EXPECT_LT(max_diff, 1e-9);
}

// Constant reproduction: sum Phi = 1 and the derivatives of the constant vanish, in every basis used.
TEST(MlsPartitionOfUnity, HoldsInsideAndNearTheCorner) {
  const auto nodes = jittered_lattice(kLattice, kDx, Vec2::Zero(), 14);
  const auto pts = evaluation_points(nodes, Vec2::Zero(), Vec2::Constant((kLattice - 1) * kDx), 400, 7);
  std::vector<int> index;
  std::vector<Vec2> offsets;
  double worst = 0;
  int fallbacks = 0;
  for (const Vec2& x : pts) {
    candidates(nodes, x, kSupport, index, offsets);
    std::vector<double> phi(offsets.size()), dx(offsets.size()), dy(offsets.size()), lap(offsets.size());
    const MlsReport r = mls_shape(offsets, kSupport, {}, phi, dx, dy, lap);
    ASSERT_NE(r.basis, MlsBasis::none);
    if (r.basis != MlsBasis::quadratic) ++fallbacks;
    double s = 0, sx = 0, sy = 0, sl = 0;
    for (std::size_t j = 0; j < phi.size(); ++j) {
      s += phi[j];
      sx += dx[j];
      sy += dy[j];
      sl += lap[j];
    }
    worst = std::max({worst, std::abs(s - 1.0), std::abs(sx) * kSupport, std::abs(sy) * kSupport,
                      std::abs(sl) * kSupport * kSupport});
  }
  std::printf("partition of unity: max deviation %.2e over %zu points (%d fell back from quadratic)\n", worst,
              pts.size(), fallbacks);
  EXPECT_LT(worst, 1e-12);  // rounding of an O(1) sum of ~20 O(1) terms
}

/// Offsets of a jittered ring of k points at radius ~0.5 h, scattered in angle (generic positions).
std::vector<Vec2> scattered(int k, double h, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Vec2> d;
  for (int i = 0; i < k; ++i) {
    const double a = 2.0 * M_PI * (i + 0.8 * u(rng)) / k;
    const double r = h * (0.3 + 0.5 * u(rng));
    d.emplace_back(r * std::cos(a), r * std::sin(a));
  }
  return d;
}

double apply(const std::vector<double>& c, const std::vector<Vec2>& offsets, const Vec2& x,
             double (*f)(const Vec2&)) {
  double s = 0;
  for (std::size_t j = 0; j < c.size(); ++j) s += c[j] * f(x + offsets[j]);
  return s;
}

double linear_f(const Vec2& p) { return 0.7 - 1.9 * p.x() + 0.45 * p.y(); }
double quadratic_f(const Vec2& p) { return kQuadratics[0].value(p); }

// 1e-12: linear reproduction is exact up to the rounding of O(1) sums over a few well-conditioned terms.
TEST(MlsLinearBasis, ReproducesLinearsButNotQuadratics) {
  const double h = 0.3;
  const Vec2 x(0.2, -0.4);
  const auto offsets = scattered(12, h, 3);
  std::vector<double> phi(12), dx(12), dy(12), lap(12);
  MlsOptions opt;
  opt.highest = MlsBasis::linear;
  const MlsReport r = mls_shape(offsets, h, opt, phi, dx, dy, lap);
  EXPECT_EQ(r.basis, MlsBasis::linear);
  EXPECT_TRUE(r.reason.empty());
  EXPECT_NEAR(apply(phi, offsets, x, linear_f), linear_f(x), 1e-12);
  EXPECT_NEAR(apply(dx, offsets, x, linear_f), -1.9, 1e-12);
  EXPECT_NEAR(apply(dy, offsets, x, linear_f), 0.45, 1e-12);
  for (double l : lap) EXPECT_EQ(l, 0.0);
  // The same stencil does not reproduce a quadratic with the linear basis: the check above can fail.
  EXPECT_GT(std::abs(apply(phi, offsets, x, quadratic_f) - quadratic_f(x)), 1e-4);
}

TEST(MlsFallback, FiveNeighboursFallBackToLinearAndSayWhy) {
  const double h = 0.3;
  const Vec2 x(1.0, 2.0);
  const auto offsets = scattered(5, h, 4);
  std::vector<double> phi(5), dx(5), dy(5), lap(5);
  const MlsReport r = mls_shape(offsets, h, {}, phi, dx, dy, lap);
  EXPECT_EQ(r.basis, MlsBasis::linear);
  EXPECT_EQ(r.reason, "quadratic: fewer nodes than min_quadratic");
  EXPECT_GT(r.condition, 1.0);
  EXPECT_NEAR(apply(phi, offsets, x, linear_f), linear_f(x), 1e-12);  // 1e-12: as above
  EXPECT_NEAR(apply(dx, offsets, x, linear_f), -1.9, 1e-12);
  EXPECT_NEAR(apply(dy, offsets, x, linear_f), 0.45, 1e-12);
}

// Nodes on a circle about x: xi^2 + eta^2 is constant, so the quadratic moment matrix is singular, the linear
// one is not.
TEST(MlsFallback, NodesOnACircleMakeTheQuadraticMatrixSingular) {
  const double h = 0.3;
  std::vector<Vec2> offsets;
  for (int k = 0; k < 10; ++k)
    offsets.emplace_back(0.5 * h * std::cos(0.6 * k + 0.1), 0.5 * h * std::sin(0.6 * k + 0.1));
  std::vector<double> phi(10), dx(10);
  const MlsReport r = mls_shape(offsets, h, {}, phi, dx);
  EXPECT_EQ(r.basis, MlsBasis::linear);
  EXPECT_EQ(r.reason, "quadratic: moment matrix ill-conditioned");
  const Vec2 x(0.0, 0.0);
  EXPECT_NEAR(apply(phi, offsets, x, linear_f), linear_f(x), 1e-12);  // 1e-12: as above
  EXPECT_NEAR(apply(dx, offsets, x, linear_f), -1.9, 1e-12);
}

// Collinear nodes: both moment matrices are singular, so Shepard is used and both rejections are named.
TEST(MlsFallback, CollinearNodesFallBackToShepard) {
  const double h = 0.3;
  std::vector<Vec2> offsets;
  for (int k = 0; k < 9; ++k)
    offsets.emplace_back(-0.1 + 0.025 * k, 0.05 + 0.0125 * k);  // y = 0.05 + (x+0.1)/2
  std::vector<double> phi(9), dx(9), dy(9), lap(9);
  const MlsReport r = mls_shape(offsets, h, {}, phi, dx, dy, lap);
  EXPECT_EQ(r.basis, MlsBasis::shepard);
  EXPECT_EQ(r.reason, "quadratic: moment matrix ill-conditioned; linear: moment matrix ill-conditioned");
  double s = 0;
  for (std::size_t j = 0; j < 9; ++j) {
    s += phi[j];
    EXPECT_GT(phi[j], 0.0);
    EXPECT_EQ(dx[j], 0.0);
    EXPECT_EQ(dy[j], 0.0);
    EXPECT_EQ(lap[j], 0.0);
  }
  EXPECT_NEAR(s, 1.0, 1e-14);
}

// The condition limit is an option: a limit below the condition of a good quadratic stencil forces the
// fallback.
TEST(MlsFallback, MaxConditionOptionIsHonoured) {
  const double h = 0.3;
  const auto offsets = scattered(16, h, 9);
  std::vector<double> phi(16);
  const MlsReport good = mls_shape(offsets, h, {}, phi);
  ASSERT_EQ(good.basis, MlsBasis::quadratic);
  MlsOptions strict;
  strict.max_condition = 0.5 * good.condition;
  const MlsReport r = mls_shape(offsets, h, strict, phi);
  EXPECT_NE(r.basis, MlsBasis::quadratic);
  EXPECT_EQ(r.reason.substr(0, 40), "quadratic: moment matrix ill-conditioned");
  EXPECT_LE(r.condition, strict.max_condition);
}

TEST(MlsFallback, ShepardWithOneAndTwoNeighbours) {
  const double h = 1.0;
  {
    const std::vector<Vec2> offsets{{0.3, 0.4}, {2.0, 0.0}};  // the second is outside the support
    std::vector<double> phi(2), dx(2);
    const MlsReport r = mls_shape(offsets, h, {}, phi, dx);
    EXPECT_EQ(r.basis, MlsBasis::shepard);
    EXPECT_EQ(r.reason, "quadratic: fewer nodes than min_quadratic; linear: fewer nodes than min_linear");
    EXPECT_DOUBLE_EQ(phi[0], 1.0);
    EXPECT_EQ(phi[1], 0.0);
    EXPECT_EQ(dx[0], 0.0);
  }
  {
    const std::vector<Vec2> offsets{{0.5, 0.0}, {0.0, -0.25}};
    std::vector<double> phi(2);
    const MlsReport r = mls_shape(offsets, h, {}, phi);
    EXPECT_EQ(r.basis, MlsBasis::shepard);
    // w(q) = 1 - 6q^2 + 8q^3 - 3q^4, method-notes §3.3: w(0.5) = 0.3125, w(0.25) = 0.72656250.
    const double w0 = 1 - 6 * 0.25 + 8 * 0.125 - 3 * 0.0625,
                 w1 = 1 - 6 * 0.0625 + 8 * 0.015625 - 3 * 0.00390625;
    EXPECT_DOUBLE_EQ(phi[0], w0 / (w0 + w1));
    EXPECT_DOUBLE_EQ(phi[1], w1 / (w0 + w1));
  }
}

TEST(MlsFallback, NoNodeInsideTheSupportGivesNone) {
  const std::vector<Vec2> outside{{1.0, 0.0}, {0.0, -1.5}, {3.0, 3.0}};
  std::vector<double> phi(3, 7.0), dx(3, 7.0), dy(3, 7.0), lap(3, 7.0);
  const MlsReport r = mls_shape(outside, 1.0, {}, phi, dx, dy, lap);
  EXPECT_EQ(r.basis, MlsBasis::none);
  EXPECT_FALSE(r.reason.empty());
  for (int j = 0; j < 3; ++j) {
    EXPECT_EQ(phi[j], 0.0);
    EXPECT_EQ(dx[j], 0.0);
    EXPECT_EQ(dy[j], 0.0);
    EXPECT_EQ(lap[j], 0.0);
  }
  const MlsReport e = mls_shape({}, 1.0, {}, {});
  EXPECT_EQ(e.basis, MlsBasis::none);
  EXPECT_EQ(to_string(e.basis), "none");
}

TEST(MlsWeight, QuarticSplineValues) {
  // w(q) = 1 - 6q^2 + 8q^3 - 3q^4 (method-notes §3.3): w(0) = 1, w(1) = 0, w'(1) = 0, positive inside.
  EXPECT_EQ(quartic_weight(0.0), 1.0);
  EXPECT_EQ(quartic_weight(1.0), 0.0);
  EXPECT_EQ(quartic_weight(1.5), 0.0);
  for (double q : {0.1, 0.37, 0.5, 0.8, 0.99, 1.0 - 1e-9}) {
    EXPECT_NEAR(quartic_weight(q), 1 - 6 * q * q + 8 * q * q * q - 3 * q * q * q * q, 1e-15);
    EXPECT_GT(quartic_weight(q), 0.0);
  }
}

// mls_quadratic_lanes must give mls_shape's shape functions bit for bit wherever it accepts the
// quadratic basis, and must decline (ok = false) wherever mls_shape does not use it. Random centres
// over a jittered lattice and beyond its edges (few nodes, so fallbacks), each with kMlsLanes - 1
// points on a circle of 0.5 dx and the centre as the lanes, candidates reaching past the support; the first
// trial keeps only 5 candidates (too few for the quadratic basis in every lane).
TEST(MlsLanes, SameBitsAsMlsShapeAndDeclinesWhereItFallsBack) {
  constexpr int L = detail::kMlsLanes;
  const double dx = 0.1, h = 2.5 * dx;
  const auto nodes = jittered_lattice(12, dx, Vec2(0.0, 0.0), 7);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> where(-0.1, 1.2);
  int compared = 0, declined = 0, quadratic_seen = 0;
  for (int trial = 0; trial < 400; ++trial) {
    // Candidates: every node within 1.5 h of a centre; lane points within 0.5 dx of it.
    const Vec2 centre(where(rng), where(rng));
    std::vector<int> index;
    std::vector<Vec2> unused;
    candidates(nodes, centre, h, index, unused);
    std::vector<Vec2> point(L);
    for (int l = 0; l < L; ++l) {
      const double theta = 2.0 * 3.141592653589793 * l / (L - 1);
      point[l] = l + 1 == L ? centre : centre + 0.5 * dx * Vec2(std::cos(theta), std::sin(theta));
    }
    if (trial == 0) index.resize(std::min<std::size_t>(index.size(), 5));
    const std::size_t n = index.size();
    std::vector<double> ox(n * L), oy(n * L), phi(n * L);
    for (std::size_t j = 0; j < n; ++j) {
      for (int l = 0; l < L; ++l) {
        const Vec2 d = nodes[index[j]] - point[l];
        ox[j * L + l] = d.x();
        oy[j * L + l] = d.y();
      }
    }
    bool ok[L];
    detail::mls_quadratic_lanes(ox.data(), oy.data(), n, h, MlsOptions{}, phi.data(), ok);
    for (int l = 0; l < L; ++l) {
      std::vector<Vec2> offsets(n);
      for (std::size_t j = 0; j < n; ++j) offsets[j] = nodes[index[j]] - point[l];
      std::vector<double> ref(n);
      const MlsReport r = mls_shape(offsets, h, {}, ref);
      if (r.basis == MlsBasis::quadratic) ++quadratic_seen;
      if (!ok[l]) {
        ++declined;
        // Declining is allowed only where mls_shape does not use the quadratic basis, or right at
        // its condition threshold.
        EXPECT_TRUE(r.basis != MlsBasis::quadratic || r.condition > 0.999 * MlsOptions{}.max_condition)
            << "trial " << trial << " lane " << l;
        continue;
      }
      ASSERT_EQ(r.basis, MlsBasis::quadratic) << "trial " << trial << " lane " << l;
      for (std::size_t j = 0; j < n; ++j) {
        ASSERT_EQ(phi[j * L + l], ref[j]) << "trial " << trial << " lane " << l << " node " << j;
      }
      ++compared;
    }
  }
  std::printf("lanes compared bit for bit: %d, declined: %d (quadratic in mls_shape: %d of %d)\n", compared,
              declined, quadratic_seen, 400 * L);
  EXPECT_GT(compared, 400 * L * 5 / 6);  // most lanes are inside the lattice
  EXPECT_GT(declined, 0);  // the edge points and the 5-node trial exercise the fallback
}

// mlpgr_row, which runs its fits as lanes, must give bit for bit the row built from one mls_shape
// per point (the code before the lanes): N_q = 8 fills one group of lanes and the centre goes
// alone, 4 pads the group with the centre, 12 and 16 take two groups. Every row of a jittered
// lattice, periodic in x (minimum images); each row a second time with its centre from
// mls_centres, as the assembly does, in batches of 1 to kMlsLanes rows.
TEST(MlsLanes, MlpgrRowEqualsOneMlsShapePerPoint) {
  const double dx = 0.1;
  const auto x = jittered_lattice(12, dx, Vec2(0.0, 0.0), 3);
  const Domain domain{Vec2(-0.05, -0.05), Vec2(1.15, 1.15), true, false};
  int rows = 0, declined = 0;
  for (int nq : {4, 8, 12, 16}) {
    const MlpgrGeometry geo{2.5 * dx, 0.5 * dx, nq, {}, CentreTerm::mls};
    MlpgrScratch scratch;
    for (std::size_t r = 0; r < x.size(); ++r) {
      std::vector<std::int32_t> nodes{static_cast<std::int32_t>(r)};
      for (std::size_t j = 0; j < x.size(); ++j)
        if (j != r && domain.delta(x[r], x[j]).norm() < 3.0 * dx) nodes.push_back(static_cast<std::int32_t>(j));
      const std::size_t m = nodes.size();
      std::vector<double> lhs(m), centre(m);
      std::vector<Vec2> flux(m);
      mlpgr_row(x[r], x, domain, nodes, geo, scratch, lhs, centre, flux);
      // The same row with its centre fitted in lanes beside the centres of up to kMlsLanes - 1
      // other rows (the next ones, with node lists of their own).
      const int batch = 1 + static_cast<int>((r + nq) % detail::kMlsLanes);
      std::vector<std::vector<std::int32_t>> batch_nodes(batch);
      std::vector<std::vector<double>> batch_phi(batch);
      std::vector<Vec2> batch_x(batch);
      std::vector<const std::int32_t*> node_ptr(batch);
      std::vector<std::size_t> sizes(batch);
      std::vector<double*> phi_ptr(batch);
      std::vector<MlsBasis> batch_basis(batch);
      for (int b = 0; b < batch; ++b) {
        const std::size_t rb = (r + b) % x.size();
        batch_x[b] = x[rb];
        batch_nodes[b] = {static_cast<std::int32_t>(rb)};
        for (std::size_t j = 0; j < x.size(); ++j)
          if (j != rb && domain.delta(x[rb], x[j]).norm() < 3.0 * dx)
            batch_nodes[b].push_back(static_cast<std::int32_t>(j));
        if (b == 1 && r % 7 == 0)
          batch_nodes[b].resize(5);  // too few for the quadratic basis: a lane declines
        batch_phi[b].assign(batch_nodes[b].size(), -1.0);
        node_ptr[b] = batch_nodes[b].data();
        sizes[b] = batch_nodes[b].size();
        phi_ptr[b] = batch_phi[b].data();
      }
      mls_centres(batch, batch_x.data(), node_ptr.data(), sizes.data(), x, domain, geo.support, geo.mls,
                  scratch, phi_ptr.data(), batch_basis.data());
      for (int b = 0; b < batch; ++b) {
        std::vector<double> alone(sizes[b]);
        const MlsBasis basis_alone =
            mls_at(batch_x[b], x, domain, batch_nodes[b], geo.support, geo.mls, scratch, alone);
        ASSERT_EQ(batch_basis[b], basis_alone) << "row " << (r + b) % x.size();
        if (basis_alone != MlsBasis::quadratic) ++declined;
        for (std::size_t k = 0; k < sizes[b]; ++k)
          ASSERT_EQ(batch_phi[b][k], alone[k]) << "row " << (r + b) % x.size();
      }
      std::vector<double> lhs2(m), centre2(m);
      std::vector<Vec2> flux2(m);
      mlpgr_row(x[r], x, domain, nodes, geo, scratch, lhs2, centre2, flux2, batch_phi[0].data(),
                batch_basis[0]);
      for (std::size_t k = 0; k < m; ++k) {
        ASSERT_EQ(lhs2[k], lhs[k]) << "N_q " << nq << " row " << r << " node " << k;
        ASSERT_EQ(centre2[k], centre[k]) << "N_q " << nq << " row " << r << " node " << k;
        ASSERT_EQ(flux2[k].x(), flux[k].x()) << "N_q " << nq << " row " << r << " node " << k;
        ASSERT_EQ(flux2[k].y(), flux[k].y()) << "N_q " << nq << " row " << r << " node " << k;
      }
      std::vector<double> ref_lhs(m, 0.0), phi(m);
      std::vector<Vec2> ref_flux(m, Vec2::Zero()), offsets(m);
      const auto shape_at = [&](const Vec2& p) {
        for (std::size_t k = 0; k < m; ++k) offsets[k] = domain.delta(p, x[nodes[k]]);
        mls_shape(offsets, geo.support, geo.mls, phi);
      };
      const double inv_nq = 1.0 / nq;
      for (int q = 0; q < nq; ++q) {
        const double theta = 2.0 * std::numbers::pi * q / nq;
        const Vec2 n_q(std::cos(theta), std::sin(theta));
        shape_at(x[r] + geo.subdomain * n_q);
        for (std::size_t k = 0; k < m; ++k) {
          ref_lhs[k] += inv_nq * phi[k];
          ref_flux[k] += (inv_nq * phi[k]) * n_q;
        }
      }
      shape_at(x[r]);
      for (std::size_t k = 0; k < m; ++k) {
        ref_lhs[k] -= phi[k];
        ASSERT_EQ(lhs[k], ref_lhs[k]) << "N_q " << nq << " row " << r << " node " << k;
        ASSERT_EQ(centre[k], phi[k]) << "N_q " << nq << " row " << r << " node " << k;
        ASSERT_EQ(flux[k].x(), ref_flux[k].x()) << "N_q " << nq << " row " << r << " node " << k;
        ASSERT_EQ(flux[k].y(), ref_flux[k].y()) << "N_q " << nq << " row " << r << " node " << k;
      }
      ++rows;
    }
  }
  EXPECT_EQ(rows, 4 * 144);
  EXPECT_GT(declined, 0);  // mls_centres' fallback to mls_at ran
}

TEST(MlsInput, BadArgumentsThrowInputError) {
  const std::vector<Vec2> offsets{{0.1, 0.0}, {0.0, 0.1}};
  std::vector<double> phi(2), short_span(1);
  EXPECT_THROW(mls_shape(offsets, 0.0, {}, phi), InputError);
  EXPECT_THROW(mls_shape(offsets, std::nan(""), {}, phi), InputError);
  EXPECT_THROW(mls_shape(offsets, 1.0, {}, short_span), InputError);
  EXPECT_THROW(mls_shape(offsets, 1.0, {}, phi, short_span), InputError);
  MlsOptions none;
  none.highest = MlsBasis::none;
  EXPECT_THROW(mls_shape(offsets, 1.0, none, phi), InputError);
}

}  // namespace
}  // namespace mlpgr
