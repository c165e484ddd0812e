// Two-phase remeshing onto a layout conforming to the interface (remeshing.hpp, remesh_interface).
// Checked against what the construction promises, worked out independently of the code: the new
// interface row lies on the old interface curve and is evenly spaced, no two particles come closer
// than the conforming layout allows, the enclosed phase keeps its volume, quadratic fields are
// interpolated exactly (quadratic MLS reproduces them), walls and dummies are untouched; a flat
// interface between walls on the lattice is a fixed point, and an interface that wraps around a
// periodic axis leaves the state unchanged.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "mlpgr/case.hpp"
#include "mlpgr/interface.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/remeshing.hpp"
#include "mlpgr/simulation.hpp"

namespace {

using mlpgr::BoundaryType;
using mlpgr::CaseSpec;
using mlpgr::Kind;
using mlpgr::Vec2;

constexpr double kRadius = 0.25;
const Vec2 kCentre(0.5, 0.5);

CaseSpec bubble_case(double dx) {
  CaseSpec spec;
  spec.name = "remesh-test";
  spec.domain.min = Vec2(0.0, 0.0);
  spec.domain.max = Vec2(1.0, 1.0);
  spec.boundaries = {BoundaryType::no_slip, BoundaryType::no_slip, BoundaryType::no_slip, BoundaryType::no_slip};
  spec.fluids = {{"gas", 1.0, 0.1}, {"liquid", 10.0, 1.0}};  // the liquid (1) carries the interface row
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::CircleRegion{kCentre, kRadius}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::conforming;
  spec.spacing = dx;
  return spec;
}

// Quadratic fields: u, the lagged acceleration, and a pressure per phase (gas, liquid).
Vec2 velocity_field(const Vec2& x) { return {0.3 + 0.2 * x.y() * x.y() - 0.1 * x.x(), -0.4 * x.x() * x.y() + 0.1}; }
Vec2 acceleration_field(const Vec2& x) { return {x.x() * x.y(), 1.0 - x.x() * x.x()}; }
double pressure_field(const Vec2& x, int phase) {
  return phase == 0 ? 1.0 + 2.0 * x.y() + x.x() * x.x() : 3.0 - x.y() + 0.5 * x.x() * x.y();
}

// The interface flags and normals as the simulation computes them.
void identify(mlpgr::ParticleSet& p, const CaseSpec& spec, mlpgr::InterfaceGeometry& geometry) {
  const double dx = spec.spacing;
  const auto nb = mlpgr::find_neighbours(p.position, spec.domain, 3.0 * dx);
  mlpgr::identify_interface(p, spec.domain, nb, spec.fluids, dx, spec.method.interface_radius * dx,
                            spec.method.interface_threshold, mlpgr::interface_layer_phase(spec.fluids));
  geometry = mlpgr::interface_geometry(p, spec.domain, nb, spec.method.curvature_radius * dx);
}

// remesh_interface with the flags and normals the simulation would pass (layer phase 1, the liquid).
mlpgr::InterfaceRemeshReport remesh_as_simulated(mlpgr::State& state, const CaseSpec& spec) {
  mlpgr::ParticleSet flagged = state.particles;
  mlpgr::InterfaceGeometry geometry;
  identify(flagged, spec, geometry);
  return mlpgr::remesh_interface(state, spec, flagged, geometry.normal, 1);
}

// A state with the fields set and the fluid particles disordered the way a flow leaves them: the
// interface row bunched along the circle (tangential moves up to 0.3 dx), the rest jittered.
mlpgr::State disordered_state(const CaseSpec& spec) {
  mlpgr::State s = mlpgr::Simulation::initial_state(spec);
  mlpgr::ParticleSet& p = s.particles;
  const double dx = spec.spacing;
  std::uint64_t seed = 12345;
  const auto uniform = [&]() {  // [-1, 1), a fixed LCG so the test is the same everywhere
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(seed >> 11) / static_cast<double>(1ULL << 52) - 1.0;
  };
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    const Vec2 d = p.position[i] - kCentre;
    const double r = d.norm();
    if (std::abs(r - kRadius) < 1e-9) {
      const double angle = std::atan2(d.y(), d.x()) + 0.3 * dx * uniform() / kRadius;
      p.position[i] = kCentre + kRadius * Vec2(std::cos(angle), std::sin(angle));
    } else if (std::abs(r - kRadius) > 1.5 * dx) {
      p.position[i] += 0.15 * dx * Vec2(uniform(), uniform());
    }
  }
  mlpgr::InterfaceGeometry geometry;
  identify(p, spec, geometry);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const int own = p.phase[i];
    p.velocity[i] = velocity_field(p.position[i]);
    s.acceleration[i] = acceleration_field(p.position[i]);
    p.pressure[i] = pressure_field(p.position[i], own);
    s.nodal_pressure[i] = 2.0 * p.pressure[i];
    const bool two = p.kind[i] == Kind::fluid && p.is_interface(i);
    p.pressure_other[i] = two ? pressure_field(p.position[i], 1 - own) : 0.0;
    s.nodal_pressure_other[i] = 2.0 * p.pressure_other[i];
  }
  return s;
}

