// Single-phase verification of the projection solver (seed Eqs. 3-6 with the MLPG_R pressure
// equation), the cases of ../shared/spec/validation.md "Engine-level verification" and issue 3.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/simulation.hpp"

namespace {

using mlpgr::BoundaryType;
using mlpgr::CaseSpec;
using mlpgr::Kind;
using mlpgr::Simulation;
using mlpgr::Vec2;

/// One fluid filling the whole domain, at rest.
void fill_all(CaseSpec& c) {
  mlpgr::FillEntry e;
  e.fluid = 0;
  e.region = mlpgr::BoxRegion{c.domain.min, c.domain.max};
  c.fill.push_back(e);
}

CaseSpec closed_box(double width, double height, double dx) {
  CaseSpec c;
  c.name = "box";
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(width, height);
  c.spacing = dx;
  c.fluids.push_back({"water", 1000.0, 1e-3});
  fill_all(c);
  return c;
}

double max_fluid_speed(const mlpgr::State& s) {
  double m = 0;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    if (s.particles.kind[i] == Kind::fluid) m = std::max(m, s.particles.velocity[i].norm());
  }
  return m;
}

}  // namespace

// 1 % and 1e-6 sqrt(gH) after 1000 steps: "single-phase hydrostatic tank", ../shared/spec/validation.md.
TEST(HydrostaticTank, PressureWithinOnePercentAndAtRestAfter1000Steps) {
  CaseSpec c = closed_box(1.0, 1.0, 1.0 / 20);
  const double g = 9.81, h = 1.0, rho = 1000.0;
  c.gravity = Vec2(0, -g);
  c.time.end = 1e9;
  c.method.solver_tolerance = 1e-12;
  Simulation sim(c, Simulation::initial_state(c));
  for (int s = 0; s < 1000; ++s) sim.step();
  const auto& st = sim.state();
  double worst = 0;
  for (std::size_t i = 0; i < st.particles.size(); ++i) {
    if (st.particles.kind[i] != Kind::fluid) continue;
    const double exact = rho * g * (h - st.particles.position[i].y());
    worst = std::max(worst, std::abs(st.particles.pressure[i] - exact) / exact);
  }
  const double speed = max_fluid_speed(st);
  std::printf("hydrostatic tank, dx = 1/20, 1000 steps (t = %.3f): max relative pressure error %.3e, "
              "max speed / sqrt(gH) %.3e\n",
              st.time, worst, speed / std::sqrt(g * h));
  EXPECT_LT(worst, 0.01);
  EXPECT_LT(speed, 1e-6 * std::sqrt(g * h));
}

namespace {

/// Gravity-driven flow between no-slip walls y = 0 and y = h, periodic in x over 8 spacings.
CaseSpec channel_case(double h, double dx, double nu, double g) {
  CaseSpec c;
  c.name = "channel";
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(8 * dx, h);
  c.domain.periodic_x = true;
  c.boundaries = {BoundaryType::periodic, BoundaryType::periodic, BoundaryType::no_slip, BoundaryType::no_slip};
  c.spacing = dx;
  c.gravity = Vec2(g, 0);
  c.fluids.push_back({"oil", 1.0, nu});
  fill_all(c);
  return c;
}

}  // namespace

// 1 % of the parabola at dx = H/40: "single-phase channel", ../shared/spec/validation.md.
TEST(GravityDrivenChannel, SteadyProfileWithinOnePercentOfParabolaAtH40) {
  const double h = 1.0, dx = h / 40, nu = 0.1, g = 0.8;  // u_max = g H^2 / (8 nu) = 1
  CaseSpec c = channel_case(h, dx, nu, g);
  c.time.end = 8.0;  // slowest mode decays as exp(-pi^2 nu t / H^2): 4e-4 at t = 8
  Simulation sim(c, Simulation::initial_state(c));
  while (sim.state().time < c.time.end - 1e-12) sim.step(c.time.end - sim.state().time);
  const auto& st = sim.state();
  const double umax = g * h * h / (8 * nu);
  double worst = 0, worst_v = 0;
  for (std::size_t i = 0; i < st.particles.size(); ++i) {
    if (st.particles.kind[i] != Kind::fluid) continue;
    const double y = st.particles.position[i].y();
    const double exact = g / (2 * nu) * y * (h - y);
    worst = std::max(worst, std::abs(st.particles.velocity[i].x() - exact) / umax);
    worst_v = std::max(worst_v, std::abs(st.particles.velocity[i].y()) / umax);
  }
  std::printf("channel, dx = H/40, t = %.2f (%lld steps): max |u - u_exact| / u_max = %.3e, max |v| / u_max = %.3e\n",
              st.time, static_cast<long long>(st.step), worst, worst_v);
  EXPECT_LT(worst, 0.01);
  EXPECT_LT(worst_v, 0.01);
}

