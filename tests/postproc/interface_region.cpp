// The region inside closed interface curves (analysis.hpp: interface_region, region_mean_velocity,
// and fluid_metrics when they exist) against exact answers: a disk whose interface particles sit on
// its circle, sampled by a lattice at several offsets and by a ring of several phases, as the
// conforming layout and every remeshing do. Open interfaces fall back to particle volumes.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <numbers>

#include "analysis.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;
using mlpgr::postproc::fluid_metrics;
using mlpgr::postproc::interface_region;
using mlpgr::postproc::region_mean_velocity;
using mlpgr::store::Snapshot;

void add(Snapshot& s, const Vec2& x, const Vec2& u, std::uint8_t phase, bool interface) {
  s.id.push_back(static_cast<std::int64_t>(s.id.size()));
  s.position.push_back(x);
  s.velocity.push_back(u);
  s.pressure.push_back(0.0);
  s.phase.push_back(phase);
  s.kind.push_back(Kind::fluid);
  s.interface.push_back(interface ? 1 : 0);
}

/// Lattice (i + 1/2 + offset) dx over [0, 1]^2 without the points within dx/2 of the circle (c, R),
/// phase `inner` inside and 1 - inner outside, plus n interface particles (phase 1 - inner, the
/// layer) on the circle at angles phase0 + 2 pi k / n. Velocity u(x) everywhere.
template <class U>
Snapshot disk(double dx, const Vec2& c, double r, int n, double phase0, const Vec2& offset, std::uint8_t inner, U u) {
  Snapshot s;
  const int m = static_cast<int>(std::lround(1.0 / dx));
  for (int j = 0; j < m; ++j) {
    for (int i = 0; i < m; ++i) {
      const Vec2 x{(i + 0.5 + offset.x()) * dx, (j + 0.5 + offset.y()) * dx};
      const double d = (x - c).norm() - r;
      if (std::abs(d) < 0.5 * dx) continue;
      add(s, x, u(x), d < 0.0 ? inner : static_cast<std::uint8_t>(1 - inner), false);
    }
  }
  for (int k = 0; k < n; ++k) {
    const double a = phase0 + 2.0 * std::numbers::pi * k / n;
    const Vec2 x = c + r * Vec2{std::cos(a), std::sin(a)};
    add(s, x, u(x), static_cast<std::uint8_t>(1 - inner), true);
  }
  return s;
}

TEST(InterfaceRegion, DiskIsItsInscribedPolygon) {
  // n points on the circle: the inscribed regular n-gon, area n/2 R^2 sin(2 pi / n), centroid c,
  // perimeter 2 n R sin(pi / n), whatever the lattice around it and the phase of the ring. The
  // particle-volume centroid (the fallback) moves with the lattice offset; the polygon's does not.
  const double dx = 1.0 / 80.0, r = 0.25;
  const Vec2 c{0.5, 0.5};
  const int n = static_cast<int>(std::lround(2.0 * std::numbers::pi * r / dx));
  const double area = 0.5 * n * r * r * std::sin(2.0 * std::numbers::pi / n);
  const double perimeter = 2.0 * n * r * std::sin(std::numbers::pi / n);
  double spread_particles = 0.0;
  for (const double off : {0.0, 0.23, 0.5, 0.81}) {
    for (const std::uint8_t inner : {0, 1}) {
      const auto s = disk(dx, c, r, n, 0.37 * off, Vec2{off, 0.61 * off}, inner, [](const Vec2&) { return Vec2::Zero(); });
      const auto reg = interface_region(s, inner, dx);
      ASSERT_TRUE(reg.closed) << "offset " << off;
      ASSERT_EQ(reg.loops.size(), 1u);
      EXPECT_EQ(reg.loops[0].size(), static_cast<std::size_t>(n));
      EXPECT_NEAR(reg.area, area, 1e-13);
      EXPECT_NEAR(reg.centroid.x(), c.x(), 1e-13);
      EXPECT_NEAR(reg.centroid.y(), c.y(), 1e-13);
      EXPECT_NEAR(reg.perimeter, perimeter, 1e-13);
      // The outer fluid is not enclosed by the loop (its boundary is the box).
      EXPECT_FALSE(interface_region(s, static_cast<std::uint8_t>(1 - inner), dx).closed);
      const auto m = fluid_metrics(s, inner, dx);
      EXPECT_TRUE(m.from_interface);
      EXPECT_NEAR(m.area, area, 1e-13);
      // The n-gon's circularity sqrt(n sin(2 pi/n) / 2 pi) ... exactly 2 sqrt(pi A) / P, within 1e-3 of 1.
      EXPECT_NEAR(m.circularity, 2.0 * std::sqrt(std::numbers::pi * area) / perimeter, 1e-13);
      EXPECT_NEAR(m.circularity, 1.0, 1e-3);
      EXPECT_FALSE(fluid_metrics(s, static_cast<std::uint8_t>(1 - inner), dx).from_interface);
      // Contrast: the particle-volume centroid of the same particles.
      double v = 0.0;
      Vec2 sx{0.0, 0.0};
      for (std::size_t i = 0; i < s.size(); ++i) {
        const double f = s.interface[i] ? 0.5 : (s.phase[i] == inner ? 1.0 : 0.0);
        v += f;
        sx += f * s.position[i];
      }
      spread_particles = std::max(spread_particles, (sx / v - c).norm());
    }
  }
  std::cout << "particle-volume centroid off the centre by up to " << spread_particles / dx << " dx\n";
}

