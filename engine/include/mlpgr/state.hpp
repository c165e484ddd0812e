#pragma once
/// Everything the next step reads, and nothing else: what a checkpoint holds (../shared/style.md).
#include <cstdint>
#include <vector>

#include "mlpgr/linear_solver.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

/// What the pressure solve's multigrid hierarchy was last built from, when steps reuse it
/// (method.preconditioner_reuse > 1), and what it was last remapped onto (AmgHierarchy::remap): a
/// resumed run builds the same hierarchy again from it, so it continues bit for bit. Empty (matrix
/// with 0 rows) when none is kept: the next solve builds one.
struct PreconditionerSource {
  SparseMatrix matrix;  ///< the equilibrated pressure matrix it was built from
  /// Per unknown of the system it serves now: 2 x particle index + phase (the border: none). With
  /// method.preconditioner_remap a remeshing clears it (the particles are new), so the next solve
  /// remaps the hierarchy; without, a remeshing drops the whole source.
  std::vector<std::int64_t> layout;
  std::int64_t step = -1;  ///< the step (State::step after it) whose solve built it
  int iterations = 0;      ///< GMRES iterations of that solve
  int uses = 0;            ///< solves it has served since (without being built again)
  int extra = 0;           ///< their iterations beyond `iterations`, summed
  /// Per unknown of `matrix`: its phase and its particle's position at the build, where a remap
  /// looks for the origins of other unknowns. Empty in checkpoints of earlier versions (the
  /// hierarchy is then built again instead of remapped).
  std::vector<std::uint8_t> build_phase;
  std::vector<Vec2> build_position;
  /// Remapped at step remap_step (-1: never) onto remap_matrix (equilibrated) with remap_origin.
  std::int64_t remap_step = -1;
  SparseMatrix remap_matrix;
  std::vector<std::int64_t> remap_origin;
  [[nodiscard]] bool empty() const { return matrix.rows() == 0; }
  [[nodiscard]] bool can_remap() const {
    return !build_phase.empty() && build_phase.size() == build_position.size();
  }
};

struct State {
  ParticleSet particles;
  double time = 0.0;
  std::int64_t step = 0;
  double dt = 0.0;  ///< the last step's dt (0 before the first step)
  /// Sum over the steps since the last remeshing (or the start) of the largest fluid-particle
  /// displacement of each step, in length units: bounds how far any particle has moved since
  /// (method.remesh_travel; 0 when that is off).
  double remesh_travel = 0.0;
  /// F_u = (u^{n+1} - u^n) / dt of the last step, per particle: the lagged acceleration of the
  /// interface term F_r' (seed Eqs. 20-21, method-notes §5.3).
  std::vector<Vec2> acceleration;
  /// q = (u^{n+1} - u^n) / dt - nu lap v of the last step, per particle (fluid; 0 elsewhere): the
  /// part of F_u that is not the viscous diffusion, i.e. g - grad p / rho plus, at interface
  /// particles, the tangential-stress balance's change. Kept only with method.viscous_term =
  /// implicit, whose prediction v of u^{n+1} takes it (docs/method.md §1); empty otherwise and
  /// before the first step.
  std::vector<Vec2> pressure_acceleration;
  /// The last pressure solution as MLS nodal parameters, per particle (own phase): the warm start
  /// of the iterative solver.
  std::vector<double> nodal_pressure;
  /// The same for the other phase at interface particles (0 elsewhere).
  std::vector<double> nodal_pressure_other;
  /// nodal_pressure of the step before the last (own phase, per particle), for the extrapolated
  /// warm start (method.pressure_extrapolation). Empty when there is none: in the first
  /// two steps, with the extrapolation off. A remeshing interpolates the increment
  /// nodal_pressure - nodal_pressure_previous onto the new particles and keeps it.
  std::vector<double> nodal_pressure_previous;
  /// nodal_pressure and nodal_pressure_previous come from a remeshing's interpolation, not from a
  /// solve: the next solve keeps their increment for the step after it (Simulation::step).
  bool pressure_interpolated = false;
  PreconditionerSource preconditioner;

  /// Throws InputError when the per-particle vectors do not match the particle count.
  void check_consistent() const;
};

}  // namespace mlpgr
