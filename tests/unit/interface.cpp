// Interface identification (engine/include/mlpgr/interface.hpp) and the initial interface snap
// (Simulation::initial_state): one layer in the denser fluid, no holes, isolated particles
// caught, and the snapped layer on the fill boundary.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "mlpgr/interface.hpp"
#include "mlpgr/simulation.hpp"

namespace {

using mlpgr::Kind;
using mlpgr::Vec2;

mlpgr::CaseSpec two_fluid_box(double dx) {
  mlpgr::CaseSpec c;
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(1, 1);
  c.domain.periodic_x = true;
  c.boundaries.left = c.boundaries.right = mlpgr::BoundaryType::periodic;
  c.spacing = dx;
  c.fluids = {{"heavy", 10.0, 0.1}, {"light", 1.0, 0.01}};
  mlpgr::FillEntry all;
  all.fluid = 1;
  all.region = mlpgr::BoxRegion{Vec2(0, 0), Vec2(1, 1)};
  mlpgr::FillEntry low;
  low.fluid = 0;
  low.region = mlpgr::BoxRegion{Vec2(0, 0), Vec2(1, 0.5)};
  c.fill = {all, low};
  return c;
}

}  // namespace

// A flat interface between lattice rows: exactly the top row of the heavy fluid is flagged.
TEST(InterfaceIdentification, OneLayerInTheDenserFluidOnALattice) {
  const double dx = 1.0 / 20;
  auto c = two_fluid_box(dx);
  c.method.snap_interface = false;
  const auto s = mlpgr::Simulation::initial_state(c);
  int flagged = 0;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    if (!s.particles.is_interface(i)) continue;
    ++flagged;
    EXPECT_EQ(s.particles.phase[i], 0);
    EXPECT_NEAR(s.particles.position[i].y(), 0.5, 1e-12);
  }
  EXPECT_EQ(flagged, 20);  // one per column (periodic in x: 20 columns)
}

// An isolated light particle inside the heavy fluid: its heavy neighbours become interface
// particles, so its MLPG_R row has phase-1 pressures around it.
TEST(InterfaceIdentification, IsolatedParticleIsSurroundedByInterfaceParticles) {
  const double dx = 1.0 / 20;
  auto c = two_fluid_box(dx);
  c.method.snap_interface = false;
  auto s = mlpgr::Simulation::initial_state(c);
  auto& p = s.particles;
  std::size_t lone = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] == Kind::fluid && (p.position[i] - Vec2(0.525, 0.25)).norm() < 1e-9) lone = i;
  }
  p.phase[lone] = 1;
  const auto nb = mlpgr::find_neighbours(p.position, c.domain, 1.5 * dx);
  mlpgr::identify_interface(p, c.domain, nb, c.fluids, dx, 1.5 * dx, 0.05, mlpgr::interface_layer_phase(c.fluids));
  EXPECT_FALSE(p.is_interface(lone));  // it is in the lighter phase
  int around = 0;
  for (std::int32_t j : nb.of(lone)) {
    if (p.kind[j] == Kind::fluid && (p.position[j] - p.position[lone]).norm() < 1.01 * dx) {
      EXPECT_TRUE(p.is_interface(j));
      ++around;
    }
  }
  EXPECT_EQ(around, 4);
}

// The initial snap puts the layer on y = 0.5 + a sin(2 pi x) (or, where that would come within
// dx/2 of the other fluid, part of the way there, always closer to the curve than the lattice).
TEST(InterfaceSnap, LayerMovesOntoTheSineBoundary) {
  const double dx = 1.0 / 32, a = 0.01;
  auto c = two_fluid_box(dx);
  c.fluids[0].density = 1.0;  // equal densities: the layer is fluid 0 (below)
  mlpgr::SineLayerRegion sine;
  sine.below = true;
  sine.mean = 0.5;
  sine.amplitude = a;
  sine.wavelength = 1.0;
  c.fill[1].region = sine;
  c.method.snap_interface = true;
  const auto lattice = mlpgr::Simulation::initial_state([&] {
    auto d = c;
    d.method.snap_interface = false;
    return d;
  }());
  const auto s = mlpgr::Simulation::initial_state(c);
  int on_curve = 0, layer = 0;
  double worst_before = 0, worst_after = 0;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    if (!s.particles.is_interface(i)) continue;
    ++layer;
    const Vec2 x = s.particles.position[i];
    const double gap = std::abs(x.y() - (0.5 + a * std::sin(2 * std::numbers::pi * x.x())));
    worst_after = std::max(worst_after, gap);
    if (gap < 1e-3 * dx) ++on_curve;
    const Vec2 x0 = lattice.particles.position[i];
    worst_before = std::max(worst_before, std::abs(x0.y() - (0.5 + a * std::sin(2 * std::numbers::pi * x0.x()))));
  }
  std::printf("snap: %d of %d layer particles on the curve; worst distance %.3f dx (lattice %.3f dx)\n", on_curve,
              layer, worst_after / dx, worst_before / dx);
  EXPECT_GE(layer, 32);
  EXPECT_GE(on_curve, layer / 2);
  EXPECT_LT(worst_after, 0.75 * worst_before);
}