TEST(InterfaceRegion, MeanVelocityIsTheAreaAverage) {
  // u = (y - c_y, 1 + 8 (x - c_x)^2): over the disk, mean u_x = 0 and mean u_y = 1 + 8 R^2 / 4 = 1.125
  // for R = 0.25; over the inscribed n-gon 1 + 8 I / A with I = the polygon's second moment about
  // its centre, (n R^4 / 24) sin(2 pi / n) (2 + cos(2 pi / n)) for each axis (half the polar moment). The Shepard average of
  // a quadratic field has an O(h^2 u'') bias only where the stencil is one-sided (the band along the
  // interface), bounded here by 16 h^2 x (band area / area) ~ 16 (2 dx)^2 (2 dx * 2 pi R) / (pi R^2):
  // 2e-3 at dx = 1/80; and the error is second order (the band's bias is O(h^2) on O(h) of the area,
  // the midpoint strips O(step^2)): measured 1.2e-3 and 3.1e-4 at dx = 1/40 and 1/80. The particle mean of the same particles is printed for contrast.
  const double r = 0.25;
  const Vec2 c{0.5, 0.5};
  const auto u = [&](const Vec2& x) { return Vec2{x.y() - c.y(), 1.0 + 8.0 * (x.x() - c.x()) * (x.x() - c.x())}; };
  double previous = 0.0;
  for (const double dx : {1.0 / 40.0, 1.0 / 80.0}) {
    const int n = static_cast<int>(std::lround(2.0 * std::numbers::pi * r / dx));
    const double t = 2.0 * std::numbers::pi / n;
    const double area = 0.5 * n * r * r * std::sin(t);
    const double second = n * std::pow(r, 4) / 24.0 * std::sin(t) * (2.0 + std::cos(t));
    const double exact = 1.0 + 8.0 * second / area;
    const auto s = disk(dx, c, r, n, 0.1, Vec2{0.3, 0.7}, 0, u);
    const auto reg = interface_region(s, 0, dx);
    ASSERT_TRUE(reg.closed);
    const Vec2 mean = region_mean_velocity(s, 0, reg.loops, dx);
    const double bound = 16.0 * 4.0 * dx * dx * (2.0 * dx * 2.0 * std::numbers::pi * r) / (std::numbers::pi * r * r);
    std::cout << "dx = 1/" << std::lround(1 / dx) << ": mean u_y " << mean.y() << ", exact " << exact << ", error "
              << mean.y() - exact << " (bound " << bound << "); mean u_x " << mean.x() << "\n";
    EXPECT_NEAR(mean.y(), exact, bound);
    EXPECT_NEAR(mean.x(), 0.0, 1e-3 * dx / (1.0 / 40.0));
    const double err = std::abs(mean.y() - exact);
    if (previous > 0.0) {
      EXPECT_LT(err, previous / 3.0);  // order above 1.58
    }
    previous = err;
    EXPECT_NEAR(fluid_metrics(s, 0, dx).velocity.y(), mean.y(), 1e-15);
  }
}