// method.viscous_term = implicit (backward Euler) is stable beyond the explicit viscous limit and
// its steady state is the discrete steady equation's, so the channel reaches the same parabola in
// a fraction of the steps; the explicit term at that step blows up.
TEST(ImplicitViscousTerm, ChannelReachesTheParabolaWithStepsBeyondTheExplicitLimit) {
  const double h = 1.0, dx = h / 40, nu = 0.1, g = 0.8;
  CaseSpec c = channel_case(h, dx, nu, g);
  c.time.end = 8.0;
  c.method.viscous_term = mlpgr::ViscousTerm::implicit_euler;
  const double explicit_limit = 0.25 * dx * dx / nu;  // the 2-D bound of explicit diffusion
  c.time.max_dt = 4 * explicit_limit;
  c.time.cfl = 0.5;  // the advective limit (dx / 2 at u_max = 1) stays above max_dt
  Simulation sim(c, Simulation::initial_state(c));
  int viscous_iterations = 0;
  double largest_dt = 0;
  while (sim.state().time < c.time.end - 1e-12) {
    const auto& rep = sim.step(c.time.end - sim.state().time);
    viscous_iterations = std::max(viscous_iterations, rep.viscous_iterations);
    largest_dt = std::max(largest_dt, rep.dt.chosen);
  }
  const auto& st = sim.state();
  const double umax = g * h * h / (8 * nu);
  double worst = 0;
  for (std::size_t i = 0; i < st.particles.size(); ++i) {
    if (st.particles.kind[i] != Kind::fluid) continue;
    const double y = st.particles.position[i].y();
    worst = std::max(worst, std::abs(st.particles.velocity[i].x() - g / (2 * nu) * y * (h - y)) / umax);
  }
  std::printf(
      "channel, implicit viscous term, dt = %.2e (4 x the explicit limit): t = %.2f in %lld steps, "
      "max |u - u_exact| / u_max = %.3e, at most %d BiCGSTAB iterations per step\n",
      largest_dt, st.time, static_cast<long long>(st.step), worst, viscous_iterations);
  EXPECT_LT(worst, 0.01);
  EXPECT_NEAR(largest_dt, c.time.max_dt, 1e-15);
  EXPECT_LE(st.step, 1281);  // 8 / dt; the explicit term at its default 0.125 dx^2 / nu takes 10240
  // The explicit term at the same step: amplification |1 - dt nu lambda| well above 1 for the
  // shortest modes, so the run stops (the blow-up check, or a non-finite value).
  CaseSpec e = channel_case(h, dx, nu, g);
  e.time.fixed_dt = c.time.max_dt;
  Simulation unstable(e, Simulation::initial_state(e));
  EXPECT_THROW(
      {
        for (int k = 0; k < 400; ++k) unstable.step();
      },
      mlpgr::NumericalError);
}

namespace {

CaseSpec taylor_green_case(double dx, double nu) {
  CaseSpec c;
  c.name = "taylor-green";
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(1, 1);
  c.domain.periodic_x = c.domain.periodic_y = true;
  c.boundaries = {BoundaryType::periodic, BoundaryType::periodic, BoundaryType::periodic, BoundaryType::periodic};
  c.spacing = dx;
  c.fluids.push_back({"fluid", 1.0, nu});
  fill_all(c);
  return c;
}

mlpgr::State taylor_green_state(const CaseSpec& c) {
  mlpgr::State s = Simulation::initial_state(c);
  const double k = 2 * std::numbers::pi;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    const Vec2 x = s.particles.position[i];
    s.particles.velocity[i] = Vec2(std::sin(k * x.x()) * std::cos(k * x.y()), -std::cos(k * x.x()) * std::sin(k * x.y()));
  }
  return s;
}

