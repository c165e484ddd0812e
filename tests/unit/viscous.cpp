// One-sided velocity derivatives at an interface particle (viscous.hpp): exact for quadratic
// velocity fields, and a stencil whose Laplacian weights are large widens until they are bounded.
#include "mlpgr/viscous.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "../common/quadratics.hpp"
#include "mlpgr/neighbours.hpp"

namespace mlpgr {
namespace {

using testing::kQuadratics;

constexpr double kDx = 0.05;

/// An interface along y = 0 in a box periodic in x: the interface row (phase 0, flagged) at
/// y = bend (x - 1/2)^2 / dx (bend = 0: flat), phase 1 above at y = dx, 2 dx, ..., and phase 0 below
/// at the given depths (in dx). Velocities are the quadratics (u = kQuadratics[0], v = kQuadratics[1]).
struct Layer {
  ParticleSet particles;
  Domain domain;
  std::size_t centre = 0;
};

Layer flat_interface(const std::vector<double>& depths_below, double bend = 0.0) {
  Layer l;
  l.domain.min = {0.0, -0.5};
  l.domain.max = {1.0, 0.5};
  l.domain.periodic_x = true;
  const auto velocity = [](const Vec2& x) { return Vec2(kQuadratics[0].value(x), kQuadratics[1].value(x)); };
  std::vector<std::pair<double, int>> rows = {{0.0, 0}};
  for (int k = 1; k <= 4; ++k) rows.emplace_back(k * kDx, 1);
  for (double d : depths_below) rows.emplace_back(-d * kDx, 0);
  for (const auto& [y, phase] : rows) {
    for (int c = 0; c < 20; ++c) {
      const Vec2 x(c * kDx, y == 0.0 ? bend * (c - 10) * (c - 10) * kDx : y);
      const std::size_t i = l.particles.add(x, velocity(x), static_cast<std::uint8_t>(phase), Kind::fluid);
      if (y == 0.0) {
        l.particles.flags[i] |= flag::interface;
        if (c == 10) l.centre = i;
      }
    }
  }
  return l;
}

double weight_sum(const VelocityScratch& s) {
  double w = 0.0;
  for (const double c : s.lap) w += std::abs(c);
  return w;
}

// A lattice below the interface: the stencil is healthy, widening changes nothing (the same bits),
// and the one-sided Laplacian of a quadratic velocity is exact.
TEST(VelocityDerivatives, HealthyOneSidedStencilIsNotWidened) {
  const Layer l = flat_interface({1.0, 2.0, 3.0, 4.0});
  const double rs = 2.5 * kDx, reach = 3.0 * kDx;
  const NeighbourList nb = find_neighbours(l.particles.position, l.domain, reach);
  VelocityScratch s;
  Mat2 g0, g1;
  Vec2 lap0, lap1;
  ASSERT_TRUE(velocity_derivatives(l.particles, l.domain, nb.of(l.centre), l.centre, 0, rs, s, g0, lap0));
  const double w = weight_sum(s);
  ASSERT_TRUE(velocity_derivatives(l.particles, l.domain, nb.of(l.centre), l.centre, 0, rs, s, g1, lap1, reach));
  EXPECT_EQ(weight_sum(s), w);
  EXPECT_EQ(lap0, lap1);
  EXPECT_EQ(g0, g1);
  EXPECT_LT(w * rs * rs, kMaxOneSidedLaplacianWeight);
  EXPECT_NEAR(lap1.x(), kQuadratics[0].laplacian(), 1e-8 * std::abs(kQuadratics[0].laplacian()));
  EXPECT_NEAR(lap1.y(), kQuadratics[1].laplacian(), 1e-8 * std::abs(kQuadratics[1].laplacian()));
}

// The stencil of the capillary wave at 128 per wavelength that blew up (conforming layout, beside a
// crest): the interface row bends by 0.02 dx over two spacings, phase 0 lies below in a row at
// 1.25 dx and the next at 2.49 dx, at the edge of the 2.5 dx support. The normal second derivative
// then rests on the interface row's small bend and the weights sum to hundreds of times a
// lattice's (1426 / dx^2 in that run). Widened up to 3 dx, the weights are bounded and the
// derivatives stay exact for quadratics.
TEST(VelocityDerivatives, StencilWithLargeLaplacianWeightsWidens) {
  const Layer l = flat_interface({1.25, 2.49, 3.49, 4.49}, 0.005);
  const double rs = 2.5 * kDx, reach = 3.0 * kDx;
  const NeighbourList nb = find_neighbours(l.particles.position, l.domain, reach);
  VelocityScratch s;
  Mat2 g;
  Vec2 lap;
  ASSERT_TRUE(velocity_derivatives(l.particles, l.domain, nb.of(l.centre), l.centre, 0, rs, s, g, lap));
  const double narrow = weight_sum(s) * kDx * kDx;
  ASSERT_TRUE(velocity_derivatives(l.particles, l.domain, nb.of(l.centre), l.centre, 0, rs, s, g, lap, reach));
  const double wide = weight_sum(s) * kDx * kDx;
  std::printf("sum |l_k| dx^2: %.1f at 2.5 dx, %.2f widened (bound %.1f)\n", narrow, wide,
              kMaxOneSidedLaplacianWeight / 6.25);
  EXPECT_GT(narrow, 2.0 * kMaxOneSidedLaplacianWeight / 6.25);
  EXPECT_LE(wide * 6.25, kMaxOneSidedLaplacianWeight);
  for (int c = 0; c < 2; ++c) {
    const double exact = kQuadratics[c].laplacian();
    EXPECT_NEAR(lap[c], exact, 1e-8 * std::abs(exact));
    const Vec2 grad = kQuadratics[c].gradient(l.particles.position[l.centre]);
    EXPECT_NEAR(g(c, 0), grad.x(), 1e-8 * grad.norm());
    EXPECT_NEAR(g(c, 1), grad.y(), 1e-8 * grad.norm());
  }
}

// Without room to widen (max_support at the support) the stencil is kept as it is.
TEST(VelocityDerivatives, NoWideningWithoutReach) {
  const Layer l = flat_interface({1.25, 2.49, 3.49, 4.49}, 0.005);
  const double rs = 2.5 * kDx;
  const NeighbourList nb = find_neighbours(l.particles.position, l.domain, 3.0 * kDx);
  VelocityScratch s;
  Mat2 g;
  Vec2 lap0, lap1;
  ASSERT_TRUE(velocity_derivatives(l.particles, l.domain, nb.of(l.centre), l.centre, 0, rs, s, g, lap0));
  ASSERT_TRUE(velocity_derivatives(l.particles, l.domain, nb.of(l.centre), l.centre, 0, rs, s, g, lap1, rs));
  EXPECT_EQ(lap0, lap1);
}

}  // namespace
}  // namespace mlpgr