TEST(InterfaceRegion, TwoBubblesAreTwoLoops) {
  // Two disjoint disks of radii 0.2 and 0.12 (a bubble that broke up): two loops, the area the sum of
  // the two inscribed polygons', the centroid their area-weighted mean, the velocity the
  // area-weighted mean of the two bubbles' uniform velocities.
  const double dx = 1.0 / 80.0;
  const Vec2 c1{0.3, 0.35}, c2{0.72, 0.68};
  const double r1 = 0.2, r2 = 0.12;
  const Vec2 u1{0.0, 0.3}, u2{0.1, -0.2};
  const int n1 = static_cast<int>(std::lround(2.0 * std::numbers::pi * r1 / dx));
  const int n2 = static_cast<int>(std::lround(2.0 * std::numbers::pi * r2 / dx));
  Snapshot s;
  for (int j = 0; j < 80; ++j) {
    for (int i = 0; i < 80; ++i) {
      const Vec2 x{(i + 0.5) * dx, (j + 0.5) * dx};
      const double d1 = (x - c1).norm() - r1, d2 = (x - c2).norm() - r2;
      if (std::abs(d1) < 0.5 * dx || std::abs(d2) < 0.5 * dx) continue;
      const bool in1 = d1 < 0.0, in2 = d2 < 0.0;
      add(s, x, in1 ? u1 : (in2 ? u2 : Vec2::Zero()), in1 || in2 ? 0 : 1, false);
    }
  }
  for (int k = 0; k < n1; ++k) {
    const double a = 2.0 * std::numbers::pi * k / n1;
    add(s, c1 + r1 * Vec2{std::cos(a), std::sin(a)}, u1, 1, true);
  }
  for (int k = 0; k < n2; ++k) {
    const double a = 0.2 + 2.0 * std::numbers::pi * k / n2;
    add(s, c2 + r2 * Vec2{std::cos(a), std::sin(a)}, u2, 1, true);
  }
  const double a1 = 0.5 * n1 * r1 * r1 * std::sin(2.0 * std::numbers::pi / n1);
  const double a2 = 0.5 * n2 * r2 * r2 * std::sin(2.0 * std::numbers::pi / n2);
  const auto reg = interface_region(s, 0, dx);
  ASSERT_TRUE(reg.closed);
  EXPECT_EQ(reg.loops.size(), 2u);
  EXPECT_NEAR(reg.area, a1 + a2, 1e-13);
  const Vec2 c = (a1 * c1 + a2 * c2) / (a1 + a2);
  EXPECT_NEAR(reg.centroid.x(), c.x(), 1e-13);
  EXPECT_NEAR(reg.centroid.y(), c.y(), 1e-13);
  // The velocity: uniform inside each bubble, but the Shepard average mixes the two only where
  // both are within 2 dx of a cell (they are 0.19 apart: nowhere), so the mean is exact up to the
  // strips' area quadrature (O(step^2) of each bubble's area).
  const Vec2 u = region_mean_velocity(s, 0, reg.loops, dx);
  const Vec2 exact = (a1 * u1 + a2 * u2) / (a1 + a2);
  std::cout << "two bubbles: mean velocity (" << u.x() << ", " << u.y() << "), exact (" << exact.x() << ", "
            << exact.y() << ")\n";
  EXPECT_NEAR(u.x(), exact.x(), 1e-3 * 0.1);
  EXPECT_NEAR(u.y(), exact.y(), 1e-3 * 0.5);
}

TEST(InterfaceRegion, OpenOrBrokenInterfacesFallBack) {
  const double dx = 1.0 / 40.0;
  // A flat interface row from side to side: no closed loop.
  Snapshot flat;
  for (int j = 0; j < 40; ++j) {
    for (int i = 0; i < 40; ++i) add(flat, Vec2{(i + 0.5) * dx, (j + 0.5) * dx}, Vec2::Zero(), j < 17 ? 0 : 1, j == 17);
  }
  EXPECT_FALSE(interface_region(flat, 0, dx).closed);
  EXPECT_FALSE(fluid_metrics(flat, 0, dx).from_interface);
  // A circle with a gap of 4 dx in its ring: the ends have no second neighbour.
  const double r = 0.25;
  const int n = static_cast<int>(std::lround(2.0 * std::numbers::pi * r / dx));
  auto s = disk(dx, Vec2{0.5, 0.5}, r, n, 0.0, Vec2::Zero(), 0, [](const Vec2&) { return Vec2::Zero(); });
  for (int k = 0; k < 4; ++k) s.interface[s.size() - 1 - static_cast<std::size_t>(k)] = 0;
  EXPECT_FALSE(interface_region(s, 0, dx).closed);
  EXPECT_FALSE(fluid_metrics(s, 0, dx).from_interface);
}

TEST(InterfaceRegion, BunchedPairsAreMerged) {
  // Every fifth ring particle doubled 0.05 dx further along the circle (pairs bunched at the rear of
  // a rising bubble): merged, the loop has n points and the area stays within the n-gon's to O(1e-5).
  const double dx = 1.0 / 40.0, r = 0.25;
  const int n = static_cast<int>(std::lround(2.0 * std::numbers::pi * r / dx));
  auto s = disk(dx, Vec2{0.5, 0.5}, r, n, 0.0, Vec2::Zero(), 0, [](const Vec2&) { return Vec2::Zero(); });
  for (int k = 0; k < n; k += 5) {
    const double a = 2.0 * std::numbers::pi * (k + 0.05 * dx / (2.0 * std::numbers::pi * r / n)) / n;
    add(s, Vec2{0.5, 0.5} + r * Vec2{std::cos(a), std::sin(a)}, Vec2::Zero(), 1, true);
  }
  const auto reg = interface_region(s, 0, dx);
  ASSERT_TRUE(reg.closed);
  EXPECT_EQ(reg.loops[0].size(), static_cast<std::size_t>(n));
  EXPECT_NEAR(reg.area, 0.5 * n * r * r * std::sin(2.0 * std::numbers::pi / n), 1e-5);
}

}  // namespace