/// Runs the vortex of case c (viscosity nu) until its kinetic energy has halved. The measured rate is
/// minus the least-squares slope of ln E(t) over the steps; E ~ exp(-2 nu |k|^2 t), |k|^2 = 8 pi^2.
struct DecayRate {
  double measured = 0, exact = 0, end = 0;
  int steps = 0;
  [[nodiscard]] double error_percent() const { return 100 * (measured - exact) / exact; }
};

DecayRate taylor_green_decay(const CaseSpec& c, double nu) {
  Simulation sim(c, taylor_green_state(c));
  const double e0 = sim.diagnostics().kinetic_energy;
  double st = 0, se = 0, stt = 0, ste = 0;
  int m = 0;
  while (true) {
    const double e = sim.diagnostics().kinetic_energy;
    if (e < 0.5 * e0) break;
    const double t = sim.state().time, le = std::log(e);
    st += t;
    se += le;
    stt += t * t;
    ste += t * le;
    ++m;
    sim.step();
  }
  DecayRate r;
  r.measured = -(m * ste - st * se) / (m * stt - st * st);
  r.exact = 2 * nu * 2 * std::pow(2 * std::numbers::pi, 2);
  r.steps = m;
  r.end = sim.state().time;
  return r;
}

/// Runs taylor_green_decay, prints its figures after `label` and checks the rate within 3 % of the
/// exact one (issue 3's tolerance).
void expect_decay_rate_within_three_percent(const CaseSpec& c, double nu, const char* label) {
  const DecayRate r = taylor_green_decay(c, nu);
  std::printf("%s: decay rate %.5f, exact %.5f, error %.2f %% over %d steps to t = %.3f\n", label, r.measured,
              r.exact, r.error_percent(), r.steps, r.end);
  EXPECT_NEAR(r.measured, r.exact, 0.03 * r.exact);
}

}  // namespace

// 3 % on the decay rate at dx = L/64 up to half energy: issue 3's Taylor-Green verification.
// Remeshing every 20 steps (the public MLPG_R code remeshes every 30): without it the Lagrangian
// particles near the four stagnation points compress across the outflow lines and stretch along
// them (0.45 dx x 1.9 dx by t = 0.12, about 10:1 by the half-energy time 0.44), the stencils lose the
// stretched direction and the run diverges at t ~ 0.14 (measured; docs/method.md §6).
// The error is first order in time: measured 2.99 % (nodal centre, BiCGSTAB) and 2.91 % (MLS centre,
// UMFPACK) at the default viscous limit 0.125 dx^2/nu, 1.38 % at half of it, which is what runs here,
// so that the check does not sit on its tolerance. The nodal centre term (the default) keeps this
// doubly periodic system well conditioned for BiCGSTAB (5 iterations; the MLS centre needs UMFPACK).
TEST(TaylorGreen, KineticEnergyDecayRateWithinThreePercentAtRe100) {
  const double nu = 0.01;  // Re = U L / nu = 100 with U = L = 1
  CaseSpec c = taylor_green_case(1.0 / 64, nu);
  c.method.remesh_interval = 20;
  c.method.centre_term = mlpgr::CentreTerm::nodal;
  c.time.viscous_factor = 0.0625;
  expect_decay_rate_within_three_percent(c, nu, "Taylor-Green Re = 100, dx = 1/64");
}

// The implicit viscous term on the Taylor-Green vortex, at the step of the explicit test above
// (0.0625 dx^2 / nu): the decay rate within 3 % of the exact one. Measured +1.27 % (explicit
// +1.39 %): at this step the viscous term's own time error, lambda dt / 2 = 0.06 % of the rate with
// the other sign for backward Euler, is not the larger part of the error.
TEST(ImplicitViscousTerm, TaylorGreenDecayRateWithinThreePercent) {
  const double nu = 0.01;
  CaseSpec c = taylor_green_case(1.0 / 64, nu);
  c.method.remesh_interval = 20;
  c.method.viscous_term = mlpgr::ViscousTerm::implicit_euler;
  c.time.max_dt = 0.0625 * c.spacing * c.spacing / nu;
  expect_decay_rate_within_three_percent(c, nu, "Taylor-Green Re = 100, dx = 1/64, implicit viscous term");
}

