#pragma once
/// A case as the engine sees it: plain structs, no JSON (the runner turns a manifest into these).
/// Mirrors the manifest of ../shared/spec/interfaces.md §3 (the `output` block stays in the runner).
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "mlpgr/geometry.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

enum class BoundaryType { no_slip, slip, periodic };

/// Boundary type per side of the domain box.
struct Boundaries {
  BoundaryType left = BoundaryType::no_slip;
  BoundaryType right = BoundaryType::no_slip;
  BoundaryType bottom = BoundaryType::no_slip;
  BoundaryType top = BoundaryType::no_slip;
};

struct Fluid {
  std::string name;
  double density = 1.0;    ///< rho
  double viscosity = 0.0;  ///< dynamic viscosity mu (nu = mu / rho)
};

struct BoxRegion {
  Vec2 min, max;
};
struct CircleRegion {
  Vec2 center;
  double radius = 0;
};
struct EllipseRegion {
  Vec2 center;
  Vec2 semi_axes;
};
struct PolygonRegion {
  std::vector<Vec2> points;
};
/// The points below (or above) y = mean + amplitude sin(2 pi x / wavelength + phase).
struct SineLayerRegion {
  bool below = true;
  double mean = 0, amplitude = 0, wavelength = 1, phase = 0;
};
using Region = std::variant<BoxRegion, CircleRegion, EllipseRegion, PolygonRegion, SineLayerRegion>;

/// True when x lies inside the region (boundary points count as inside).
[[nodiscard]] bool contains(const Region& region, const Vec2& x);

/// Taylor-Green vortex velocity field (Taylor & Green 1937), k = 2 pi / wavelength:
/// u = U sin(k (x - x0)) cos(k (y - y0)), v = -U cos(k (x - x0)) sin(k (y - y0)); divergence-free.
struct TaylorGreenVelocity {
  double amplitude = 1.0;   ///< U
  double wavelength = 1.0;  ///< 2 pi / k
  Vec2 origin{0.0, 0.0};    ///< (x0, y0)
};

/// One painter's-order fill entry: the lattice points inside region get this fluid and velocity.
struct FillEntry {
  int fluid = 0;  ///< index into CaseSpec::fluids
  Region region;
  Vec2 velocity{0.0, 0.0};
  std::optional<TaylorGreenVelocity> taylor_green;  ///< when set, added to velocity
};

enum class JumpCondition { high_viscosity, low_viscosity };
/// The pressure solver (`method.solver`): GMRES(100) with a smoothed-aggregation AMG preconditioner
/// (default, by measurement: docs/performance.md), BiCGSTAB with ILUT (method-notes §10), or the
/// direct UMFPACK.
enum class LinearSolverKind { gmres_amg, bicgstab_ilut, umfpack };
/// The particle position update (`method.position_update`, docs/method.md §1): x + dt u^{n+1}
/// (first order, the public MLPG_R code's), or with the second-order term (dt^2 / 2) (grad u) u.
enum class PositionUpdate { second_order, first_order };
/// The viscous term of the intermediate velocity (`method.viscous_term`, docs/method.md §1):
/// explicit, u* = u^n + dt nu lap u^n (Eq. 3), or implicit, u* = u^n + dt nu lap v with v the
/// backward-Euler prediction of u^{n+1} (one sparse solve per velocity component), which has no
/// viscous time-step limit.
enum class ViscousTerm { explicit_euler, implicit_euler };
/// How the MLPG_R row takes the pressure at the sub-domain centre (method-notes §3.5): by MLS,
/// p^h(x_I), or as the row particle's own nodal unknown p_I.
enum class CentreTerm { mls, nodal };