TEST(RemeshInterface, ConformingRingsOnTheInterfaceWithExactQuadraticFields) {
  const double dx = 1.0 / 40.0;
  const CaseSpec spec = bubble_case(dx);
  mlpgr::State state = disordered_state(spec);
  const mlpgr::State before = state;
  const auto rep = remesh_as_simulated(state, spec);
  ASSERT_TRUE(rep.done) << rep.skipped;
  EXPECT_EQ(rep.curves, 1);
  const mlpgr::ParticleSet& p = state.particles;
  ASSERT_NO_THROW(state.check_consistent());

  // Walls and dummies: the same particles in the same order, after the new fluid particles.
  std::vector<std::size_t> old_walls, new_walls;
  std::int64_t fluid_before = 0, gas_before = 0, gas_after = 0;
  for (std::size_t i = 0; i < before.particles.size(); ++i) {
    if (before.particles.kind[i] != Kind::fluid) old_walls.push_back(i);
    if (before.particles.kind[i] == Kind::fluid) ++fluid_before;
    if (before.particles.kind[i] == Kind::fluid && before.particles.phase[i] == 0) ++gas_before;
  }
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) new_walls.push_back(i);
    if (p.kind[i] == Kind::fluid && p.phase[i] == 0) ++gas_after;
  }
  ASSERT_EQ(old_walls.size(), new_walls.size());
  EXPECT_EQ(new_walls.front(), static_cast<std::size_t>(rep.fluid_after));
  for (std::size_t k = 0; k < old_walls.size(); ++k) {
    EXPECT_EQ(p.id[new_walls[k]], before.particles.id[old_walls[k]]);
    EXPECT_EQ(p.position[new_walls[k]], before.particles.position[old_walls[k]]);
  }
  EXPECT_EQ(rep.fluid_before, fluid_before);
  // The gas keeps its volume: the same particle count within a few (the rings are rebuilt at
  // round(length / dx) points each).
  EXPECT_NEAR(static_cast<double>(gas_after), static_cast<double>(gas_before), 4.0);

  // The new interface row: on the circle, evenly spaced around it.
  std::vector<double> angles;
  double worst_radius = 0.0, min_gap = 1e300;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      if (p.kind[j] == Kind::fluid) min_gap = std::min(min_gap, (p.position[i] - p.position[j]).norm());
    }
    if (!p.is_interface(i)) continue;
    const Vec2 d = p.position[i] - kCentre;
    worst_radius = std::max(worst_radius, std::abs(d.norm() - kRadius));
    angles.push_back(std::atan2(d.y(), d.x()));
  }
  std::sort(angles.begin(), angles.end());
  ASSERT_GE(angles.size(), 60u);
  double worst_gap = 0.0;
  for (std::size_t k = 0; k < angles.size(); ++k) {
    const double next = k + 1 < angles.size() ? angles[k + 1] : angles.front() + 2.0 * std::numbers::pi;
    worst_gap = std::max(worst_gap, std::abs(kRadius * (next - angles[k]) / dx - 1.0));
  }
  std::printf("interface row: %zu particles (2 pi R / dx = %.1f), |r - R| <= %.4f dx, spacing within %.3f dx of dx; "
              "closest fluid pair %.3f dx; gas %lld -> %lld particles\n",
              angles.size(), 2.0 * std::numbers::pi * kRadius / dx, worst_radius / dx, worst_gap, min_gap / dx,
              static_cast<long long>(gas_before), static_cast<long long>(gas_after));
  EXPECT_NEAR(static_cast<double>(angles.size()), 2.0 * std::numbers::pi * kRadius / dx, 1.0);
  // The smoothed curve through the bunched row: the row was on the circle, so the fit's error only.
  EXPECT_LT(worst_radius, 0.02 * dx);
  EXPECT_LT(worst_gap, 0.05);
  // The conforming layout's bound where the rings meet the lattice (case_builder tests: > 0.45 dx).
  EXPECT_GT(min_gap, 0.45 * dx);

  // Fields: quadratic, so reproduced to rounding by quadratic MLS from the phase's own particles
  // and the interface row (which has both pressures).
  double worst_u = 0.0, worst_p = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::fluid) continue;
    const Vec2& x = p.position[i];
    worst_u = std::max(worst_u, (p.velocity[i] - velocity_field(x)).norm());
    worst_u = std::max(worst_u, (state.acceleration[i] - acceleration_field(x)).norm());
    worst_p = std::max(worst_p, std::abs(p.pressure[i] - pressure_field(x, p.phase[i])));
    worst_p = std::max(worst_p, std::abs(state.nodal_pressure[i] - 2.0 * pressure_field(x, p.phase[i])));
    if (p.is_interface(i)) {
      worst_p = std::max(worst_p, std::abs(p.pressure_other[i] - pressure_field(x, 1 - p.phase[i])));
    } else {
      EXPECT_EQ(p.pressure_other[i], 0.0);
    }
  }
  std::printf("interpolation errors: velocity/acceleration %.2e, pressures %.2e\n", worst_u, worst_p);
  EXPECT_LT(worst_u, 1e-9);
  EXPECT_LT(worst_p, 1e-9);
}