// The area of a material region is invariant in an incompressible flow. The first-order position
// update x + dt u changes it by dt^2 int det(grad u) per step (the Jacobian of the map is
// 1 + dt div u + dt^2 det grad u); the second-order update (the default) by O(dt^4) in a linear
// field. The region: the outermost ring of lattice particles within 4.5 dx (max norm) of the
// Taylor-Green vortex centre (1/4, 1/4), no remeshing, 24 steps of dx / 8 (t ~ 0.09, before the
// stagnation points spoil the layout). For u = (sin kx cos ky, -cos kx sin ky) e^(-2 nu k^2 t),
// k = 2 pi, det grad u = k^2 (sin^2 kx sin^2 ky - cos^2 kx cos^2 ky) e^(-4 nu k^2 t), whose
// integral over the square of half-width a is k^2 4 a S e^(-4 nu k^2 t), S = sin(2 k a) / (2 k).
// Measured: first order +1.056e-2 against the predicted +1.041e-2, second order +3.0e-4 (+2.1e-3
// with twice the step, where RK2's error in the nonlinear field shows; -6.9e-4 with half the step:
// the rest is the spatial discretisation).
TEST(PositionUpdate, SecondOrderKeepsTheAreaOfAMaterialRegion) {
  const double nu = 0.01, dx = 1.0 / 32, k = 2 * std::numbers::pi;
  const Vec2 centre(0.25, 0.25);
  auto run = [&](mlpgr::PositionUpdate update, double& predicted) {
    CaseSpec c = taylor_green_case(dx, nu);
    c.method.position_update = update;
    c.time.cfl = 0.125;  // dt = dx / 8 at |u| = 1 (the viscous limit, 0.125 dx^2 / nu, is 3 times longer)
    Simulation sim(c, taylor_green_state(c));
    // The ring: the lattice particles at the largest max-norm distance a below 4.5 dx.
    const auto& p0 = sim.state().particles;
    double a = 0.0;
    for (std::size_t i = 0; i < p0.size(); ++i) {
      const Vec2 d = p0.position[i] - centre;
      const double r = std::max(std::abs(d.x()), std::abs(d.y()));
      if (p0.kind[i] == Kind::fluid && r < 4.5 * dx) a = std::max(a, r);
    }
    std::vector<std::int64_t> ids;
    std::vector<double> angle;
    for (std::size_t i = 0; i < p0.size(); ++i) {
      const Vec2 d = p0.position[i] - centre;
      if (p0.kind[i] != Kind::fluid || std::abs(std::max(std::abs(d.x()), std::abs(d.y())) - a) > 1e-9) continue;
      ids.push_back(p0.id[i]);
      angle.push_back(std::atan2(d.y(), d.x()));
    }
    std::vector<std::size_t> order(ids.size());
    for (std::size_t q = 0; q < order.size(); ++q) order[q] = q;
    std::sort(order.begin(), order.end(), [&](std::size_t l, std::size_t r) { return angle[l] < angle[r]; });
    const auto area = [&](const mlpgr::ParticleSet& p) {
      std::vector<Vec2> poly;
      for (std::size_t q : order) {
        for (std::size_t i = 0; i < p.size(); ++i) {
          if (p.id[i] == ids[q]) poly.push_back(p.position[i]);
        }
      }
      double twice = 0.0;
      for (std::size_t q = 0; q < poly.size(); ++q) {
        const Vec2& u = poly[q];
        const Vec2& v = poly[(q + 1) % poly.size()];
        twice += u.x() * v.y() - v.x() * u.y();
      }
      return 0.5 * twice;
    };
    const double a0 = area(sim.state().particles);
    EXPECT_NEAR(a0, 4 * a * a, 1e-12);
    const double integral = k * k * 4 * a * std::sin(2 * k * a) / (2 * k);
    predicted = 0.0;
    for (int s = 0; s < 24; ++s) {
      sim.step();
      const double dt = sim.state().dt;
      predicted += dt * dt * integral * std::exp(-4 * nu * k * k * sim.state().time) / (4 * a * a);
    }
    return (area(sim.state().particles) - a0) / a0;
  };
  double predicted = 0.0, unused = 0.0;
  const double first = run(mlpgr::PositionUpdate::first_order, predicted);
  const double second = run(mlpgr::PositionUpdate::second_order, unused);
  std::printf("material area change over 24 steps: first order %+.3e (dt^2 int det grad u: %+.3e), second order %+.3e\n",
              first, predicted, second);
  EXPECT_NEAR(first, predicted, 0.1 * predicted);
  EXPECT_LT(std::abs(second), 0.1 * predicted);
}