/// Numerical options of the method (`method.*` of the manifest), with the tested defaults of
/// method-notes §3.7 and §12. Lengths are in units of the particle spacing dx.
struct MethodOptions {
  JumpCondition jump_condition = JumpCondition::high_viscosity;
  double support_radius = 2.5;    ///< MLS support r_s / dx
  double subdomain_radius = 0.5;  ///< MLPG_R sub-domain R_I / dx
  int quadrature_points = 8;      ///< N_q on the sub-domain circle
  /// nodal by measurement: BiCGSTAB/ILUT converges in ~5 iterations where the MLS centre stalls
  /// (doubly periodic Taylor-Green at 1/64, a 1e4-particle box); docs/method.md §2.
  CentreTerm centre_term = CentreTerm::nodal;
  bool shifting = false;             ///< particle shifting (shifting.hpp), off by default
  /// Two fluids: the initial interface layer is moved onto the fill boundary (Simulation::initial_state).
  /// Off by measurement: on rayleigh-taylor-linear at dx = 1/80 it made the growth rate 1.037 (-9 %,
  /// noisy amplitude) against 1.1467 (+0.18 %) without it.
  bool snap_interface = false;
  /// Two fluids: tangential-stress continuity (seed Eq. 9) sets the tangential intermediate velocity
  /// of interface particles (viscous.hpp tangential_stress_velocity). Off only as a control.
  bool tangential_stress = true;
  double shifting_coefficient = 2.0;  ///< A of D = A dx |u| dt
  int remesh_interval = 0;            ///< steps between remeshings (remeshing.hpp); 0: never
  /// With > 0, remesh instead after the step at which the travel since the last remeshing (the sum
  /// over steps of the largest fluid-particle displacement, State::remesh_travel) reaches this many
  /// dx; remesh_interval is then not used. 0: by remesh_interval.
  double remesh_travel = 0.0;
  PositionUpdate position_update = PositionUpdate::second_order;
  ViscousTerm viscous_term = ViscousTerm::explicit_euler;
  double gradient_radius = 2.0;   ///< SFDI gradient weight radius / dx
  LinearSolverKind solver = LinearSolverKind::gmres_amg;
  double solver_tolerance = 1e-8;  ///< relative residual of the iterative solver
  int solver_max_iterations = 2000;
  /// GMRES + AMG: at most this many steps share one multigrid hierarchy (1: built in every step).
  /// It is built again sooner when the unknowns change (interface particles, a remeshing), when
  /// a solve's iterations beyond its build solve's would raise the mean cost per solve (a build
  /// counted as 6 iterations), and within a solve that does not converge with it in 2 x its build
  /// solve's iterations + 10 (docs/method.md §3).
  int preconditioner_reuse = 10;
  /// GMRES + AMG: when the unknowns change (a remeshing, other interface particles), remap the
  /// kept hierarchy onto them (AmgHierarchy::remap) instead of building it again, within
  /// preconditioner_reuse steps of its build. Off by default (docs/method.md §3 says why).
  bool preconditioner_remap = false;
  /// Warm-start the iterative solve from the pressures extrapolated in time, 2 p^n - p^{n-1} per
  /// particle, where the step before gave them (a remeshing carries the increment onto its new
  /// particles); false: from p^n (docs/method.md §3).
  bool pressure_extrapolation = true;
  bool solver_fallback = true;  ///< when the iterative solve fails, solve that step with UMFPACK (and log it)
  double interface_radius = 1.5;      ///< interface identification radius / dx (method-notes §6)
  double interface_threshold = 0.05;  ///< normalised absolute density gradient threshold beta
  double curvature_radius = 3.5;      ///< curvature fit radius / dx (method-notes §7)
  double curvature_smoothing = 0.0;   ///< radius / dx of the curvature average (interface.hpp); 0: off
};

struct TimeOptions {
  double end = 1.0;
  double cfl = 0.25;           ///< advective limit dt <= cfl dx / |u|max
  double max_dt = 0.0;         ///< 0: none
  double fixed_dt = 0.0;       ///< > 0: use this dt (limits are still checked and reported)
  double viscous_factor = 0.125;  ///< dt <= viscous_factor dx^2 / nu_max
  double gravity_factor = 0.25;   ///< dt <= gravity_factor sqrt(dx / |g|)
  double capillary_factor = 1.0;  ///< dt <= capillary_factor sqrt(rho_mean dx^3 / (2 pi sigma))
};

/// How build_particles places the fluid particles (`particles.layout`).
/// * lattice: the square lattice of spacing dx; a curved interface becomes a staircase up to dx deep.
/// * conforming: the lattice, with the particles near each circle and sine_layer fill boundary
///   rearranged so that one row of particles lies exactly on the boundary (build_particles).
///   The interface conditions are imposed at the centres of the interface layer, so a staircase is
///   a geometric error of up to dx in the interface and, through the curve fit, of O(1/dx) in its
///   curvature: on the capillary wave at 32 particles per wavelength (amplitude 0.32 dx) the
///   lattice start gave an amplitude three times Prosperetti's, the conforming one follows it.
enum class ParticleLayout { lattice, conforming };

