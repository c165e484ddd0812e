#pragma once
/// Everything the next step reads, and nothing else: what a checkpoint holds (../shared/style.md).
#include <cstdint>
#include <vector>

#include "mlpgr/particles.hpp"

namespace mlpgr {

struct State {
  ParticleSet particles;
  double time = 0.0;
  std::int64_t step = 0;
  double dt = 0.0;  ///< the last step's dt (0 before the first step)
  /// F_u = (u^{n+1} - u^n) / dt of the last step, per particle: the lagged acceleration of the
  /// interface term F_r' (seed Eqs. 20-21, method-notes §5.3).
  std::vector<Vec2> acceleration;
  /// The last pressure solution as MLS nodal parameters, per particle (own phase): the warm start
  /// of the iterative solver.
  std::vector<double> nodal_pressure;
  /// The same for the other phase at interface particles (0 elsewhere).
  std::vector<double> nodal_pressure_other;

  /// Throws InputError when the per-particle vectors do not match the particle count.
  void check_consistent() const;
};

}  // namespace mlpgr