// The pressure history of the extrapolated warm start (State::nodal_pressure_previous) goes through
// the remeshing as its increment d = nodal_pressure - nodal_pressure_previous, interpolated like the
// pressures: with one quadratic d for both phases (an other-phase donor lends its own increment),
// the new particles get it to rounding, the walls keep theirs, and the state says that its
// pressures are interpolated. Without a history there is none afterwards either.
TEST(RemeshInterface, CarriesThePressureIncrementOfTheWarmStart) {
  const double dx = 1.0 / 40.0;
  const CaseSpec spec = bubble_case(dx);
  const auto increment = [](const Vec2& x) { return 0.2 - 0.3 * x.x() + 0.5 * x.y() * x.y() + 0.1 * x.x() * x.y(); };
  mlpgr::State plain = disordered_state(spec);
  mlpgr::State state = plain;
  const std::size_t n = state.particles.size();
  state.nodal_pressure_previous.resize(n);
  for (std::size_t i = 0; i < n; ++i)
    state.nodal_pressure_previous[i] = state.nodal_pressure[i] - increment(state.particles.position[i]);
  const mlpgr::State before = state;
  ASSERT_TRUE(remesh_as_simulated(state, spec).done);
  ASSERT_TRUE(remesh_as_simulated(plain, spec).done);
  EXPECT_TRUE(state.pressure_interpolated);
  EXPECT_FALSE(plain.pressure_interpolated);
  EXPECT_TRUE(plain.nodal_pressure_previous.empty());
  const mlpgr::ParticleSet& p = state.particles;
  ASSERT_EQ(state.nodal_pressure_previous.size(), p.size());
  std::vector<std::size_t> old_walls;  // in their order, which the remeshing keeps
  for (std::size_t i = 0; i < before.particles.size(); ++i)
    if (before.particles.kind[i] != Kind::fluid) old_walls.push_back(i);
  double worst = 0.0;
  std::size_t fluid = 0, walls = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double d = state.nodal_pressure[i] - state.nodal_pressure_previous[i];
    if (p.kind[i] == Kind::fluid) {
      worst = std::max(worst, std::abs(d - increment(p.position[i])));
      ++fluid;
    } else {
      ASSERT_LT(walls, old_walls.size());
      EXPECT_EQ(state.nodal_pressure_previous[i], before.nodal_pressure_previous[old_walls[walls]]);
      ++walls;
    }
  }
  std::printf("carried increment: %zu fluid particles, worst error %.2e; %zu walls and dummies kept\n", fluid, worst,
              walls);
  EXPECT_LT(worst, 1e-9);
  EXPECT_GT(walls, 0u);
}

