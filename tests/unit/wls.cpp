// Weighted least-squares difference stencils (wls.hpp): the quadratic WLS gradient and Laplacian of
// method-notes §8 are exact for quadratics on full and one-sided stencils; the SFDI gradient of method-notes
// §3.4 is exact for linears and first order on jittered points; degenerate stencils are refused.
#include "mlpgr/wls.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "../common/quadratics.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"

namespace mlpgr {
namespace {

using testing::kQuadratics;
using testing::Quadratic;

std::vector<Vec2> lattice(int n, double dx, double jitter_fraction, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-jitter_fraction * dx, jitter_fraction * dx);
  std::vector<Vec2> nodes;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const double jx = jitter(rng);
      const double jy = jitter(rng);
      nodes.emplace_back(i * dx + jx, j * dx + jy);
    }
  }
  return nodes;
}

enum class Side { full, upper };

/// Neighbours j != i of node i within h, from the lattice indices (a node moves by at most 0.15 dx per axis,
/// so every neighbour within h <= 3 dx lies within 4 lattice steps); Side::upper keeps only offset.y > 0, the
/// one-sided stencil of a particle on a wall or an interface.
void stencil(const std::vector<Vec2>& nodes, int n, std::size_t i, double h, Side side,
             std::vector<std::size_t>& index, std::vector<Vec2>& offsets) {
  index.clear();
  offsets.clear();
  const int ii = static_cast<int>(i) % n, jj = static_cast<int>(i) / n;
  for (int b = std::max(0, jj - 4); b <= std::min(n - 1, jj + 4); ++b) {
    for (int a = std::max(0, ii - 4); a <= std::min(n - 1, ii + 4); ++a) {
      const std::size_t j = static_cast<std::size_t>(b) * n + a;
      if (j == i) continue;
      const Vec2 d = nodes[j] - nodes[i];
      if (d.norm() >= h) continue;
      if (side == Side::upper && !(d.y() > 0.0)) continue;
      index.push_back(j);
      offsets.push_back(d);
    }
  }
}

/// Nodes whose full support lies inside the lattice (margin of 3 dx).
std::vector<std::size_t> interior(int n, int margin) {
  std::vector<std::size_t> ids;
  for (int j = margin; j < n - margin; ++j) {
    for (int i = margin; i < n - margin; ++i) ids.push_back(static_cast<std::size_t>(j) * n + i);
  }
  return ids;
}

constexpr double kDx = 0.05;
constexpr double kSupport = 2.5 * kDx;  // r_s = 2.5 dx, method-notes §3.3
constexpr int kLattice = 16;

/// Max-norm errors of the quadratic WLS gradient and Laplacian of q over the interior nodes, relative to the
/// max norms of the exact values.
void wls_errors(Side side, const Quadratic& q, double& rel_grad, double& rel_lap) {
  const auto nodes = lattice(kLattice, kDx, 0.15, 21);
  std::vector<std::size_t> index;
  std::vector<Vec2> offsets, g;
  std::vector<double> l;
  double eg = 0, sg = 0, el = 0;
  for (std::size_t i : interior(kLattice, 3)) {
    stencil(nodes, kLattice, i, kSupport, side, index, offsets);
    g.assign(offsets.size(), Vec2::Zero());
    l.assign(offsets.size(), 0.0);
    ASSERT_TRUE(wls_quadratic(offsets, kSupport, g, l))
        << "node " << i << ", " << offsets.size() << " neighbours";
    Vec2 grad = Vec2::Zero();
    double lap = 0;
    const double fi = q.value(nodes[i]);
    for (std::size_t k = 0; k < offsets.size(); ++k) {
      const double df = q.value(nodes[index[k]]) - fi;
      grad += g[k] * df;
      lap += l[k] * df;
    }
    eg = std::max(eg, (grad - q.gradient(nodes[i])).norm());
    sg = std::max(sg, q.gradient(nodes[i]).norm());
    el = std::max(el, std::abs(lap - q.laplacian()));
  }
  rel_grad = eg / sg;
  rel_lap = el / std::abs(q.laplacian());
}

// 1e-10 relative: the quadratic-reproduction acceptance of the engine table, ../shared/spec/validation.md,
// which the WLS stencil (exact for quadratics by construction, method-notes §8) must meet as MLS does.
TEST(WlsQuadratic, GradientAndLaplacianExactForQuadraticsOnJitteredFullStencils) {
  for (const Quadratic& q : kQuadratics) {
    double rg = 0, rl = 0;
    wls_errors(Side::full, q, rg, rl);
    std::printf("WLS full stencil: rel. errors gradient %.2e Laplacian %.2e\n", rg, rl);
    EXPECT_LT(rg, 1e-10);
    EXPECT_LT(rl, 1e-10);
  }
}