// Kernels gather, so 1 and 2 threads give the same bytes (issue 3, item 6).
TEST(Determinism, OneAndTwoThreadsGiveIdenticalBytes) {
  CaseSpec c = taylor_green_case(1.0 / 32, 0.01);
  auto run = [&](int threads) {
    omp_set_num_threads(threads);
    Simulation sim(c, taylor_green_state(c));
    for (int s = 0; s < 5; ++s) sim.step();
    return sim.state();
  };
  const auto a = run(1);
  const auto b = run(2);
  omp_set_num_threads(2);
  ASSERT_EQ(a.particles.size(), b.particles.size());
  const std::size_t n = a.particles.size();
  EXPECT_EQ(0, std::memcmp(a.particles.position.data(), b.particles.position.data(), n * sizeof(Vec2)));
  EXPECT_EQ(0, std::memcmp(a.particles.velocity.data(), b.particles.velocity.data(), n * sizeof(Vec2)));
  EXPECT_EQ(0, std::memcmp(a.particles.pressure.data(), b.particles.pressure.data(), n * sizeof(double)));
  EXPECT_EQ(a.time, b.time);
}

// A failed BiCGSTAB solve is never accepted silently (issue 3): with the fallback on, the step is
// solved by UMFPACK and reported; with it off, the step stops with a NumericalError. One BiCGSTAB
// iteration is not enough once the flow has started.
TEST(LinearSolve, FailedIterativeSolveFallsBackOrStops) {
  CaseSpec c = channel_case(1.0, 1.0 / 16, 0.1, 0.8);
  c.method.solver_max_iterations = 1;
  int fell_back = 0;
  {
    Simulation sim(c, Simulation::initial_state(c));
    for (int s = 0; s < 20; ++s) {
      const auto& r = sim.step();
      ASSERT_TRUE(r.solve.ok);
      if (r.solve.fell_back) {
        ++fell_back;
        EXPECT_NE(r.solve.message.find("solved with UMFPACK"), std::string::npos) << r.solve.message;
      }
    }
  }
  std::printf("coarse channel, 20 steps: %d solves fell back to UMFPACK\n", fell_back);
  ASSERT_GT(fell_back, 0);
  c.method.solver_fallback = false;
  Simulation sim(c, Simulation::initial_state(c));
  EXPECT_THROW(
      {
        for (int s = 0; s < 20; ++s) sim.step();
      },
      mlpgr::NumericalError);
}

// The solve is warm-started from the last step's pressure. In a tank at rest that pressure is the
// solution again (hydrostatic), so the guess must start the solve about where the last one ended:
// below 100 x its tolerance, where a cold start (x = 0) starts at 1. The stored pressures are at
// the output level (0 at the top wall) and the bordered system asks for a zero mean: without the
// shift to it every guess started at 8.0e2 here and took 23 iterations (1.3e4 on the Hysing
// bubble at dx = 1/80).
TEST(LinearSolve, WarmStartFromTheLastPressureStartsNearTheSolution) {
  CaseSpec c = closed_box(1.0, 1.0, 1.0 / 20);
  c.gravity = Vec2(0, -9.81);
  c.time.end = 1e9;
  c.method.solver_tolerance = 1e-8;
  Simulation sim(c, Simulation::initial_state(c));
  const auto first = sim.step();
  std::printf("hydrostatic tank, dx = 1/20: step 1 (cold) initial residual %.3e, %d iterations\n",
              first.solve.initial_residual, first.solve.iterations);
  EXPECT_NEAR(first.solve.initial_residual, 1.0, 1e-12);
  for (int s = 2; s <= 6; ++s) {
    const auto r = sim.step();
    std::printf("  step %d: initial residual %.3e, %d iterations\n", s, r.solve.initial_residual, r.solve.iterations);
    EXPECT_LT(r.solve.initial_residual, 100.0 * c.method.solver_tolerance);
    EXPECT_LT(r.solve.iterations, first.solve.iterations);
  }
}