struct CaseSpec {
  std::string name;
  Domain domain;  ///< box and periodic flags (consistent with boundaries)
  Boundaries boundaries;
  Vec2 gravity{0.0, 0.0};
  std::vector<Fluid> fluids;
  double surface_tension = 0.0;  ///< sigma
  std::vector<FillEntry> fill;
  double spacing = 0.0;  ///< initial lattice spacing dx
  ParticleLayout layout = ParticleLayout::lattice;
  MethodOptions method;
  TimeOptions time;
};

/// Largest mismatch |L - N dx| / dx accepted on an axis of length L (the lattice must fit the box).
inline constexpr double lattice_tolerance = 1e-3;

/// Number of lattice intervals N = round(L / dx) on the x and y axes. Throws InputError when the
/// domain is empty, the spacing is not > 0, or some L / dx is not within lattice_tolerance of an integer.
[[nodiscard]] std::array<int, 2> lattice_intervals(const CaseSpec& spec);

/// The fluid lattice points of build_particles (first bullet below), row by row (y outer, x inner).
[[nodiscard]] std::vector<Vec2> fluid_lattice(const CaseSpec& spec);

/// Index of the last fill entry whose region contains x (painter's order), or -1 if none does.
[[nodiscard]] int fill_entry_at(const CaseSpec& spec, const Vec2& x);

/// Initial velocity of fill entry `entry` at x: its constant velocity plus its optional vortex field.
[[nodiscard]] Vec2 fill_velocity(const FillEntry& entry, const Vec2& x);

/// Builds the initial particles of a case (the case builder, issue 4):
/// * fluid lattice: on a periodic axis x_i = min + (i + 1/2) dx, i < L/dx; on a walled axis the
///   walls lie on the box sides and the fluid points are x_i = min + i dx, 0 < i < L/dx;
/// * every fluid point gets the fluid of the last fill entry containing it (painter's order) and
///   that entry's velocity (fill_velocity); a point no entry contains is an InputError;
/// * wall particles on each walled side (corners included), then `dummy_layers` layers of dummy
///   particles outside, on the same lattice; wall and dummy particles take the phase of the fill
///   at the nearest point of the box (or, if no entry contains that point, of the nearest fluid
///   lattice point) and zero velocity.
/// * with ParticleLayout::conforming, the fluid particles near the boundary of every circle and
///   sine_layer fill entry (after the first entry) are placed to resolve it:
///   - sine_layer: the lattice row nearest to the mean level and the rows within a band about it
///     are shifted vertically by (mean - row + amplitude sin(...)) tau(y), tau falling linearly from
///     1 on that row to 0 at the band's edges (at most 3/4 of the way to the domain's top and bottom
///     fluid rows, and at least 4 times the amplitude wide), so that row lies on the curve;
///   - circle: the lattice points within 3.5 dx of the circle are replaced by 7 rings of radius
///     R + k dx, k = -3..3, each with round(2 pi r / dx) equally spaced points (alternate rings
///     offset by half a spacing);
///   - box: the lattice points on its sides stay where they are;
///   the particles on the boundary (the row, the k = 0 ring, a box's sides) belong to the interface-layer fluid of
///   the two that meet there (the denser; on a tie the lower index), the others to the fluid of
///   their side. Throws InputError when a band would leave the fluid region or overlap another.
/// Order: fluid points, then wall points, then dummy points, each row by row (y outer, x inner);
/// the lattice coordinates are min + L i / N (walled) and min + L (2 i + 1) / (2 N) (periodic),
/// so walls lie exactly on the box sides.
/// Throws InputError on an inconsistent spec (spacing not > 0, L/dx not close to an integer, ...).
ParticleSet build_particles(const CaseSpec& spec, int dummy_layers);

/// Number of dummy layers a support radius (in dx) needs: ceil(support_radius).
[[nodiscard]] int dummy_layers_for(const MethodOptions& method);

}  // namespace mlpgr
