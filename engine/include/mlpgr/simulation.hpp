#pragma once
/// The time stepper: the projection method of seed Eqs. (3)-(6) with the MLPG_R pressure equation,
/// driven one step at a time by the runner (or a test). Constructed from plain structs; reads and
/// writes only its State (plus geometry derived once from the fixed wall particles).
#include <limits>
#include <string>
#include <vector>

#include "mlpgr/boundaries.hpp"
#include "mlpgr/case.hpp"
#include "mlpgr/linear_solver.hpp"
#include "mlpgr/mls.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/state.hpp"
#include "mlpgr/time_step.hpp"

namespace mlpgr {

/// Wall-clock seconds spent in each part of the last step.
/// Wall-clock seconds of the parts of one step. `mls` is the MLS shape functions and
/// least-squares stencils of the pressure rows (the MLS share of the assembly loop); `assembly`
/// the rest of building the pressure system.
struct StepTimings {
  double neighbours = 0, interface = 0, viscous = 0, mls = 0, assembly = 0, solve = 0, correction = 0, total = 0;
};

struct StepReport {
  TimeStepLimits dt;
  SolveReport solve;
  StepTimings timings;
  std::int64_t unknowns = 0;
  /// PPE rows whose MLS fell back from the quadratic basis, and contact-line wall rows that took
  /// the weighted mean of their neighbours instead of the Neumann condition.
  std::int64_t rows_with_fallback = 0;
  std::int64_t interface_particles = 0;  ///< fluid particles with two pressures this step
  /// Interface one-sided velocity stencils that were singular and used both phases instead.
  std::int64_t one_sided_fallbacks = 0;
  /// Interface particles where tangential-stress continuity could not be imposed (kept the diffused u*).
  std::int64_t tangential_fallbacks = 0;
  std::int64_t failed_curvature_fits = 0;  ///< interface particles whose curve fit failed (kappa = 0)
  /// Two-phase remeshing (method.remesh_interval or remesh_travel, remesh_interface): 1 when this
  /// step ended with one, -1 when one was due but skipped (remesh_skipped says why), else 0.
  int remeshed = 0;
  std::string remesh_skipped;
  /// method.viscous_term = implicit: BiCGSTAB iterations of the viscous solve (both components).
  int viscous_iterations = 0;
};

/// Relative residual of the implicit viscous solve (method.viscous_term = implicit).
inline constexpr double kViscousTolerance = 1e-10;

struct Diagnostics {
  double max_speed = 0;       ///< largest particle speed (all particles)
  double kinetic_energy = 0;  ///< sum over fluid particles of rho |u|^2 / 2 * dx^2
  std::vector<std::int64_t> particles_per_fluid;
  std::vector<double> area_per_fluid;  ///< count * dx^2
  std::int64_t interface_particles = 0;
};

class Simulation {
 public:
  /// Takes the case and a state (from initial_state or a checkpoint). Throws InputError when they
  /// do not fit together.
  Simulation(CaseSpec spec, State state);

  /// The state at t = 0 for a case: built particles, zero pressures and accelerations.
  static State initial_state(const CaseSpec& spec);

  /// Advances one step of at most max_dt (the runner passes the time left to the end).
  /// Throws NumericalError (naming step and time) on a failed solve, NaN/Inf, or a particle that
  /// left the domain; the state is then not advanced.
  const StepReport& step(double max_dt = std::numeric_limits<double>::infinity());

  [[nodiscard]] const State& state() const { return state_; }
  [[nodiscard]] const CaseSpec& spec() const { return spec_; }
  [[nodiscard]] const StepReport& last_report() const { return report_; }
  [[nodiscard]] Diagnostics diagnostics() const;

 private:
  CaseSpec spec_;
  State state_;
  WallGeometry walls_;
  std::int64_t reference_wall_ = -1;  ///< wall particle whose pressure is reported as 0 (-1: none)
  StepReport report_;
  bool two_phase_ = false;  ///< both fluids have particles (remeshing conforms to the interface)
  /// The pressure solve's multigrid hierarchy, built from state_.preconditioner: a cache, built
  /// (and remapped) again from that source when it does not hold it (hierarchy_step_ and
  /// hierarchy_remap_step_ are not its step and remap_step), e.g. on resume.
  AmgHierarchy hierarchy_;
  std::int64_t hierarchy_step_ = -1;
  std::int64_t hierarchy_remap_step_ = -1;
  /// Neighbour lists within wide_radius_ (r_s + R_I + kNeighbourSkin dx) of the positions
  /// wide_positions_: a cache. A step narrows them to its r_s + R_I lists while no particle has moved
  /// by more than half the skin since (narrow_neighbours, exactly the search's lists), and searches
  /// afresh otherwise.
  NeighbourList wide_neighbours_;
  std::vector<Vec2> wide_positions_;
  double wide_radius_ = 0.0;  ///< the radius wide_neighbours_ were searched with
  /// method.viscous_term = implicit: u* from u* - dt nu lap u* = u^n (docs/method.md §1).
  void implicit_viscous_velocity(const ParticleSet& P, const NeighbourList& nb, double dt,
                                 std::vector<Vec2>& u_star, StepReport& rep);
  /// The lists within r_s + R_I at these positions, from the cache (rebuilt if it does not hold them).
  void step_neighbours(std::span<const Vec2> positions, double radius, NeighbourList& out);

  /// Wall normals, dummy anchors and reference_wall_ from the particles (after the fluid
  /// particles change in number, the walls' indices move).
  void setup_walls();
  /// remesh_interface on the present state; fills rep.remeshed / remesh_skipped.
  void remesh_two_phase(StepReport& rep);
};

}  // namespace mlpgr