TEST(WlsQuadratic, GradientAndLaplacianExactForQuadraticsOnOneSidedStencils) {
  for (const Quadratic& q : kQuadratics) {
    double rg = 0, rl = 0;
    wls_errors(Side::upper, q, rg, rl);
    std::printf("WLS one-sided stencil (offset.y > 0): rel. errors gradient %.2e Laplacian %.2e\n", rg, rl);
    EXPECT_LT(rg, 1e-10);  // 1e-10: as above
    EXPECT_LT(rl, 1e-10);
  }
}

/// The coefficients as wls_quadratic computed them before it summed only the product rows it needs:
/// c_j = w_j (A^{-1} q_j) through Eigen's whole 5 x 5 product. False where wls_quadratic declines.
bool wls_whole_product(const std::vector<Vec2>& offsets, double h, std::vector<Vec2>& grad,
                       std::vector<double>& lap) {
  using Mat5 = Eigen::Matrix<double, 5, 5>;
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  const double inv_h = 1.0 / h;
  const auto row = [inv_h](const Vec2& d) {
    const double xi = d.x() * inv_h, eta = d.y() * inv_h;
    Vec5 q;
    q << xi, eta, 0.5 * xi * xi, xi * eta, 0.5 * eta * eta;
    return q;
  };
  std::vector<double> weight(offsets.size());
  double lower[15] = {};
  int used = 0;
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    const double w = quartic_weight(offsets[j].norm() * inv_h);
    weight[j] = offsets[j].squaredNorm() == 0.0 ? 0.0 : w;
    if (weight[j] == 0.0) continue;
    const Vec5 q = row(offsets[j]);
    for (int r = 0, k = 0; r < 5; ++r) {
      for (int c = 0; c <= r; ++c) lower[k++] += w * q[r] * q[c];
    }
    ++used;
  }
  if (used < 5) return false;
  Mat5 a, inv;
  for (int r = 0, k = 0; r < 5; ++r) {
    for (int c = 0; c <= r; ++c, ++k) a(r, c) = a(c, r) = lower[k];
  }
  double condition = 0.0;
  if (!detail::invert_spd<5>(a, 1e12, inv, condition)) return false;
  grad.assign(offsets.size(), Vec2::Zero());
  lap.assign(offsets.size(), 0.0);
  for (std::size_t j = 0; j < offsets.size(); ++j) {
    if (weight[j] == 0.0) continue;
    const Vec5 c = weight[j] * (inv * row(offsets[j]));
    grad[j] = Vec2(c[0] * inv_h, c[1] * inv_h);
    lap[j] = (c[2] + c[4]) * inv_h * inv_h;
  }
  return true;
}