// A flat layer between the side walls of a closed box, on the lattice: an open interface, from wall
// to wall. The remeshed layout of a straight interface on lattice rows is that lattice again (rows
// at the interface row's height + k dx, points at k dx from the left wall), so the remeshing must
// give back the same positions and phases, with the fields interpolated exactly.
TEST(RemeshInterface, AFlatLayerBetweenWallsIsAFixedPoint) {
  const double dx = 1.0 / 20.0;
  CaseSpec spec = bubble_case(dx);
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::BoxRegion{Vec2(0.0, 0.5), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::lattice;
  mlpgr::State state = mlpgr::Simulation::initial_state(spec);
  mlpgr::ParticleSet& p0 = state.particles;
  for (std::size_t i = 0; i < p0.size(); ++i) {
    p0.velocity[i] = velocity_field(p0.position[i]);
    p0.pressure[i] = pressure_field(p0.position[i], p0.phase[i]);
    p0.pressure_other[i] = p0.is_interface(i) ? pressure_field(p0.position[i], 1 - p0.phase[i]) : 0.0;
  }
  const mlpgr::State before = state;
  const auto rep = remesh_as_simulated(state, spec);
  ASSERT_TRUE(rep.done) << rep.skipped;
  EXPECT_EQ(rep.curves, 1);
  const mlpgr::ParticleSet& p = state.particles;
  ASSERT_EQ(rep.fluid_after, rep.fluid_before);
  // Every old fluid particle has a new one at its place, of its phase.
  int matched = 0;
  double worst_u = 0.0;
  for (std::size_t i = 0; i < before.particles.size(); ++i) {
    if (before.particles.kind[i] != Kind::fluid) continue;
    for (std::size_t j = 0; j < p.size(); ++j) {
      if (p.kind[j] != Kind::fluid || (p.position[j] - before.particles.position[i]).norm() > 1e-9 * dx) continue;
      ++matched;
      EXPECT_EQ(p.phase[j], before.particles.phase[i]) << "at (" << p.position[j].x() << ", " << p.position[j].y() << ")";
      EXPECT_EQ(p.is_interface(j), before.particles.is_interface(i));
      worst_u = std::max(worst_u, (p.velocity[j] - velocity_field(p.position[j])).norm());
      worst_u = std::max(worst_u, std::abs(p.pressure[j] - pressure_field(p.position[j], p.phase[j])));
      break;
    }
  }
  EXPECT_EQ(matched, rep.fluid_before);
  EXPECT_LT(worst_u, 1e-9);
}

// A bubble within 3 dx of the bottom wall is found from the wall as well (its lowest interface
// particles qualify as the start of an open curve); its chain comes back to its start, so it is a
// closed curve, and the gas keeps its particle count.
TEST(RemeshInterface, ABubbleBesideAWallIsAClosedCurve) {
  const double dx = 1.0 / 40.0;
  CaseSpec spec = bubble_case(dx);
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::CircleRegion{Vec2(0.5, 0.19), 0.12}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::lattice;
  mlpgr::State state = mlpgr::Simulation::initial_state(spec);
  std::int64_t gas_before = 0, gas_after = 0;
  double lowest = 1.0;
  for (std::size_t i = 0; i < state.particles.size(); ++i) {
    if (state.particles.kind[i] != Kind::fluid) continue;
    if (state.particles.phase[i] == 0) ++gas_before;
    if (state.particles.is_interface(i)) lowest = std::min(lowest, state.particles.position[i].y());
  }
  ASSERT_LT(lowest, 3.0 * dx);  // the case is what the test is about
  const auto rep = remesh_as_simulated(state, spec);
  ASSERT_TRUE(rep.done) << rep.skipped;
  EXPECT_EQ(rep.curves, 1);
  for (std::size_t i = 0; i < state.particles.size(); ++i) {
    if (state.particles.kind[i] == Kind::fluid && state.particles.phase[i] == 0) ++gas_after;
  }
  std::printf("gas particles %lld -> %lld\n", static_cast<long long>(gas_before), static_cast<long long>(gas_after));
  // The lattice staircase is smoothed: within the rings' count error of the disc.
  EXPECT_NEAR(static_cast<double>(gas_after), static_cast<double>(gas_before), 0.05 * static_cast<double>(gas_before));
}

// The capillary wave's interface wraps around the periodic axis: it is left alone.
TEST(RemeshInterface, AnInterfaceAroundAPeriodicAxisLeavesTheStateAlone) {
  const double dx = 1.0 / 20.0;
  CaseSpec spec = bubble_case(dx);
  spec.boundaries = {BoundaryType::periodic, BoundaryType::periodic, BoundaryType::slip, BoundaryType::slip};
  spec.domain.periodic_x = true;
  spec.fill = {{1, mlpgr::BoxRegion{Vec2(0.0, 0.0), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt},
               {0, mlpgr::BoxRegion{Vec2(0.0, 0.5), Vec2(1.0, 1.0)}, Vec2(0.0, 0.0), std::nullopt}};
  spec.layout = mlpgr::ParticleLayout::lattice;
  mlpgr::State state = mlpgr::Simulation::initial_state(spec);
  const mlpgr::State before = state;
  const auto rep = remesh_as_simulated(state, spec);
  EXPECT_FALSE(rep.done);
  EXPECT_NE(rep.skipped.find("wraps around a periodic axis"), std::string::npos) << rep.skipped;
  EXPECT_EQ(state.particles.position, before.particles.position);
  EXPECT_EQ(state.particles.id, before.particles.id);
}

}  // namespace