namespace {

/// The initial state of c with the decaying vortex u = 0.1 (sin pi x cos pi y, -cos pi x sin pi y)
/// on its fluid particles (the closed box of the tests below).
mlpgr::State decaying_vortex(const CaseSpec& c) {
  mlpgr::State start = Simulation::initial_state(c);
  for (std::size_t i = 0; i < start.particles.size(); ++i) {
    if (start.particles.kind[i] != Kind::fluid) continue;
    const double x = M_PI * start.particles.position[i].x(), y = M_PI * start.particles.position[i].y();
    start.particles.velocity[i] = 0.1 * Vec2(std::sin(x) * std::cos(y), -std::cos(x) * std::sin(y));
  }
  return start;
}

bool same_bytes(const auto& u, const auto& v) {
  return u.size() == v.size() && std::memcmp(u.data(), v.data(), u.size() * sizeof(u[0])) == 0;
}

/// How far the flow of a is from that of ref, particle by particle: max |p_a - p_ref|, max |p_ref|,
/// max |u_a - u_ref|, max |u_ref|.
struct FlowGap {
  double dp = 0.0, pmax = 0.0, du = 0.0, umax = 0.0;
};
FlowGap flow_gap(const mlpgr::State& a, const mlpgr::State& ref) {
  FlowGap g;
  for (std::size_t i = 0; i < ref.particles.size(); ++i) {
    g.dp = std::max(g.dp, std::abs(a.particles.pressure[i] - ref.particles.pressure[i]));
    g.pmax = std::max(g.pmax, std::abs(ref.particles.pressure[i]));
    g.du = std::max(g.du, (a.particles.velocity[i] - ref.particles.velocity[i]).norm());
    g.umax = std::max(g.umax, ref.particles.velocity[i].norm());
  }
  return g;
}

/// The closed box of the warm-start tests: the decaying vortex at a tenth of its CFL step (the
/// particles move 0.025 dx per step), a hierarchy built in every step.
CaseSpec warm_start_box() {
  CaseSpec c = closed_box(1.0, 1.0, 1.0 / 24);
  c.time.end = 1e9;
  c.time.fixed_dt = 0.0104;
  c.method.preconditioner_reuse = 1;
  return c;
}

/// The flow of a is that of ref to the solver's tolerance: pressures within 1e-5, velocities within
/// 1e-6 of ref's largest values (printed after `label`).
void expect_same_flow_to_tolerance(const mlpgr::State& a, const mlpgr::State& ref, const char* label,
                                   double tolerance) {
  const auto [dp, pmax, du, umax] = flow_gap(a, ref);
  std::printf("%s: max |dp| / max |p| = %.2e, max |du| / max |u| = %.2e (solver tolerance %.0e)\n", label,
              dp / pmax, du / umax, tolerance);
  EXPECT_LT(dp, 1e-5 * pmax);
  EXPECT_LT(du, 1e-6 * umax);
}

/// A run resumed from a saved state ended where the uninterrupted one did, bit for bit.
void expect_same_continuation(const mlpgr::State& straight, const mlpgr::State& resumed) {
  EXPECT_TRUE(same_bytes(straight.particles.position, resumed.particles.position));
  EXPECT_TRUE(same_bytes(straight.particles.velocity, resumed.particles.velocity));
  EXPECT_TRUE(same_bytes(straight.nodal_pressure, resumed.nodal_pressure));
  EXPECT_TRUE(same_bytes(straight.nodal_pressure_previous, resumed.nodal_pressure_previous));
}

}  // namespace