// wls_quadratic sums only the rows of w A^{-1} q that its outputs need, in the order of Eigen's
// whole product: bit for bit the same coefficients, whether it is asked for the gradient, the
// Laplacian or both. Full and one-sided jittered stencils, at two supports.
TEST(WlsQuadratic, RowsAskedForAreTheWholeProductsBits) {
  const auto nodes = lattice(kLattice, kDx, 0.15, 33);
  std::vector<std::size_t> index;
  std::vector<Vec2> offsets, g_ref, g_both, g_only;
  std::vector<double> l_ref, l_both, l_only;
  int compared = 0;
  for (const double h : {kSupport, 2.0 * kDx}) {
    for (const Side side : {Side::full, Side::upper}) {
      for (std::size_t i : interior(kLattice, 3)) {
        stencil(nodes, kLattice, i, h, side, index, offsets);
        const std::size_t n = offsets.size();
        g_both.assign(n, Vec2::Zero());
        l_both.assign(n, 0.0);
        g_only.assign(n, Vec2::Zero());
        l_only.assign(n, 0.0);
        const bool ref = wls_whole_product(offsets, h, g_ref, l_ref);
        ASSERT_EQ(wls_quadratic(offsets, h, g_both, l_both), ref) << "node " << i;
        ASSERT_EQ(wls_quadratic(offsets, h, g_only, {}), ref);
        ASSERT_EQ(wls_quadratic(offsets, h, {}, l_only), ref);
        if (!ref) continue;
        for (std::size_t k = 0; k < n; ++k) {
          for (const auto* g : {&g_both, &g_only}) {
            EXPECT_EQ((*g)[k].x(), g_ref[k].x()) << "node " << i << ", neighbour " << k;
            EXPECT_EQ((*g)[k].y(), g_ref[k].y()) << "node " << i << ", neighbour " << k;
          }
          EXPECT_EQ(l_both[k], l_ref[k]) << "node " << i << ", neighbour " << k;
          EXPECT_EQ(l_only[k], l_ref[k]) << "node " << i << ", neighbour " << k;
        }
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 300);
}

// detail::wls_quadratic_lanes gives wls_quadratic's coefficients bit for bit in every lane it
// accepts, and declines the stencils wls_quadratic declines: eight jittered stencils of different
// lengths per call (full, one-sided, and some with fewer than five neighbours or all on one line),
// padded to the longest, asking for the gradient, the Laplacian or both.
TEST(WlsQuadraticLanes, SameBitsAsWlsQuadraticLaneByLane) {
  constexpr int L = detail::kWlsLanes;
  const auto nodes = lattice(kLattice, kDx, 0.15, 47);
  const auto ids = interior(kLattice, 3);
  std::mt19937_64 rng(5);
  std::vector<std::size_t> index;
  std::vector<std::vector<Vec2>> stencils(L);
  int accepted = 0, declined = 0;
  for (int call = 0; call < 120; ++call) {
    std::size_t n = 0;
    for (int l = 0; l < L; ++l) {
      const std::size_t i = ids[rng() % ids.size()];
      const int kind = static_cast<int>(rng() % 10);
      stencil(nodes, kLattice, i, kSupport, kind < 4 ? Side::upper : Side::full, index, stencils[l]);
      if (kind == 8) stencils[l].resize(std::min<std::size_t>(stencils[l].size(), 4));  // too few
      if (kind == 9) {
        for (Vec2& d : stencils[l]) d.y() = 0.0;  // all on one line: singular
      }
      n = std::max(n, stencils[l].size());
    }
    std::vector<double> ox(n * L), oy(n * L), gx(n * L), gy(n * L), lap(n * L);
    for (std::size_t j = 0; j < n; ++j) {
      for (int l = 0; l < L; ++l) {
        const Vec2 d = j < stencils[l].size() ? stencils[l][j] : Vec2(2.0 * kSupport, 0.0);  // padding
        ox[j * L + l] = d.x();
        oy[j * L + l] = d.y();
      }
    }
    const int mode = call % 3;  // 0: both, 1: gradient only, 2: Laplacian only
    bool ok[L];
    detail::wls_quadratic_lanes(ox.data(), oy.data(), n, kSupport, 1e12, mode != 2 ? gx.data() : nullptr,
                                mode != 2 ? gy.data() : nullptr, mode != 1 ? lap.data() : nullptr, ok);
    for (int l = 0; l < L; ++l) {
      const std::size_t m = stencils[l].size();
      std::vector<Vec2> g(m);
      std::vector<double> lp(m);
      const bool ref = wls_quadratic(stencils[l], kSupport, g, lp);
      if (!ok[l]) {
        EXPECT_FALSE(ref) << "call " << call << ", lane " << l
                          << ": declined a stencil wls_quadratic accepts";
        ++declined;
        continue;
      }
      ASSERT_TRUE(ref) << "call " << call << ", lane " << l;
      ++accepted;
      for (std::size_t j = 0; j < m; ++j) {
        if (mode != 2) {
          EXPECT_EQ(gx[j * L + l], g[j].x()) << "call " << call << ", lane " << l << ", node " << j;
          EXPECT_EQ(gy[j * L + l], g[j].y()) << "call " << call << ", lane " << l << ", node " << j;
        }
        if (mode != 1) {
          EXPECT_EQ(lap[j * L + l], lp[j]) << "call " << call << ", lane " << l << ", node " << j;
        }
      }
    }
  }
  std::printf("WLS lanes: %d stencils accepted, %d declined\n", accepted, declined);
  EXPECT_GT(accepted, 600);
  EXPECT_GT(declined, 100);
}

// Exact linear reproduction: M^{-1} sum_j w d d^T g / r^2 = g (method-notes §3.4). 1e-12 relative: rounding
// of sums of ~20 O(1) terms with a well-conditioned 2x2 M.
TEST(SfdiGradient, ExactForLinearFunctionsOnFullAndOneSidedStencils) {
  const auto nodes = lattice(kLattice, kDx, 0.15, 22);
  const Vec2 g_exact(-1.9, 0.45);
  const auto f = [&](const Vec2& p) { return 0.7 + g_exact.dot(p); };
  std::vector<std::size_t> index;
  std::vector<Vec2> offsets, c;
  for (Side side : {Side::full, Side::upper}) {
    double err = 0;
    for (std::size_t i : interior(kLattice, 3)) {
      stencil(nodes, kLattice, i, kSupport, side, index, offsets);
      c.assign(offsets.size(), Vec2::Zero());
      ASSERT_TRUE(sfdi_gradient(offsets, kSupport, c));
      Vec2 g = Vec2::Zero();
      for (std::size_t k = 0; k < offsets.size(); ++k) g += c[k] * (f(nodes[index[k]]) - f(nodes[i]));
      err = std::max(err, (g - g_exact).norm() / g_exact.norm());
    }
    std::printf("SFDI %s stencil, linear f: rel. gradient error %.2e\n",
                side == Side::full ? "full" : "one-sided", err);
    EXPECT_LT(err, 1e-12);
  }
}

// Smooth test function of method-notes §3.7, with its exact gradient.
double smooth_f(const Vec2& p) {
  return std::sin(p.x() + 0.3) * std::cos(0.8 * p.y()) + 0.3 * p.x() * p.x() * p.y();
}
Vec2 smooth_grad(const Vec2& p) {
  return {std::cos(p.x() + 0.3) * std::cos(0.8 * p.y()) + 0.6 * p.x() * p.y(),
          -0.8 * std::sin(p.x() + 0.3) * std::sin(0.8 * p.y()) + 0.3 * p.x() * p.x()};
}
double smooth_lap(const Vec2& p) {
  return -1.64 * std::sin(p.x() + 0.3) * std::cos(0.8 * p.y()) + 0.6 * p.y();
}

enum class Operator { sfdi_gradient, wls_gradient, wls_laplacian };

/// RMS error of an operator applied to smooth_f over the interior nodes of [0,1]^2 at spacing 1/(n-1).
double rms_error(Operator op, int n, double jitter, unsigned seed) {
  const double dx = 1.0 / (n - 1);
  const double h = 2.5 * dx;
  const auto nodes = lattice(n, dx, jitter, seed);
  std::vector<std::size_t> index;
  std::vector<Vec2> offsets, c;
  std::vector<double> l;
  double sum = 0;
  int count = 0;
  for (std::size_t i : interior(n, 3)) {
    stencil(nodes, n, i, h, Side::full, index, offsets);
    c.assign(offsets.size(), Vec2::Zero());
    l.assign(offsets.size(), 0.0);
    const bool ok =
        op == Operator::sfdi_gradient ? sfdi_gradient(offsets, h, c) : wls_quadratic(offsets, h, c, l);
    EXPECT_TRUE(ok);
    Vec2 g = Vec2::Zero();
    double lap = 0;
    for (std::size_t k = 0; k < offsets.size(); ++k) {
      const double df = smooth_f(nodes[index[k]]) - smooth_f(nodes[i]);
      g += c[k] * df;
      lap += l[k] * df;
    }
    const double e =
        op == Operator::wls_laplacian ? lap - smooth_lap(nodes[i]) : (g - smooth_grad(nodes[i])).norm();
    sum += e * e;
    ++count;
  }
  return std::sqrt(sum / count);
}

/// Least-squares slope of log(error) against log(dx) over the spacings 1/(n-1).
double fitted_order(Operator op, const std::vector<int>& ns, double jitter, const char* label) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  std::printf("%s:", label);
  for (int n : ns) {
    const double e = rms_error(op, n, jitter, 30 + n);
    const double x = std::log(1.0 / (n - 1)), y = std::log(e);
    std::printf("  dx=1/%d: %.3e", n - 1, e);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
  }
  const double m = static_cast<double>(ns.size());
  const double order = (m * sxy - sx * sy) / (m * sxx - sx * sx);
  std::printf("  -> order %.2f\n", order);
  return order;
}

const std::vector<int> kResolutions{17, 33, 65, 129};

// SFDI is first order on disordered points (method-notes §3.4); > 0.8 is the brief's acceptance for "~1".
// On the unjittered lattice the stencil is symmetric and the O(h) term cancels: second order, > 1.8.
TEST(SfdiGradient, FirstOrderOnJitteredPointsSecondOnTheRegularLattice) {
  const double jittered =
      fitted_order(Operator::sfdi_gradient, kResolutions, 0.15, "SFDI gradient, jitter 15 %");
  EXPECT_GT(jittered, 0.8);
  EXPECT_LT(jittered, 1.5);  // it really is first order, not a lucky second
  const double regular = fitted_order(Operator::sfdi_gradient, kResolutions, 0.0, "SFDI gradient, regular");
  EXPECT_GT(regular, 1.8);
}

// Quadratic WLS: the gradient is exact for quadratics, so second order; the Laplacian (a second derivative
// from a quadratic fit) first order on disordered points, as the MLS Laplacian of method-notes §3.7(a).
TEST(WlsQuadratic, ConvergenceOrdersOnJitteredPoints) {
  const double grad = fitted_order(Operator::wls_gradient, kResolutions, 0.15, "WLS gradient, jitter 15 %");
  EXPECT_GT(grad, 1.8);
  const double lap = fitted_order(Operator::wls_laplacian, kResolutions, 0.15, "WLS Laplacian, jitter 15 %");
  EXPECT_GT(lap, 0.8);
}

TEST(SfdiGradient, SingularStencilsReturnFalseAndZeroCoefficients) {
  const double h = 1.0;
  std::vector<Vec2> c(4, Vec2::Constant(9.0));
  // One neighbour, collinear neighbours (through x_i or not), neighbours only outside the support or on x_i.
  const std::vector<std::vector<Vec2>> cases{
      {{0.3, 0.2}},
      {{0.2, 0.1}, {0.4, 0.2}, {-0.3, -0.15}},
      {{0.2, 0.1}, {0.0, 0.0}, {0.6, 0.3}, {2.0, 0.0}},
      {{1.0, 0.0}, {0.0, 1.5}},
      {},
  };
  for (const auto& offsets : cases) {
    c.assign(offsets.size(), Vec2::Constant(9.0));
    EXPECT_FALSE(sfdi_gradient(offsets, h, c)) << offsets.size() << " neighbours";
    for (const Vec2& v : c) EXPECT_EQ(v, Vec2::Zero());
  }
  const std::vector<Vec2> two{{0.3, 0.0}, {0.0, 0.4}};
  c.assign(2, Vec2::Zero());
  EXPECT_TRUE(sfdi_gradient(two, h, c));  // two non-collinear neighbours suffice
}

TEST(WlsQuadratic, SingularStencilsReturnFalseAndZeroCoefficients) {
  const double h = 1.0;
  std::vector<Vec2> g;
  std::vector<double> l;
  const std::vector<std::vector<Vec2>> cases{
      {{0.3, 0.2}, {-0.2, 0.4}, {0.1, -0.5}, {-0.4, -0.1}},                           // 4 < 5 unknowns
      {{0.1, 0.2}, {0.2, 0.4}, {0.3, 0.6}, {-0.1, -0.2}, {-0.2, -0.4}, {0.15, 0.3}},  // collinear through x_i
      {{-0.3, 0.2}, {-0.1, 0.2}, {0.1, 0.2}, {0.3, 0.2}, {0.5, 0.2}, {0.0, 0.2}},     // on the line y = 0.2
      {{0.3, 0.2}, {-0.2, 0.4}, {0.1, -0.5}, {-0.4, -0.1}, {1.2, 0.0}, {0.0, 0.0}},   // 4 usable
  };
  for (const auto& offsets : cases) {
    g.assign(offsets.size(), Vec2::Constant(9.0));
    l.assign(offsets.size(), 9.0);
    EXPECT_FALSE(wls_quadratic(offsets, h, g, l));
    for (const Vec2& v : g) EXPECT_EQ(v, Vec2::Zero());
    for (double v : l) EXPECT_EQ(v, 0.0);
  }
  // Laplacian only (empty gradient span) on a generic 6-point stencil works.
  const std::vector<Vec2> six{{0.3, 0.2}, {-0.2, 0.4}, {0.1, -0.5}, {-0.4, -0.1}, {0.5, -0.3}, {-0.1, 0.6}};
  l.assign(6, 0.0);
  EXPECT_TRUE(wls_quadratic(six, h, {}, l));
  const Quadratic& q = kQuadratics[0];
  double lap = 0;
  for (std::size_t k = 0; k < 6; ++k) lap += l[k] * (q.value(six[k]) - q.value(Vec2::Zero()));
  EXPECT_NEAR(lap, q.laplacian(), 1e-10 * std::abs(q.laplacian()));  // 1e-10 relative: as for full stencils
}

TEST(WlsInput, BadArgumentsThrowInputError) {
  const std::vector<Vec2> offsets{{0.1, 0.0}, {0.0, 0.1}};
  std::vector<Vec2> c(2), c_short(1);
  std::vector<double> l_short(1);
  EXPECT_THROW(sfdi_gradient(offsets, 0.0, c), InputError);
  EXPECT_THROW(sfdi_gradient(offsets, 1.0, c_short), InputError);
  EXPECT_THROW(wls_quadratic(offsets, -1.0, c, {}), InputError);
  EXPECT_THROW(wls_quadratic(offsets, 1.0, c_short, {}), InputError);
  EXPECT_THROW(wls_quadratic(offsets, 1.0, {}, l_short), InputError);
}

}  // namespace
}  // namespace mlpgr