// Curvature smoothing (interface_geometry's smoothing radius): on a circle whose layer particles
// are scattered radially by +-0.1 dx (a fixed pattern), the fitted curvature's rms error falls;
// on the exact circle of the conforming layout the constant curvature is kept.
TEST(InterfaceGeometry, SmoothingReducesTheScatterErrorAndKeepsAConstantCurvature) {
  const double dx = 1.0 / 40.0, radius = 0.25;
  mlpgr::CaseSpec c;
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(1, 1);
  c.spacing = dx;
  // As in the bubble case: phase 0 the gas inside (kappa > 0 around it), the liquid's layer outside.
  c.fluids = {{"gas", 1.0, 0.01}, {"liquid", 10.0, 0.1}};
  mlpgr::FillEntry all;
  all.fluid = 1;
  all.region = mlpgr::BoxRegion{Vec2(0, 0), Vec2(1, 1)};
  mlpgr::FillEntry bubble;
  bubble.fluid = 0;
  bubble.region = mlpgr::CircleRegion{Vec2(0.5, 0.5), radius};
  c.fill = {all, bubble};
  c.layout = mlpgr::ParticleLayout::conforming;
  mlpgr::ParticleSet p = mlpgr::build_particles(c, 3);
  const double rc = 1.5 * dx;
  auto nb = mlpgr::find_neighbours(p.position, c.domain, rc);
  mlpgr::identify_interface(p, c.domain, nb, c.fluids, dx, rc, 0.05, 1);
  const auto rms_error = [&](const mlpgr::InterfaceGeometry& g, double& spread) {
    double sum = 0.0, lo = 1e300, hi = -1e300;
    int n = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      if (!p.is_interface(i)) continue;
      EXPECT_TRUE(g.fitted[i]);
      sum += (g.kappa[i] - 1.0 / radius) * (g.kappa[i] - 1.0 / radius);
      lo = std::min(lo, g.kappa[i]);
      hi = std::max(hi, g.kappa[i]);
      ++n;
    }
    spread = hi - lo;
    return std::sqrt(sum / n);
  };
  double spread = 0.0;
  const auto exact = mlpgr::interface_geometry(p, c.domain, nb, 3.5 * dx);
  const auto exact_smoothed = mlpgr::interface_geometry(p, c.domain, nb, 3.5 * dx, 3.5 * dx);
  const double e0 = rms_error(exact, spread);
  EXPECT_LT(spread, 1e-9);
  EXPECT_NEAR(rms_error(exact_smoothed, spread), e0, 1e-9);
  EXPECT_LT(spread, 1e-9);
  // Scatter the layer radially: +-0.1 dx in a pattern of period 7 along the ring.
  int k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (!p.is_interface(i)) continue;
    const Vec2 d = p.position[i] - Vec2(0.5, 0.5);
    const double offset = 0.1 * dx * std::sin(2.0 * std::numbers::pi * 3.0 * (k++) / 7.0);
    p.position[i] += offset * d.normalized();
  }
  nb = mlpgr::find_neighbours(p.position, c.domain, rc);
  const double rough = rms_error(mlpgr::interface_geometry(p, c.domain, nb, 3.5 * dx), spread);
  const double smooth = rms_error(mlpgr::interface_geometry(p, c.domain, nb, 3.5 * dx, 3.5 * dx), spread);
  std::printf("curvature rms error, scattered circle: fit %.4f, smoothed %.4f (kappa = 4)\n", rough, smooth);
  EXPECT_GT(rough, 0.1);
  EXPECT_LT(smooth, 0.5 * rough);
}