// method.preconditioner_reuse (docs/method.md §3): steps that reuse a multigrid hierarchy give the
// flow of steps that build their own, to the solver's tolerance; and a run resumed from a state in
// the middle of a reuse window (as from a checkpoint) builds the same hierarchy again from
// State::preconditioner and continues bit for bit. A decaying vortex in a closed box, 9 steps.
TEST(PreconditionerReuse, ResumedMidWindowContinuesBitForBitAndMatchesRebuilding) {
  CaseSpec c = closed_box(1.0, 1.0, 1.0 / 24);
  c.time.end = 1e9;
  c.method.preconditioner_reuse = 5;
  const mlpgr::State start = decaying_vortex(c);
  Simulation a(c, start);
  mlpgr::State mid;
  int reused = 0;
  for (int s = 1; s <= 9; ++s) {
    const mlpgr::SolveReport& r = a.step().solve;
    std::printf("  step %d: %d iterations%s\n", s, r.iterations, r.hierarchy_built ? ", hierarchy built" : "");
    reused += r.hierarchy_built ? 0 : 1;
    if (s == 2) mid = a.state();
  }
  // Built in step 1 (21 iterations) and kept: step 2 took 24, 3 extra, fewer than the 6 a build is
  // counted as (kSetupIterations, engine/src/simulation.cpp); step 3's 29 retires it, as the
  // mean cost per solve would grow. This flow moves the particles 0.25 dx a step, so windows are
  // short; the bubble's run 4 to 5 steps (docs/method.md §3).
  EXPECT_GE(reused, 3);
  ASSERT_FALSE(mid.preconditioner.empty());
  EXPECT_EQ(mid.preconditioner.step, 1);
  EXPECT_EQ(mid.preconditioner.uses, 1);

  Simulation b(c, mid);
  for (int s = 3; s <= 9; ++s) b.step();
  EXPECT_TRUE(same_bytes(a.state().particles.position, b.state().particles.position));
  EXPECT_TRUE(same_bytes(a.state().particles.velocity, b.state().particles.velocity));
  EXPECT_TRUE(same_bytes(a.state().particles.pressure, b.state().particles.pressure));
  EXPECT_TRUE(same_bytes(a.state().nodal_pressure, b.state().nodal_pressure));

  CaseSpec every = c;
  every.method.preconditioner_reuse = 1;
  Simulation r(every, start);
  for (int s = 1; s <= 9; ++s) EXPECT_TRUE(r.step().solve.hierarchy_built);
  EXPECT_TRUE(r.state().preconditioner.empty());
  expect_same_flow_to_tolerance(a.state(), r.state(),
                                "vortex box, 9 steps: reusing against rebuilding the hierarchy",
                                c.method.solver_tolerance);
}

// method.pressure_extrapolation (docs/method.md §3): the solve starts from 2 p^n - p^{n-1}, which
// misses the new pressure by O(dt^2) where p^n misses it by O(dt). The decaying vortex of the test
// above, 16 steps, a hierarchy built in every step (so only the start differs), at a tenth of the
// CFL limit's step (the particles move 0.025 dx per step; the bubble's 0.05 at dx = 1/80): once
// the start-up has passed (step 6 on) the extrapolated start has less than half the initial
// residual, the solves take no more iterations, the flow is the same to the solver's tolerance,
// and a run resumed from a state that holds p^{n-1} (as a checkpoint does) continues bit for bit.
// (At the CFL limit this flow's pressure changes so much per step that p^n starts at twice the
// residual of x = 0 and 2 p^n - p^{n-1} at 0.3 to 0.8 of it, in as many iterations: a warm start
// pays where the step is small against the flow's time scale, as the capillary limit makes it.)
TEST(PressureExtrapolation, FewerIterationsSameFlowAndResumesBitForBit) {
  CaseSpec c = warm_start_box();
  const mlpgr::State start = decaying_vortex(c);
  CaseSpec plain = c;
  plain.method.pressure_extrapolation = false;
  Simulation on(c, start), off(plain, start);
  mlpgr::State mid;
  int it_on = 0, it_off = 0;
  for (int s = 1; s <= 16; ++s) {
    const mlpgr::SolveReport a = on.step().solve, b = off.step().solve;
    std::printf("  step %d: %d iterations from 2 p^n - p^(n-1) (initial residual %.2e), %d from p^n (%.2e)\n", s,
                a.iterations, a.initial_residual, b.iterations, b.initial_residual);
    if (s <= 2) {
      EXPECT_EQ(a.iterations, b.iterations);  // no p^{n-1} yet: the same start
    }
    if (s >= 6) {
      EXPECT_LT(a.initial_residual, 0.5 * b.initial_residual) << "step " << s;
      it_on += a.iterations;
      it_off += b.iterations;
    }
    if (s == 4) mid = on.state();
  }
  std::printf("vortex box, steps 6 to 16: %d iterations extrapolated, %d from p^n\n", it_on, it_off);
  EXPECT_LE(it_on, it_off);
  EXPECT_TRUE(off.state().nodal_pressure_previous.empty());
  ASSERT_EQ(mid.nodal_pressure_previous.size(), mid.particles.size());

  expect_same_flow_to_tolerance(on.state(), off.state(), "extrapolated against plain warm start",
                                c.method.solver_tolerance);

  Simulation resumed(c, mid);
  for (int s = 5; s <= 16; ++s) resumed.step();
  expect_same_continuation(on.state(), resumed.state());
}

