#pragma once
// The benchmark case of bench/step.cpp and bench/solve.cpp (described in bench/step.cpp): the walled
// unit box with the Taylor-Green vortex, about N fluid particles.
#include <cmath>
#include <cstdint>

#include "mlpgr/case.hpp"

namespace bench {

/// Default steps from t = 0 before anything is timed: the warm start is then a converged pressure.
constexpr int kWarmupSteps = 3;

inline mlpgr::CaseSpec vortex_box(std::int64_t target_fluid_particles) {
  using mlpgr::Vec2;
  const auto side = static_cast<int>(std::llround(std::sqrt(static_cast<double>(target_fluid_particles))));
  mlpgr::CaseSpec c;
  c.name = "bench-vortex-box";
  c.domain.min = Vec2(0, 0);
  c.domain.max = Vec2(1, 1);
  c.spacing = 1.0 / (side + 1);
  c.gravity = Vec2(0, -9.81);
  c.fluids.push_back({"fluid", 1.0, 1e-3});
  mlpgr::FillEntry e;
  e.fluid = 0;
  e.region = mlpgr::BoxRegion{c.domain.min, c.domain.max};
  e.taylor_green = mlpgr::TaylorGreenVelocity{1.0, 2.0, Vec2(0, 0)};  // k = pi
  c.fill.push_back(e);
  c.time.end = 1e9;
  return c;
}

}  // namespace bench
