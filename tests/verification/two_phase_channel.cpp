// Tangential-stress continuity (seed Eq. 9) against an exact solution: two layers with a viscosity
// jump in a gravity-driven channel, periodic in x, no-slip walls at y = 0 and y = H = 1. The lower
// layer (rho_0, mu_0) fills 0 < y < h, the upper one (rho_1, mu_1) h < y < H, gravity g along x.
// Steady state: mu_a u'' = -rho_a g in each layer, u = 0 at the walls, u and the shear stress mu u'
// continuous at y = h. Each layer's profile is a parabola, which the quadratic least-squares stencils
// reproduce exactly, so the discrete steady state is exact up to the decay of the transient; without
// Eq. (9) the interface particles make u' continuous instead of mu u' (the control below).
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>

#include "mlpgr/simulation.hpp"

namespace {

using mlpgr::BoundaryType;
using mlpgr::CaseSpec;
using mlpgr::Kind;
using mlpgr::Simulation;
using mlpgr::Vec2;

constexpr double kDx = 1.0 / 10, kG = 1.0;
constexpr double kRho[2] = {2.0, 1.0}, kMu[2] = {2.0, 0.5};  // nu = 1 below, 0.5 above

CaseSpec two_layer_channel(bool tangential_stress) {
  CaseSpec c;
  c.name = "two-layer-channel";
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(8 * kDx, 1.0);
  c.domain.periodic_x = true;
  c.boundaries = {BoundaryType::periodic, BoundaryType::periodic, BoundaryType::no_slip, BoundaryType::no_slip};
  c.spacing = kDx;
  c.gravity = Vec2(kG, 0);
  c.fluids.push_back({"lower", kRho[0], kMu[0]});
  c.fluids.push_back({"upper", kRho[1], kMu[1]});
  mlpgr::FillEntry upper;
  upper.fluid = 1;
  upper.region = mlpgr::BoxRegion{c.domain.min, c.domain.max};
  mlpgr::FillEntry lower;
  lower.fluid = 0;
  lower.region = mlpgr::BoxRegion{c.domain.min, Vec2(8 * kDx, 0.5)};
  c.fill = {upper, lower};
  c.method.tangential_stress = tangential_stress;
  // The slowest mode decays at least as exp(-pi^2 nu_min t / H^2) = 6e-4 at t = 1.5.
  c.time.end = 1.5;
  return c;
}

/// Exact steady profile with the interface at y = h: u_a = -rho_a g y^2 / (2 mu_a) + A_a y + B_a.
struct TwoLayerProfile {
  double h, a0, a1, b1;
  explicit TwoLayerProfile(double h_) : h(h_) {
    Eigen::Matrix3d m;
    Eigen::Vector3d r;
    m << 0, 1, 1, h, -h, -1, kMu[0], -kMu[1], 0;  // u_1(1) = 0, u_0(h) = u_1(h), mu_0 u_0'(h) = mu_1 u_1'(h)
    r << kRho[1] * kG / (2 * kMu[1]), (kRho[0] / kMu[0] - kRho[1] / kMu[1]) * kG * h * h / 2,
        (kRho[0] - kRho[1]) * kG * h;
    const Eigen::Vector3d s = m.fullPivLu().solve(r);
    a0 = s(0), a1 = s(1), b1 = s(2);
  }
  [[nodiscard]] double operator()(double y) const {
    return y <= h ? -kRho[0] * kG * y * y / (2 * kMu[0]) + a0 * y
                  : -kRho[1] * kG * y * y / (2 * kMu[1]) + a1 * y + b1;
  }
};

/// Runs the channel to its end time; the largest |u - u_exact| / u_max over the fluid particles.
double worst_error(bool tangential_stress) {
  const CaseSpec c = two_layer_channel(tangential_stress);
  Simulation sim(c, Simulation::initial_state(c));
  while (sim.state().time < c.time.end - 1e-12) sim.step(c.time.end - sim.state().time);
  const auto& p = sim.state().particles;
  // The interface passes through the interface particles (one flat layer, all at one height).
  double h = -1;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] == Kind::fluid && p.is_interface(i)) h = p.position[i].y();
  }
  EXPECT_NEAR(h, 0.5, 1e-4) << "the interface layer should be the lower fluid's top row";
  const TwoLayerProfile exact(h);
  double umax = 0;
  for (int k = 0; k <= 1000; ++k) umax = std::max(umax, exact(k / 1000.0));
  double worst = 0, worst_v = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    worst = std::max(worst, std::abs(p.velocity[i].x() - exact(p.position[i].y())) / umax);
    worst_v = std::max(worst_v, std::abs(p.velocity[i].y()) / umax);
  }
  std::printf("two-layer channel, mu ratio 4, dx = H/10, t = %.2f (%lld steps), tangential stress %s: "
              "max |u - u_exact| / u_max = %.3e, max |v| / u_max = %.3e\n",
              sim.state().time, static_cast<long long>(sim.state().step), tangential_stress ? "on" : "off", worst,
              worst_v);
  EXPECT_LT(worst_v, 1e-3);
  return worst;
}

}  // namespace

// Measured: 1.5e-5 with Eq. (9) (the remainder of the transient), 0.14 without.
TEST(TwoLayerChannel, TangentialStressContinuityGivesTheExactProfile) { EXPECT_LT(worst_error(true), 2e-3); }

TEST(TwoLayerChannel, WithoutTangentialStressContinuityTheKinkIsWrong) { EXPECT_GT(worst_error(false), 0.05); }