// The same through remeshings (every 4 steps here): a remeshing carries the last increment
// p^n - p^{n-1} onto the new particles (State::pressure_interpolated), so the first solve after it
// still starts from the extrapolation, and the one after that from the carried increment again
// (p^{n+1} - p^n would hold the interpolation's error): there the start has less than 0.7 of the
// plain start's residual (measured 0.44 to 0.6). The first solve after a remeshing starts from a
// larger residual than the plain one in this box (0.62 against 0.56) in about as many iterations;
// on the bubble at dx = 1/80 it takes fewer (9.27 against 10.82 per such step, to t = 0.6). Over
// the run no more iterations than from p^n, the flow the same to the solver's tolerance, and a run
// resumed from the state right after a remeshing (as a checkpoint holds it, with the flag)
// continues bit for bit.
TEST(PressureExtrapolation, GoesThroughRemeshingsAndResumesBitForBit) {
  CaseSpec c = warm_start_box();
  c.method.remesh_interval = 4;
  const mlpgr::State start = decaying_vortex(c);
  CaseSpec plain = c;
  plain.method.pressure_extrapolation = false;
  Simulation on(c, start), off(plain, start);
  mlpgr::State after_remesh;
  int it_on = 0, it_off = 0;
  for (int s = 1; s <= 16; ++s) {
    const mlpgr::SolveReport a = on.step().solve, b = off.step().solve;
    const bool first = s > 4 && s % 4 == 1, second = s > 4 && s % 4 == 2;
    std::printf("  step %d: %d iterations extrapolated (initial residual %.2e), %d from p^n (%.2e)%s\n", s,
                a.iterations, a.initial_residual, b.iterations, b.initial_residual,
                first ? ", first after a remeshing" : second ? ", second after a remeshing" : "");
    if (second) {
      EXPECT_LT(a.initial_residual, 0.7 * b.initial_residual) << "step " << s;
    }
    if (s > 4) {
      it_on += a.iterations;
      it_off += b.iterations;
    }
    if (s % 4 == 0) {
      EXPECT_TRUE(on.state().pressure_interpolated) << "step " << s;
      EXPECT_EQ(on.state().nodal_pressure_previous.size(), on.state().particles.size());
    } else {
      EXPECT_FALSE(on.state().pressure_interpolated) << "step " << s;
    }
    if (s == 8) after_remesh = on.state();
  }
  std::printf("vortex box through remeshings, steps 5 to 16: %d iterations extrapolated, %d from p^n\n", it_on, it_off);
  EXPECT_LE(it_on, it_off);
  expect_same_flow_to_tolerance(on.state(), off.state(),
                                "through remeshings, extrapolated against plain warm start",
                                c.method.solver_tolerance);

  Simulation resumed(c, after_remesh);
  for (int s = 9; s <= 16; ++s) resumed.step();
  expect_same_continuation(on.state(), resumed.state());
}

// A blown-up flow stops with a NumericalError naming the speed instead of crawling on with dt -> 0.
TEST(BlowUp, StopsWhenTheAdvectiveStepCollapses) {
  CaseSpec c = closed_box(1.0, 1.0, 1.0 / 20);
  c.gravity = Vec2(0, -9.81);
  auto st = Simulation::initial_state(c);
  for (std::size_t i = 0; i < st.particles.size(); ++i) {
    if (st.particles.kind[i] == Kind::fluid) {
      st.particles.velocity[i] = Vec2(1e9, 0.0);  // dt_adv = 1.25e-11 against 0.0178 (gravity)
      break;
    }
  }
  Simulation sim(c, st);
  try {
    sim.step();
    ADD_FAILURE() << "expected a NumericalError";
  } catch (const mlpgr::NumericalError& e) {
    EXPECT_NE(std::string(e.what()).find("blown up"), std::string::npos) << e.what();
  }
  EXPECT_EQ(sim.state().step, 0);  // not advanced
}
