#include "mlpgr/simulation.hpp"

#include <algorithm>
#include <array>
#include <limits>
#include <chrono>
#include <cmath>
#include <sstream>
#include <utility>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>
#include <Eigen/SparseLU>

#include "mlpgr/errors.hpp"
#include "mlpgr/interface.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/pressure_equation.hpp"
#include "mlpgr/remeshing.hpp"
#include "mlpgr/shifting.hpp"
#include "mlpgr/viscous.hpp"
#include "mlpgr/wls.hpp"

namespace mlpgr {

namespace {

/// Largest sum of |weights| of a tangential-stress balance (viscous.hpp) that is imposed: 3.9 on a
/// lattice, up to 15 on a disordered Rayleigh-Taylor interface, where it amplified noise.
constexpr double kMaxTangentialGain = 6.0;

/// Smallest |diagonal| / sum |off-diagonal| of a wall particle's Neumann row that is kept (see
/// weighted_wall_row in Simulation::step).
constexpr double kMinWallDominance = 0.2;

/// The skin of the cached neighbour lists (Simulation::step_neighbours), in dx: a search serves
/// while no particle has moved by half of it, at (3.75 / 3)^2 = 1.56 times the candidates of a
/// search within r_s + R_I. The bubble at dx = 1/80 from t = 3 for 30 steps (6 remeshing intervals,
/// each starting with a search): 13 searches with 0.75, 18 with 0.5, and 0.5 % fewer instructions
/// per step (callgrind; the lists are the same, so are the bytes).
constexpr double kNeighbourSkin = 0.75;

double wall_clock() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string where(const State& s, double dt) {
  std::ostringstream o;
  o << "step " << (s.step + 1) << ", t = " << s.time << " -> " << (s.time + dt);
  return o.str();
}

using Row = std::vector<std::pair<std::int64_t, double>>;

/// Sorts a row by column and merges duplicates, summing in the order of appearance.
/// The sort is a stable insertion sort: a row has a few dozen entries, nearly in column order
/// already (the neighbour lists are sorted), and std::stable_sort allocated a buffer for each of
/// them (two per row and step; with its merges 2 % of the bubble's step at dx = 1/80). Any stable
/// sort gives the same order, so the same matrix.
void merge_row(Row& row) {
  for (std::size_t k = 1; k < row.size(); ++k) {
    const auto entry = row[k];
    std::size_t at = k;
    for (; at > 0 && row[at - 1].first > entry.first; --at) row[at] = row[at - 1];
    row[at] = entry;
  }
  std::size_t out = 0;
  for (std::size_t k = 0; k < row.size(); ++k) {
    if (out > 0 && row[out - 1].first == row[k].first) {
      row[out - 1].second += row[k].second;
    } else {
      row[out++] = row[k];
    }
  }
  row.resize(out);
}

/// What building the pressure solve's multigrid hierarchy is taken to cost, in GMRES iterations,
/// when deciding whether a kept one serves on: half of the measured 10 to 14 (24.8 ms of setup
/// against 1.8 ms per iteration on the bubble at dx = 1/80; 15.8 against 1.3 ms, or 16.5 against
/// 1.6 fitted to whole steps, on the vortex box of bench_step at N = 1e4; 1 thread, 2026-12-24),
/// for a margin: at 12 the vortex box reused hierarchies for 10 to 13 extra iterations and its
/// solve took 64.0 instead of 59.6 ms per step.
constexpr int kSetupIterations = 6;

/// For each unknown r of this step's pressure system (phase phase_of[r], at `position[r]`), the
/// unknown of the system the kept hierarchy was built for (source.build_phase and build_position)
/// of the same phase nearest to it, for AmgHierarchy::remap; -1 when none lies within 16 dx. Ties
/// go to the lower index. The last row (the mean's unknown) takes the build's last row.
std::vector<std::int64_t> remap_origins(const PreconditionerSource& source, const std::vector<Vec2>& position,
                                        const std::vector<int>& phase_of, const Domain& domain, double dx) {
  const std::size_t np = position.size();
  std::vector<std::int64_t> origin(np + 1, -1);
  origin[np] = source.matrix.rows() - 1;
  for (int ph = 0; ph < 2; ++ph) {
    std::vector<Vec2> points;
    std::vector<std::int64_t> rows;
    for (std::size_t q = 0; q < source.build_phase.size(); ++q) {
      if (source.build_phase[q] != ph) continue;
      points.push_back(source.build_position[q]);
      rows.push_back(static_cast<std::int64_t>(q));
    }
    if (points.empty()) continue;
    CellList cells(domain, dx);
    cells.build(points);
#pragma omp parallel
    {
      std::vector<std::int32_t> found;
#pragma omp for schedule(static)
      for (std::size_t r = 0; r < np; ++r) {
        if (phase_of[r] != ph) continue;
        found.clear();
        for (double radius = dx; found.empty() && radius <= 16.0 * dx; radius *= 2.0)
          cells.query(position[r], radius, -1, found);
        double best = std::numeric_limits<double>::infinity();
        for (const std::int32_t j : found) {
          const double d = domain.delta(position[r], points[static_cast<std::size_t>(j)]).squaredNorm();
          if (d < best) {
            best = d;
            origin[r] = rows[static_cast<std::size_t>(j)];
          }
        }
      }
    }
  }
  return origin;
}

/// The kinematic viscosity of fluid particle i's viscous term, explicit or implicit: its phase's;
/// at interface particles under the low-viscosity condition (seed §3.1, Zhou et al. 2017) the
/// averaged viscous force, taken as the mean viscosity times the two-sided Laplacian. The mean of
/// the two one-sided Laplacians, each evaluated at the edge of its stencil, made the explicit step
/// unstable before the one-sided stencils widened (capillary wave, nu = 0.05, 32 per wavelength:
/// blow-up at t = 0.2); since, it runs and is closer to Prosperetti than both conditions
/// (docs/method.md §7).
double viscous_nu(const CaseSpec& spec, const ParticleSet& P, std::int64_t i) {
  const auto nu = [&](int a) { return spec.fluids[a].viscosity / spec.fluids[a].density; };
  if (spec.fluids.size() == 2 && P.is_interface(i) &&
      spec.method.jump_condition == JumpCondition::low_viscosity) {
    return 0.5 * (nu(0) + nu(1));
  }
  return nu(P.phase[i]);
}

/// Rows of the pressure system are built one at a time and appended, in row order, to the buffer
/// of their chunk of kRowChunk consecutive rows (the assembly loop's dynamic schedule hands each
/// chunk to one thread, which takes its rows in order).
constexpr std::int64_t kRowChunk = 64;

/// The compressed row-major matrix of sorted, duplicate-free rows (merge_row) given as chunk buffers
/// (row r is in chunks[r / kRowChunk], after the rows of its chunk before it) and the row sizes,
/// filled in parallel: the same bytes as inserting the entries one by one.
SparseMatrix to_csr(const std::vector<Row>& chunks, const std::vector<std::int64_t>& sizes,
                    std::int64_t cols) {
  const std::int64_t n = static_cast<std::int64_t>(sizes.size());
  SparseMatrix m(n, cols);
  std::vector<std::int64_t> start(static_cast<std::size_t>(n) + 1, 0);
  for (std::int64_t r = 0; r < n; ++r) start[r + 1] = start[r] + sizes[r];
  m.resizeNonZeros(start[n]);
  auto* outer = m.outerIndexPtr();
  auto* inner = m.innerIndexPtr();
  double* value = m.valuePtr();
  for (std::int64_t r = 0; r <= n; ++r) outer[r] = static_cast<SparseMatrix::StorageIndex>(start[r]);
  const std::int64_t chunk_count = static_cast<std::int64_t>(chunks.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t k = 0; k < chunk_count; ++k) {
    std::int64_t at = start[k * kRowChunk];  // k * kRowChunk < n: every chunk holds a row
    for (const auto& [col, v] : chunks[k]) {
      inner[at] = static_cast<SparseMatrix::StorageIndex>(col);
      value[at++] = v;
    }
  }
  return m;
}

}  // namespace

State Simulation::initial_state(const CaseSpec& spec) {
  State s;
  s.particles = build_particles(spec, dummy_layers_for(spec.method));
  const std::size_t n = s.particles.size();
  s.acceleration.assign(n, Vec2::Zero());
  s.nodal_pressure.assign(n, 0.0);
  s.nodal_pressure_other.assign(n, 0.0);
  if (spec.fluids.size() == 2 && n > 0) {
    // Flag the interface of the initial state too (snapshot 0 shows it; step() re-identifies it).
    const double dx = spec.spacing;
    const double rc = spec.method.interface_radius * dx;
    const int layer = interface_layer_phase(spec.fluids);
    ParticleSet& p = s.particles;
    NeighbourList nb = find_neighbours(p.position, spec.domain, rc);
    identify_interface(p, spec.domain, nb, spec.fluids, dx, rc, spec.method.interface_threshold, layer);
    if (spec.method.snap_interface) {
      // The interface passes through the layer's centres, which the lattice puts up to dx inside
      // the denser fluid (a staircase: at 32 points per wavelength the capillary wave's 0.01
      // amplitude became 0.0156). Move each layer particle along its normal (towards the
      // other-phase neighbours) to where the fill's phase changes, by bisection.
      const auto fill_phase = [&](const Vec2& x) {
        const int k = fill_entry_at(spec, spec.domain.wrap(x));
        return k < 0 ? -1 : spec.fill[k].fluid;
      };
      std::vector<Vec2> moved = p.position;
      for (std::size_t i = 0; i < p.size(); ++i) {
        if (!p.is_interface(i)) continue;
        Vec2 towards = Vec2::Zero();
        for (std::int32_t j : nb.of(i)) {
          if (p.kind[j] != Kind::fluid || p.phase[j] == p.phase[i]) continue;
          const Vec2 d = spec.domain.delta(p.position[i], p.position[j]);
          towards += d / d.norm();
        }
        if (towards.squaredNorm() == 0.0) continue;
        towards.normalize();
        const Vec2 end = p.position[i] + rc * towards;
        if (fill_phase(p.position[i]) != p.phase[i] || fill_phase(end) != 1 - p.phase[i]) continue;
        double lo = 0.0, hi = 1.0;  // phase p.phase[i] at lo, the other at hi
        for (int it = 0; it < 60; ++it) {
          const double mid = 0.5 * (lo + hi);
          (fill_phase(p.position[i] + mid * rc * towards) == p.phase[i] ? lo : hi) = mid;
        }
        // Not closer than dx/2 to an other-phase particle: a Dirichlet interface value that near
        // an ordinary particle amplifies its error in that particle's pressure gradient (seen
        // on the capillary wave, where the staircase steps put snapped particles 0.05 dx from
        // the other fluid). Such moves are halved until they keep that distance.
        double step = lo * rc;
        for (int halvings = 0; halvings < 8; ++halvings, step *= 0.5) {
          const Vec2 target = p.position[i] + step * towards;
          bool clear = true;
          for (std::int32_t j : nb.of(i)) {
            if (p.kind[j] != Kind::fluid || p.phase[j] == p.phase[i]) continue;
            clear = clear && spec.domain.delta(target, p.position[j]).norm() >= 0.5 * dx;
          }
          if (clear) break;
        }
        moved[i] = spec.domain.wrap(p.position[i] + step * towards);
      }
      p.position = std::move(moved);
      nb = find_neighbours(p.position, spec.domain, rc);
      identify_interface(p, spec.domain, nb, spec.fluids, dx, rc, spec.method.interface_threshold, layer);
    }
  }
  return s;
}

Simulation::Simulation(CaseSpec spec, State state) : spec_(std::move(spec)), state_(std::move(state)) {
  state_.check_consistent();
  if (spec_.spacing <= 0.0) throw InputError("Simulation: particle spacing must be > 0");
  if (spec_.fluids.empty()) throw InputError("Simulation: the case has no fluid");
  std::vector<char> used(spec_.fluids.size(), 0);
  for (std::size_t i = 0; i < state_.particles.size(); ++i) {
    const auto ph = state_.particles.phase[i];
    if (ph >= spec_.fluids.size()) throw InputError("Simulation: particle phase outside the fluid list");
    if (state_.particles.kind[i] == Kind::fluid) used[ph] = 1;
  }
  if (spec_.fluids.size() > 2) {
    throw InputError("Simulation: at most two fluids (the interface treatment is two-phase), got " +
                     std::to_string(spec_.fluids.size()));
  }
  // Two phases are remeshed onto a layout conforming to the interface (remesh_interface), one onto
  // the lattice (remesh).
  two_phase_ = std::count(used.begin(), used.end(), 1) > 1;
  // A period shorter than twice the neighbour radius would let a particle meet another from both
  // sides at once; the minimum image then drops one of the two and the stencils are wrong.
  const double reach = 2.0 * (spec_.method.support_radius + spec_.method.subdomain_radius) * spec_.spacing;
  const Vec2 length = spec_.domain.length();
  if ((spec_.domain.periodic_x && !(length.x() > reach)) || (spec_.domain.periodic_y && !(length.y() > reach))) {
    throw InputError("Simulation: a periodic extent must exceed 2 (support_radius + subdomain_radius) spacings = " +
                     std::to_string(reach));
  }
  setup_walls();
}

void Simulation::setup_walls() {
  walls_ = classify_walls(state_.particles, spec_.domain, spec_.boundaries, spec_.spacing);
  // The highest wall particle, leftmost among equals (walls never move).
  const ParticleSet& p = state_.particles;
  reference_wall_ = -1;
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p.kind[i] != Kind::wall) continue;
    const auto r = static_cast<std::int64_t>(i);
    if (reference_wall_ < 0 || p.position[i].y() > p.position[reference_wall_].y() ||
        (p.position[i].y() == p.position[reference_wall_].y() && p.position[i].x() < p.position[reference_wall_].x())) {
      reference_wall_ = r;
    }
  }
}

Diagnostics Simulation::diagnostics() const {
  Diagnostics d;
  const ParticleSet& p = state_.particles;
  const double area = spec_.spacing * spec_.spacing;
  d.particles_per_fluid.assign(spec_.fluids.size(), 0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    d.max_speed = std::max(d.max_speed, p.velocity[i].norm());
    if (p.kind[i] != Kind::fluid) continue;
    d.particles_per_fluid[p.phase[i]] += 1;
    d.kinetic_energy += 0.5 * spec_.fluids[p.phase[i]].density * p.velocity[i].squaredNorm() * area;
    if (p.is_interface(i)) ++d.interface_particles;
  }
  for (auto c : d.particles_per_fluid) d.area_per_fluid.push_back(static_cast<double>(c) * area);
  return d;
}

const StepReport& Simulation::step(double max_dt) {
  const double t_start = wall_clock();
  StepReport rep;
  const Domain& domain = spec_.domain;
  const std::int64_t n = static_cast<std::int64_t>(state_.particles.size());
  const double dx = spec_.spacing;
  const double rs = spec_.method.support_radius * dx;
  const double ri = spec_.method.subdomain_radius * dx;
  const double rg = spec_.method.gradient_radius * dx;
  const int phases = static_cast<int>(spec_.fluids.size());
  const bool high_viscosity = spec_.method.jump_condition == JumpCondition::high_viscosity;

  // 1. Neighbours within the MLS support of every quadrature point: r_s + R_I.
  double t0 = wall_clock();
  NeighbourList nb;
  step_neighbours(state_.particles.position, rs + ri, nb);
  rep.timings.neighbours = wall_clock() - t0;

  // 2. Interface (two fluids): the phase of each wall particle is the weighted majority of its fluid
  //    neighbours (dummies follow their wall particle), interface particles are flagged
  //    (interface.hpp), and their normal and curvature fitted. The working copy keeps the state
  //    untouched if the step fails.
  t0 = wall_clock();
  ParticleSet cur = state_.particles;
  const ParticleSet& P = cur;
  InterfaceGeometry geometry;
  if (phases == 2) {
    for (std::int64_t i = 0; i < n; ++i) {
      if (cur.kind[i] != Kind::wall) continue;
      // Weighted majority of the fluid neighbours within r_s: a few particles of one phase in a
      // thin film along the wall would leave that phase's Neumann stencil singular.
      double vote[2] = {0.0, 0.0};
      for (std::int32_t j : nb.of(i)) {
        if (cur.kind[j] != Kind::fluid) continue;
        vote[cur.phase[j]] += quartic_weight(domain.delta(cur.position[i], cur.position[j]).norm() / rs);
      }
      if (vote[0] + vote[1] > 0.0) cur.phase[i] = vote[1] > vote[0] ? 1 : 0;
    }
    for (std::int64_t i = 0; i < n; ++i) {
      if (cur.kind[i] == Kind::dummy) cur.phase[i] = cur.phase[walls_.anchor[i]];
    }
    identify_interface(cur, domain, nb, spec_.fluids, dx, spec_.method.interface_radius * dx,
                       spec_.method.interface_threshold, interface_layer_phase(spec_.fluids));
    geometry = interface_geometry(cur, domain, nb, spec_.method.curvature_radius * dx,
                                  spec_.method.curvature_smoothing * dx);
  }
  rep.timings.interface = wall_clock() - t0;

  // 3. Time step.
  double max_speed = 0.0;
  for (std::int64_t i = 0; i < n; ++i) {
    if (P.kind[i] == Kind::fluid) max_speed = std::max(max_speed, P.velocity[i].norm());
  }
  rep.dt = time_step(spec_, max_speed, max_dt);
  const double dt = rep.dt.chosen;
  if (!(dt > 0.0)) throw NumericalError(where(state_, dt) + ": time step is not positive");
  // A blown-up run would otherwise crawl on with dt -> 0 for ever (seen on Rayleigh-Taylor:
  // dt = 3e-15 at |u| = 2e12): stop once the advective limit is a millionth of the physical ones.
  const double physical = std::min({rep.dt.viscous, rep.dt.gravity, rep.dt.capillary});
  if (std::isfinite(physical) && spec_.time.fixed_dt <= 0.0 && rep.dt.advective < 1e-6 * physical) {
    std::ostringstream o;
    o << where(state_, dt) << ": the flow has blown up (max speed " << max_speed << ", advective time step "
      << rep.dt.advective << " against " << physical << " for the viscous, gravity and capillary limits)";
    throw NumericalError(o.str());
  }

  // 4. Intermediate velocity, seed Eq. (3) without gravity: u* = u^n + dt nu lap u^n. Gravity is
  //    added in the correction; since div g = 0 the PPE is unchanged and the wall Neumann condition
  //    on the total pressure is n . grad p = rho g . n (method-notes §1, §3.6). At interface
  //    particles the one-sided derivatives of both phases are kept for the jump conditions:
  //    lap_side[i][a] = lap u_a, grad_side[i][a] = (grad u)_a. A one-sided stencil with large
  //    Laplacian weights widens, up to the neighbour list's r_s + R_I (viscous.hpp): at r_s = 2.5 dx
  //    the capillary wave at 128 per wavelength blew up at t = 0.042 on such stencils.
  t0 = wall_clock();
  const bool implicit_viscous = spec_.method.viscous_term == ViscousTerm::implicit_euler;
  std::vector<Vec2> lap_u;
  if (!implicit_viscous) {
    lap_u.resize(n);
    velocity_laplacian(P, domain, nb, rs, lap_u);
  }
  std::vector<std::array<Vec2, 2>> lap_side;
  std::vector<std::array<Mat2, 2>> grad_side;
  std::int64_t one_sided_fallbacks = 0;
  if (phases == 2) {
    lap_side.assign(n, {Vec2::Zero(), Vec2::Zero()});
    grad_side.assign(n, {Mat2::Zero(), Mat2::Zero()});
#pragma omp parallel reduction(+ : one_sided_fallbacks)
    {
      VelocityScratch scratch;
#pragma omp for schedule(dynamic, 32)
      for (std::int64_t i = 0; i < n; ++i) {
        if (!P.is_interface(i)) continue;
        for (int a = 0; a < 2; ++a) {
          // Too few particles of phase a on this side (a thin filament, an isolated particle):
          // both sides take the two-phase stencil, i.e. no jump from this particle's velocity.
          if (!velocity_derivatives(P, domain, nb.of(i), i, a, rs, scratch, grad_side[i][a], lap_side[i][a], rs + ri)) {
            ++one_sided_fallbacks;
            velocity_derivatives(P, domain, nb.of(i), i, -1, rs, scratch, grad_side[i][a], lap_side[i][a]);
          }
        }
      }
    }
  }
  std::vector<Vec2> u_star(n);
  // With the implicit term, u* before the tangential-stress balance: the step's q (State::
  // pressure_acceleration) is everything u^{n+1} - u^n has beyond it, the balance included.
  std::vector<Vec2> u_diffused;
  if (implicit_viscous) {
    implicit_viscous_velocity(P, nb, dt, u_star, rep);
    u_diffused = u_star;
  } else {
    for (std::int64_t i = 0; i < n; ++i) {
      u_star[i] = P.velocity[i];
      if (P.kind[i] == Kind::fluid) u_star[i] += dt * viscous_nu(spec_, P, i) * lap_u[i];
    }
  }
  // Tangential-stress continuity, seed Eq. (9): an interface particle's tangential velocity is the
  // one at which the two phases' one-sided tractions agree (docs/method.md §6). Diffused by the
  // two-sided Laplacian above it would make the velocity gradient continuous instead, wrong by the
  // viscosity ratio (two-layer channel, mu ratio 4: 19 % of u_max at the interface). The balance is
  // taken on u*; interface particles are in each other's stencils, so their tangential velocities
  // solve one small sparse system (Jacobi sweeps diverged on Rayleigh-Taylor). A particle keeps its
  // diffused u* (counted) where a side's stencil fails or the balance would amplify its neighbours'
  // velocities (sum of |weights| above kMaxTangentialGain; 3.9 on a lattice).
  std::int64_t tangential_fallbacks = 0;
  if (phases == 2 && spec_.method.tangential_stress) {
    const std::array<double, 2> mu = {spec_.fluids[0].viscosity, spec_.fluids[1].viscosity};
    std::vector<std::int64_t> balanced_at;
    for (std::int64_t i = 0; i < n; ++i) {
      if (P.kind[i] == Kind::fluid && P.is_interface(i)) balanced_at.push_back(i);
    }
    const std::int64_t m = static_cast<std::int64_t>(balanced_at.size());
    std::vector<TangentialStressMap> maps(m);
    std::vector<char> ok(m, 0);
#pragma omp parallel
    {
      VelocityScratch scratch;
#pragma omp for schedule(static)
      for (std::int64_t k = 0; k < m; ++k) {
        const std::int64_t i = balanced_at[k];
        const Vec2& nrm = geometry.normal[i];
        if (!(nrm.squaredNorm() > 0.5) || !tangential_stress_map(P, domain, nb.of(i), i, nrm, mu, rs, scratch, maps[k])) {
          continue;
        }
        double gain = std::abs(maps[k].normal_weight);
        for (const Vec2& w : maps[k].weight) gain += w.cwiseAbs().sum();
        ok[k] = gain <= kMaxTangentialGain ? 1 : 0;
      }
    }
    std::vector<std::int64_t> unknown_of(n, -1);
    std::int64_t unknowns = 0;
    for (std::int64_t k = 0; k < m; ++k) {
      if (ok[k]) {
        unknown_of[balanced_at[k]] = unknowns++;
      } else {
        ++tangential_fallbacks;
      }
    }
    // x_k = u_t at balanced particle k; u_j = (n_j . u*_j) n_j + x_j t_j there, u*_j elsewhere.
    const auto tangent = [&](std::int64_t i) { return Vec2(-geometry.normal[i].y(), geometry.normal[i].x()); };
    std::vector<Eigen::Triplet<double>> entries;
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(unknowns);
    for (std::int64_t k = 0; k < m; ++k) {
      const std::int64_t i = balanced_at[k];
      const std::int64_t row = unknown_of[i];
      if (row < 0) continue;
      const TangentialStressMap& map = maps[k];
      entries.emplace_back(row, row, 1.0);
      rhs(row) += map.normal_weight * geometry.normal[i].dot(u_star[i]);
      for (std::size_t q = 0; q < map.index.size(); ++q) {
        const std::int32_t j = map.index[q];
        const std::int64_t col = unknown_of[j];
        if (col < 0) {
          rhs(row) += map.weight[q].dot(u_star[j]);
        } else {
          const Vec2& nj = geometry.normal[j];
          rhs(row) += map.weight[q].dot(nj) * nj.dot(u_star[j]);
          entries.emplace_back(row, col, -map.weight[q].dot(tangent(j)));
        }
      }
    }
    if (unknowns > 0) {
      Eigen::SparseMatrix<double> a(unknowns, unknowns);
      a.setFromTriplets(entries.begin(), entries.end());
      Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
      lu.compute(a);
      Eigen::VectorXd x;
      if (lu.info() == Eigen::Success) x = lu.solve(rhs);
      if (lu.info() == Eigen::Success && x.allFinite()) {
        for (std::int64_t i = 0; i < n; ++i) {
          if (unknown_of[i] < 0) continue;
          const Vec2& nrm = geometry.normal[i];
          u_star[i] = nrm.dot(u_star[i]) * nrm + x(unknown_of[i]) * tangent(i);
        }
      } else {
        tangential_fallbacks += unknowns;  // singular: every interface particle keeps its diffused u*
      }
    }
  }
  rep.timings.viscous = wall_clock() - t0;

  // 5. Unknowns ("slots"): one pressure per fluid and wall particle for its own phase, and one more
  //    for the other phase at interface particles (method-notes §5.4). A wall particle has only
  //    its own phase's pressure, so it is in that phase's stencils only; where the interface meets
  //    a wall the other phase sees the interface particles instead. (A second pressure on wall
  //    particles next to the other fluid failed both ways: with a Neumann row it was nearly
  //    undetermined, errors of 1e-2 on the hydrostatic two-layer case; tied to the first pressure,
  //    p_0 = p_1, it is wrong by (rho_0 - rho_1) g delta when the interface is delta away, and
  //    kicked the light particles at Rayleigh-Taylor's side walls.) Dummy pressures are tied to
  //    their anchor wall particle, p_d = p_w + rho_a g . (x_d - x_w), in the anchor's phase a; a
  //    dummy is in phase a's stencils only when its anchor is.
  t0 = wall_clock();
  std::vector<std::array<std::int64_t, 2>> slot(n, {-1, -1});
  std::vector<std::int64_t> particle_of;
  std::vector<int> phase_of;
  for (std::int64_t i = 0; i < n; ++i) {
    if (P.kind[i] == Kind::dummy) continue;
    const int own = P.phase[i];
    slot[i][own] = static_cast<std::int64_t>(particle_of.size());
    particle_of.push_back(i);
    phase_of.push_back(own);
    bool other = false;
    if (phases == 2 && P.kind[i] == Kind::fluid) other = P.is_interface(i);
    if (other) {
      slot[i][1 - own] = static_cast<std::int64_t>(particle_of.size());
      particle_of.push_back(i);
      phase_of.push_back(1 - own);
    }
  }
  // Where phase a's pressure at particle j lives: its column and a constant (dummies).
  struct Ref {
    std::int64_t column = -1;
    double offset = 0.0;
  };
  const auto ref = [&](std::int32_t j, int a) -> Ref {
    if (P.kind[j] != Kind::dummy) return {slot[j][a], 0.0};
    const std::int32_t w = walls_.anchor[j];
    if (slot[w][a] < 0) return {};
    return {slot[w][a], spec_.fluids[a].density * spec_.gravity.dot(domain.delta(P.position[w], P.position[j]))};
  };
  const std::int64_t np = static_cast<std::int64_t>(particle_of.size());
  // A wall particle at a contact line (fluid of the other phase within r_s) whose one-sided Neumann
  // row has lost its diagonal (|diag| < 0.2 sum |c|; the quadratic rows of a lattice wall have
  // 0.31 to 0.34) takes instead the weighted mean of its
  // phase-a fluid neighbours' pressures continued hydrostatically to the wall particle,
  //   p_w = sum_j w_j (p_j + rho_a g . (x_w - x_j)) / sum_j w_j,   w_j = W(|x_j - x_w| / r_s),
  // the wall condition of Adami, Hu & Adams (2012, J. Comput. Phys. 231, 7057): an M-matrix row,
  // exact for hydrostatic pressure, first order in the normal derivative of the dynamic pressure.
  // This happens where the interface meets a wall and cuts the stencil a second time: on
  // Rayleigh-Taylor 60 x 120 (no shifting) the heavy wall particle at the left contact line had
  // |diag| / sum |c| = 0.03 to 0.07 and a diagonal 9 to 17 / dx at t = 0.76, took a pressure 1.5
  // below the fluid beside it and pulled its neighbours into the wall (|u| 0.06 -> 0.23 in two
  // steps). Used at every wall particle with fluid of the other phase within r_s, healthy rows
  // included, the mean let a contact-line particle through the wall (Rayleigh-Taylor 30 x 60,
  // t = 0.94): where it is well posed, the Neumann row is what holds the fluid off the wall.
  // Away from contact lines rows lose their diagonal too (the bubble's slip side walls at
  // y = 0.3 from t = 0.62: ratios down to 0.003, where the liquid flows down along the wall), but
  // the mean there made the bubble fail at t = 1.96 instead of 2.42, so they keep the Neumann row.
  const auto at_contact_line = [&](std::int64_t i, int a) {
    if (phases != 2) return false;
    for (std::int32_t j : nb.of(i)) {
      if (P.kind[j] == Kind::fluid && P.phase[j] != a &&
          domain.delta(P.position[i], P.position[j]).squaredNorm() < rs * rs) {
        return true;
      }
    }
    return false;
  };
  const auto weighted_wall_row = [&](std::int64_t i, int a, std::span<const std::int32_t> nodes, Row& row,
                                     double& rhs_r) {
    double w_sum = 0.0, b = 0.0;
    for (std::size_t k = 1; k < nodes.size(); ++k) {
      const std::int32_t j = nodes[k];
      if (P.kind[j] != Kind::fluid) continue;
      const Vec2 d = domain.delta(P.position[i], P.position[j]);  // x_j - x_w
      if (d.squaredNorm() >= rs * rs) continue;
      const double w = quartic_weight(d.norm() / rs);
      if (w == 0.0) continue;
      row.emplace_back(slot[j][a], -w);
      w_sum += w;
      b -= w * spec_.fluids[a].density * spec_.gravity.dot(d);
    }
    if (!(w_sum > 0.0)) return false;
    for (auto& entry : row) entry.second /= w_sum;
    row.emplace_back(slot[i][a], 1.0);
    rhs_r = b / w_sum;
    return true;
  };
  // With only Neumann and periodic conditions the operator has the constants as null space (its
  // rows sum to zero), and the discrete right side is compatible only up to truncation error.
  // Pinning one particle would dump that incompatibility on it as a point source, which grows
  // (seen on the Taylor-Green vortex). Instead the system is bordered: one more unknown lambda, a
  // uniform source added to every MLPG_R row, and one more row fixing the mean nodal pressure:
  //   L p - (R_I^2/4) lambda = b,   (1/N) sum p = 0.
  // The interface rows (seed Eqs. 20-21) are invariant under p -> p + c as well.
  const std::int64_t nu = np + 1;
  const std::int64_t lambda_column = np;
  rep.unknowns = nu;
  // Output level: p = 0 at the highest wall particle; without walls the mean nodal pressure is zero.
  const std::int64_t reference = reference_wall_;

  // Row r of the matrix and of the centre rows: sizes here, entries in chunk r / kRowChunk.
  std::vector<Row> chunk_rows(static_cast<std::size_t>((nu + kRowChunk - 1) / kRowChunk));
  std::vector<Row> chunk_centre_rows(static_cast<std::size_t>((np + kRowChunk - 1) / kRowChunk));
  std::vector<std::int64_t> row_size(nu, 0), centre_row_size(np, 0);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(nu);
  std::vector<double> centre_const(np, 0.0);
  MlpgrGeometry geo{rs, ri, spec_.method.quadrature_points, MlsOptions{}, spec_.method.centre_term};
  MlsOptions linear_mls;
  linear_mls.highest = MlsBasis::linear;
  const double sigma = spec_.surface_tension;
  std::int64_t fallback_rows = 0;
  std::int64_t failed_id = -1;
  std::string failed_what;
  // Thread-seconds spent in the MLS shape functions and least-squares stencils of the rows, and
  // the threads that shared the loop: their ratio is the MLS share of the assembly's wall time
  // (the loop is balanced by its dynamic schedule).
  double mls_seconds = 0.0;
  int assembly_threads = 1;

#pragma omp parallel reduction(+ : fallback_rows, mls_seconds)
  {
#ifdef _OPENMP
#pragma omp single
    assembly_threads = omp_get_num_threads();
#endif
    MlpgrScratch scratch;
    std::vector<double> lhs, centre, phi;
    std::vector<Vec2> flux, offsets, grad;
    Row row_buffer, centre_row_buffer;  // the row being built (kept across rows: no allocation per row)
    const auto fail = [&](std::int64_t id, const char* what) {
#pragma omp critical
      {
        if (failed_id < 0 || id < failed_id) {
          failed_id = id;
          failed_what = what;
        }
      }
    };
    // The rows of a chunk: their stencils, and the MLS shape functions at the centres of its MLPG_R
    // rows (fluid particles off the interface), kMlsLanes rows at a time (mls_centres).
    constexpr int L = detail::kMlsLanes;
    std::vector<std::int32_t> chunk_nodes;
    std::vector<std::size_t> node_start(static_cast<std::size_t>(kRowChunk) + 1);
    std::vector<double> chunk_centre;
    std::vector<MlsBasis> centre_basis(static_cast<std::size_t>(kRowChunk));
    const std::int64_t chunks = (np + kRowChunk - 1) / kRowChunk;
#pragma omp for schedule(dynamic, 1)
    for (std::int64_t chunk = 0; chunk < chunks; ++chunk) {
      const std::int64_t first_row = chunk * kRowChunk, end_row = std::min(np, first_row + kRowChunk);
      chunk_nodes.clear();
      for (std::int64_t r = first_row; r < end_row; ++r) {
        // Stencil of phase a: the particle itself, then every neighbour that has a phase-a pressure.
        const std::int64_t i = particle_of[r];
        node_start[r - first_row] = chunk_nodes.size();
        chunk_nodes.push_back(static_cast<std::int32_t>(i));
        for (std::int32_t j : nb.of(i)) {
          if (ref(j, phase_of[r]).column >= 0) chunk_nodes.push_back(j);
        }
      }
      node_start[end_row - first_row] = chunk_nodes.size();
      chunk_centre.resize(chunk_nodes.size());
      {
        const double t_centres = wall_clock();
        int count = 0;
        Vec2 lane_x[L];
        const std::int32_t* lane_nodes[L];
        std::size_t lane_size[L];
        double* lane_phi[L];
        MlsBasis lane_basis[L];
        std::int64_t lane_row[L];
        const auto fit = [&] {
          mls_centres(count, lane_x, lane_nodes, lane_size, P.position, domain, rs, geo.mls, scratch,
                      lane_phi, lane_basis);
          for (int l = 0; l < count; ++l) centre_basis[lane_row[l] - first_row] = lane_basis[l];
          count = 0;
        };
        for (std::int64_t r = first_row; r < end_row; ++r) {
          const std::int64_t i = particle_of[r];
          if (P.kind[i] != Kind::fluid || P.is_interface(i)) continue;
          const std::size_t at = node_start[r - first_row];
          lane_x[count] = P.position[i];
          lane_nodes[count] = chunk_nodes.data() + at;
          lane_size[count] = node_start[r - first_row + 1] - at;
          lane_phi[count] = chunk_centre.data() + at;
          lane_row[count] = r;
          if (++count == L) fit();
        }
        if (count > 0) fit();
        mls_seconds += wall_clock() - t_centres;
      }
      for (std::int64_t r = first_row; r < end_row; ++r) {
        const std::int64_t i = particle_of[r];
        const int a = phase_of[r];
        const double rho = spec_.fluids[a].density;
        const std::size_t node_at = node_start[r - first_row];
        const std::span<const std::int32_t> nodes(chunk_nodes.data() + node_at,
                                                  node_start[r - first_row + 1] - node_at);
        const std::size_t m = nodes.size();
        lhs.resize(m);
        centre.resize(m);
        flux.resize(m);
        Row& row = row_buffer;
        Row& crow = centre_row_buffer;
        row.clear();
        crow.clear();
        bool identity_centre = false;
        if (P.kind[i] == Kind::fluid && P.is_interface(i)) {
          // Interface particle, seed Eqs. (20) (a = 1, "k") and (21) (a = 0, "l"), method-notes §5.3:
          //   W p_a(r0) - sum_j Phi_j p_j / rho_j = -F_r' - F_v -/+ F_n,
          // with linear MLS shape functions over the neighbours of both phases (not r0 itself),
          // each entering with its own-phase pressure.
          offsets.clear();
          scratch.nodes.clear();
          for (std::int32_t j : nb.of(i)) {
            if (P.kind[j] == Kind::dummy) continue;
            const Vec2 d = domain.delta(P.position[i], P.position[j]);
            if (d.squaredNorm() >= rs * rs) continue;
            offsets.push_back(d);
            scratch.nodes.push_back(j);
          }
          phi.resize(offsets.size());
          const double t_mls = wall_clock();
          const MlsReport mr = mls_shape(offsets, rs, linear_mls, phi);
          mls_seconds += wall_clock() - t_mls;
          if (mr.basis == MlsBasis::none) {
            fail(P.id[i], "interface particle without neighbours");
            continue;
          }
          if (mr.basis != MlsBasis::linear) ++fallback_rows;
          double s_side[2] = {0.0, 0.0};
          Vec2 d_side[2] = {Vec2::Zero(), Vec2::Zero()};
          double w_sum = 0.0;
          for (std::size_t k = 0; k < offsets.size(); ++k) {
            const std::int32_t j = scratch.nodes[k];
            const int b = P.phase[j];
            s_side[b] += phi[k];
            d_side[b] += phi[k] * offsets[k];
            const double c = phi[k] / spec_.fluids[b].density;
            row.emplace_back(slot[j][b], -c);
          }
          for (int b = 0; b < 2; ++b) w_sum += s_side[b] / spec_.fluids[b].density;
          row.emplace_back(r, w_sum);
          // F_r' = (g - F_u) . (D_l + D_k), F_u lagged one step (seed).
          const double f_r = (spec_.gravity - state_.acceleration[i]).dot(d_side[0] + d_side[1]);
          double f_v = 0.0, jump = 0.0;
          const Vec2& nrm = geometry.normal[i];
          if (high_viscosity) {
            for (int b = 0; b < 2; ++b) {
              const Fluid& fb = spec_.fluids[b];
              f_v += (fb.viscosity / fb.density) * lap_side[i][b].dot(d_side[b]);
              // tau_b,n = 2 mu_b n . (grad u)_b . n
              const double tau = 2.0 * fb.viscosity * nrm.dot(grad_side[i][b] * nrm);
              jump += b == 0 ? tau : -tau;
            }
          }
          jump += sigma * geometry.kappa[i];  // J = p_0 - p_1
          const double f_n = a == 1 ? -jump * s_side[0] / spec_.fluids[0].density
                                    : jump * s_side[1] / spec_.fluids[1].density;
          rhs[r] = -f_r - f_v + f_n;
          identity_centre = true;
        } else if (P.kind[i] == Kind::fluid) {
          const double t_mls = wall_clock();
          const MlsBasis worst =
              mlpgr_row(P.position[i], P.position, domain, nodes, geo, scratch, lhs, centre, flux,
                        chunk_centre.data() + node_at, centre_basis[r - first_row]);
          mls_seconds += wall_clock() - t_mls;
          if (worst != MlsBasis::quadratic) ++fallback_rows;
          double b = 0.0;
          for (std::size_t k = 0; k < m; ++k) b += flux[k].dot(u_star[nodes[k]]);
          b *= rho * ri / (2.0 * dt);
          for (std::size_t k = 0; k < m; ++k) {
            if (lhs[k] == 0.0) continue;
            const Ref q = ref(nodes[k], a);
            row.emplace_back(q.column, lhs[k]);
            b -= lhs[k] * q.offset;
          }
          rhs[r] = b;
          row.emplace_back(lambda_column, -0.25 * ri * ri);
        } else {
          // Wall particle: Neumann row n . grad p_a = rho_a g . n with the one-sided quadratic
          // least-squares gradient over fluid and wall neighbours of phase a (SFDI if that is singular).
          offsets.clear();
          std::vector<std::int32_t>& used = scratch.nodes;
          used.clear();
          for (std::size_t k = 1; k < m; ++k) {
            const std::int32_t j = nodes[k];
            if (P.kind[j] == Kind::dummy) continue;
            const Vec2 d = domain.delta(P.position[i], P.position[j]);
            if (d.squaredNorm() >= rs * rs) continue;
            offsets.push_back(d);
            used.push_back(j);
          }
          grad.resize(offsets.size());
          const double t_mls = wall_clock();
          bool ok = wls_quadratic(offsets, rs, grad, {});
          if (!ok) ok = sfdi_gradient(offsets, rs, grad);
          mls_seconds += wall_clock() - t_mls;
          if (!ok) {
            // Last resort: the SFDI gradient over the whole neighbour list.
            offsets.clear();
            used.clear();
            for (std::size_t k = 1; k < m; ++k) {
              if (P.kind[nodes[k]] == Kind::dummy) continue;
              offsets.push_back(domain.delta(P.position[i], P.position[nodes[k]]));
              used.push_back(nodes[k]);
            }
            grad.resize(offsets.size());
            ok = sfdi_gradient(offsets, 1.0001 * (rs + ri), grad);
          }
          if (!ok) {
            // No usable stencil (only wall particles of this phase nearby, on a line): tie the
            // pressure to the nearest particle of the phase hydrostatically,
            // p_w - p_j = rho_a g . (x_w - x_j).
            std::int32_t nearest = -1;
            double best = std::numeric_limits<double>::infinity();
            for (std::size_t k = 1; k < m; ++k) {
              const std::int32_t j = nodes[k];
              if (P.kind[j] == Kind::dummy) continue;
              const double d2 = domain.delta(P.position[i], P.position[j]).squaredNorm();
              if (d2 < best) {
                best = d2;
                nearest = j;
              }
            }
            if (nearest < 0) {
              fail(P.id[i], "singular Neumann stencil at wall particle");
              continue;
            }
            row.emplace_back(r, 1.0);
            row.emplace_back(slot[nearest][a], -1.0);
            rhs[r] = rho * spec_.gravity.dot(domain.delta(P.position[nearest], P.position[i]));
            identity_centre = true;
          } else {
            const Vec2& nrm = walls_.normal[i];
            double diag = 0.0;
            for (std::size_t k = 0; k < used.size(); ++k) {
              const double c = grad[k].dot(nrm);
              row.emplace_back(slot[used[k]][a], c);
              diag -= c;
            }
            row.emplace_back(r, diag);
            rhs[r] = rho * spec_.gravity.dot(nrm);
            // A stencil cut by the interface as well as by the wall can lose the row's diagonal
            // (see weighted_wall_row); healthy one-sided rows have |diag| / sum |c| >= 0.3.
            double off = 0.0;
            for (std::size_t k = 0; k + 1 < row.size(); ++k) off += std::abs(row[k].second);
            Row mean;
            if (std::abs(diag) < kMinWallDominance * off && at_contact_line(i, a) &&
                weighted_wall_row(i, a, nodes, mean, rhs[r])) {
              row.swap(mean);
              identity_centre = true;
              ++fallback_rows;
            }
            if (!identity_centre) {
              const double t_centre = wall_clock();
              mls_at(P.position[i], P.position, domain, nodes, rs, geo.mls, scratch, centre);
              mls_seconds += wall_clock() - t_centre;
            }
          }
        }
        if (identity_centre) {
          // The unknown is the pressure itself (a Dirichlet value for each phase's PPE).
          crow.emplace_back(r, 1.0);
        } else {
          // Centre shape functions: the physical pressure p_i = p^h(x_i) after the solve.
          double cc = 0.0;
          for (std::size_t k = 0; k < m; ++k) {
            if (centre[k] == 0.0) continue;
            const Ref q = ref(nodes[k], a);
            crow.emplace_back(q.column, centre[k]);
            cc += centre[k] * q.offset;
          }
          centre_const[r] = cc;
        }
        merge_row(row);
        merge_row(crow);
        row_size[r] = static_cast<std::int64_t>(row.size());
        centre_row_size[r] = static_cast<std::int64_t>(crow.size());
        Row& rows_of_chunk = chunk_rows[chunk];
        rows_of_chunk.insert(rows_of_chunk.end(), row.begin(), row.end());
        Row& centre_rows_of_chunk = chunk_centre_rows[chunk];
        centre_rows_of_chunk.insert(centre_rows_of_chunk.end(), crow.begin(), crow.end());
      }
    }
  }
  if (failed_id >= 0) {
    throw NumericalError(where(state_, dt) + ": " + failed_what + " " + std::to_string(failed_id));
  }
  rep.rows_with_fallback = fallback_rows;
  Row& lambda_row = chunk_rows[lambda_column / kRowChunk];  // row np, the last one
  lambda_row.reserve(lambda_row.size() + static_cast<std::size_t>(np));
  for (std::int64_t r = 0; r < np; ++r) lambda_row.emplace_back(r, 1.0 / static_cast<double>(np));
  row_size[lambda_column] = np;

  SparseMatrix a = to_csr(chunk_rows, row_size, nu), c = to_csr(chunk_centre_rows, centre_row_size, nu);
  rep.timings.mls = std::min(mls_seconds / assembly_threads, wall_clock() - t0);
  rep.timings.assembly = wall_clock() - t0 - rep.timings.mls;

  // 6. Solve, warm-started from the last nodal pressures (a new interface slot starts from the
  //    particle's own-phase value), shifted to a zero mean: the stored ones are at the output level
  //    (p = 0 at the reference wall particle), and the mean row of the bordered system would
  //    otherwise start with the whole hydrostatic level as its residual (10^4 times ||b|| on the
  //    bubble, so the solve began further from the solution than from zero).
  //    With method.pressure_extrapolation each slot adds its particle's increment p^n - p^{n-1}
  //    where the step before left p^{n-1} (State::nodal_pressure_previous), so an own-phase slot
  //    starts from 2 p^n - p^{n-1}: the bubble at dx = 1/80 to t = 0.5 took 11.9 instead of 14.3
  //    GMRES iterations per step (docs/method.md §3). An other-phase slot has no previous value of
  //    its own and takes the own-phase increment (the jump between the two pressures changes
  //    little in a step): 8.93 -> 8.48 iterations per step to t = 0.6.
  t0 = wall_clock();
  Eigen::VectorXd x(nu);
  double guess_mean = 0.0;
  const bool extrapolate = spec_.method.pressure_extrapolation && !state_.nodal_pressure_previous.empty();
  for (std::int64_t r = 0; r < np; ++r) {
    const std::int64_t i = particle_of[r];
    const bool own = phase_of[r] == P.phase[i];
    const bool had_other = state_.particles.is_interface(i) && state_.particles.phase[i] == P.phase[i];
    x[r] = own || !had_other ? state_.nodal_pressure[i] : state_.nodal_pressure_other[i];
    if (extrapolate) x[r] += state_.nodal_pressure[i] - state_.nodal_pressure_previous[i];
    guess_mean += x[r];
  }
  guess_mean /= static_cast<double>(std::max<std::int64_t>(np, 1));
  for (std::int64_t r = 0; r < np; ++r) x[r] -= guess_mean;
  x[lambda_column] = 0.0;
  SolverOptions so = solver_options(spec_.method.solver);
  so.tolerance = spec_.method.solver_tolerance;
  so.max_iterations = spec_.method.solver_max_iterations;
  // The multigrid hierarchy of an earlier step serves while it is younger than
  // method.preconditioner_reuse steps and was built for the same unknowns (the same slots, in the
  // same order); it lives in state_.preconditioner, so a resumed run rebuilds the same one.
  //    With method.preconditioner_remap, when the unknowns have changed since (a remeshing, other
  //    interface particles), the hierarchy is remapped onto them (AmgHierarchy::remap: each unknown
  //    takes the prolongation row of the build's nearest unknown of its phase) instead of built
  //    again, within the same age limit.
  PreconditionerSource source;
  std::vector<std::int64_t> origin;  // of a remap
  const bool keep_hierarchy = so.kind == LinearSolverKind::gmres_amg && spec_.method.preconditioner_reuse > 1;
  if (keep_hierarchy) {
    source.layout.resize(static_cast<std::size_t>(np));
    for (std::int64_t r = 0; r < np; ++r) source.layout[r] = 2 * particle_of[r] + phase_of[r];
    const PreconditionerSource& kept = state_.preconditioner;
    const bool young = !kept.empty() && state_.step + 1 - kept.step < spec_.method.preconditioner_reuse;
    const bool same = young && kept.layout == source.layout;
    const bool remap = young && !same && spec_.method.preconditioner_remap && kept.can_remap();
    if ((same || remap) && (hierarchy_step_ != kept.step || hierarchy_remap_step_ != kept.remap_step)) {
      hierarchy_step_ = hierarchy_remap_step_ = -1;
      if (hierarchy_.build(kept.matrix)) {
        if (kept.remap_step >= 0) hierarchy_.remap(kept.remap_matrix, kept.remap_origin);
        if (!hierarchy_.empty()) {
          hierarchy_step_ = kept.step;
          hierarchy_remap_step_ = kept.remap_step;
        }
      }
    }
    const bool held = hierarchy_step_ == kept.step && hierarchy_remap_step_ == kept.remap_step;
    if (remap && held) {
      std::vector<Vec2> position(static_cast<std::size_t>(np));
      for (std::int64_t r = 0; r < np; ++r) position[r] = P.position[particle_of[r]];
      origin = remap_origins(kept, position, phase_of, domain, dx);
      so.remap = &origin;
    }
    so.hierarchy = &hierarchy_;
    so.reuse_hierarchy = (same || remap) && held;
    so.reuse_max_iterations = 2 * kept.iterations + 10;
  }
  const Eigen::VectorXd guess = x;
  rep.solve = solve_linear(a, rhs, x, so);
  bool same_source = false;  // the kept source serves on (state_.preconditioner stays)
  int extra = 0;             // ... and this solve's iterations beyond its build solve's
  if (keep_hierarchy) {
    // It holds this matrix's hierarchy now, or the kept one remapped onto this matrix.
    if (rep.solve.hierarchy_built || so.remap != nullptr) hierarchy_step_ = hierarchy_remap_step_ = -1;
    const PreconditionerSource& kept = state_.preconditioner;
    extra = std::max(rep.solve.iterations - kept.iterations, 0);
    if (rep.solve.hierarchy_built && rep.solve.ok) {
      source.matrix = a;  // equilibrated by the solve, as the hierarchy saw it
      source.step = state_.step + 1;
      // The iterations with it (after the kept one's budget, when that one did not converge).
      source.iterations = rep.solve.iterations - (rep.solve.hierarchy_rebuilt ? so.reuse_max_iterations : 0);
      if (spec_.method.preconditioner_remap) {  // where a remap looks for origins
        source.build_phase.resize(static_cast<std::size_t>(np));
        source.build_position.resize(static_cast<std::size_t>(np));
        for (std::int64_t r = 0; r < np; ++r) {
          source.build_phase[r] = static_cast<std::uint8_t>(phase_of[r]);
          source.build_position[r] = P.position[particle_of[r]];
        }
      }
      hierarchy_step_ = source.step;
    } else if (rep.solve.ok && extra * (kept.uses + 1) < kSetupIterations + kept.extra) {
      // Building a hierarchy costs about kSetupIterations GMRES iterations; one kept for m
      // solves has cost (kSetupIterations + extra iterations) / (m + 1) per solve. It serves on
      // while a solve's extra iterations stay below that mean, since each such solve lowers it.
      same_source = true;
    } else {
      // Retired (the particles have moved too far from the matrix it was built from) or failed:
      // the next step builds a new one.
      source = PreconditionerSource{};
    }
  } else {
    source = PreconditionerSource{};
  }
  if (!rep.solve.ok && so.kind != LinearSolverKind::umfpack && spec_.method.solver_fallback) {
    // A Krylov solve can break down on these non-symmetric systems (BiCGSTAB/ILUT did on coarse
    // channels); the direct solver then decides, and the report says so.
    const std::string why = rep.solve.message;
    x = guess;
    so.kind = LinearSolverKind::umfpack;
    so.hierarchy = nullptr;
    rep.solve = solve_linear(a, rhs, x, so);
    rep.solve.fell_back = true;
    rep.solve.message = "the iterative solve failed (" + why + "); " + (rep.solve.ok ? "solved with UMFPACK" : rep.solve.message);
  }
  rep.timings.solve = wall_clock() - t0;
  if (!rep.solve.ok) throw NumericalError(where(state_, dt) + ": pressure solve failed: " + rep.solve.message);

  // 7. Physical pressures p_i = p^h(x_i) per slot, gradient per phase and correction, seed Eq. (5):
  //    u^{n+1} = u* + dt g - dt grad p_a / rho_a, with phase-a values only (one-sided at the interface).
  t0 = wall_clock();
  const Eigen::VectorXd p_unknowns = c * x;
  std::vector<double> slot_pressure(np);
  for (std::int64_t r = 0; r < np; ++r) slot_pressure[r] = p_unknowns[r] + centre_const[r];
  if (reference >= 0) {
    const double level = slot_pressure[slot[reference][P.phase[reference]]];
    for (std::int64_t r = 0; r < np; ++r) {
      slot_pressure[r] -= level;
      x[r] -= level;
    }
  }
  const auto pressure_of = [&](std::int32_t j, int a) {
    const Ref q = ref(j, a);
    return slot_pressure[q.column] + q.offset;
  };
  ParticleSet next = P;
  std::vector<Vec2> pressure_acceleration(implicit_viscous ? n : 0, Vec2::Zero());
  bool gradient_failed = false;
  constexpr double gradient_max_condition = 30.0;
  // The second-order position update (step 8) takes the velocity gradient with the same SFDI
  // weights, kept per neighbour-list entry (zero where a neighbour is not in the stencil).
  const bool second_order = spec_.method.position_update == PositionUpdate::second_order;
  std::vector<Vec2> gradient_weight(second_order ? nb.indices.size() : 0, Vec2::Zero());
#pragma omp parallel
  {
    std::vector<Vec2> offsets, coeff;
    std::vector<std::int64_t> entry;  // the neighbour-list entries in the stencil
#pragma omp for schedule(dynamic, 64)
    for (std::int64_t i = 0; i < n; ++i) {
      if (P.kind[i] != Kind::fluid) continue;
      const int a = P.phase[i];
      // The SFDI weights vanish at rg; where particles have stretched along one direction (near
      // stagnation points) the moment matrix then loses that direction and the coefficients blow
      // up. Widen the radius, up to the neighbour-list radius, until it is well conditioned.
      bool ok = false;
      for (double radius = rg;; radius = std::min(1.25 * radius, rs + ri)) {
        offsets.clear();
        entry.clear();
        for (std::int64_t k = nb.offsets[i]; k < nb.offsets[i + 1]; ++k) {
          const std::int32_t j = nb.indices[k];
          if (ref(j, a).column < 0) continue;
          const Vec2 d = domain.delta(P.position[i], P.position[j]);
          if (d.squaredNorm() >= radius * radius) continue;
          offsets.push_back(d);
          entry.push_back(k);
        }
        coeff.resize(offsets.size());
        const bool last = radius >= rs + ri;
        ok = sfdi_gradient(offsets, radius, coeff, last ? 1e12 : gradient_max_condition);
        if (ok || last) break;
      }
      if (!ok) {
#pragma omp atomic write
        gradient_failed = true;
        continue;
      }
      if (second_order) {
        for (std::size_t k = 0; k < entry.size(); ++k) gradient_weight[entry[k]] = coeff[k];
      }
      const double pi = pressure_of(static_cast<std::int32_t>(i), a);
      Vec2 gp = Vec2::Zero();
      for (std::size_t k = 0; k < entry.size(); ++k) {
        gp += coeff[k] * (pressure_of(nb.indices[entry[k]], a) - pi);
      }
      const double rho = spec_.fluids[a].density;
      next.velocity[i] = u_star[i] + dt * spec_.gravity - (dt / rho) * gp;
      if (implicit_viscous) pressure_acceleration[i] = (next.velocity[i] - u_diffused[i]) / dt;
    }
  }
  if (gradient_failed) throw NumericalError(where(state_, dt) + ": singular pressure-gradient stencil");
  apply_wall_velocity(next, walls_, domain, nb.offsets, nb.indices, rs);

  // 8. Positions. First order: x^{n+1} = x^n + dt u^{n+1} (method-notes §1). Second order (the
  //    default, docs/method.md §1): x^{n+1} = x^n + dt u + (dt^2 / 2) (grad u) u with u = u^{n+1},
  //    the Taylor form of the midpoint rule through the field u^{n+1}, made divergence-free on the
  //    particles at x^n. The first-order map changes the area of a material region by
  //    dt^2 int det(grad u) per step (a vortex grows); this one by O(dt^4) in a linear field. The
  //    gradient has the correction's SFDI weights over the particle's own phase (dummies take their
  //    wall particle's velocity); the term is capped at half of dt |u| where a stencil is poor.
  std::vector<Vec2> displacement(n, Vec2::Zero());
#pragma omp parallel for schedule(dynamic, 128)
  for (std::int64_t i = 0; i < n; ++i) {
    if (P.kind[i] != Kind::fluid) continue;
    const Vec2 ui = next.velocity[i];
    displacement[i] = dt * ui;
    if (!second_order) continue;
    Eigen::Matrix2d grad_u = Eigen::Matrix2d::Zero();  // (r, c): d u_r / d x_c
    for (std::int64_t k = nb.offsets[i]; k < nb.offsets[i + 1]; ++k) {
      const Vec2& w = gradient_weight[k];
      if (w.x() == 0.0 && w.y() == 0.0) continue;
      const std::int32_t j = nb.indices[k];
      const Vec2& uj = P.kind[j] == Kind::dummy ? next.velocity[walls_.anchor[j]] : next.velocity[j];
      grad_u += (uj - ui) * w.transpose();
    }
    Vec2 extra = (0.5 * dt * dt) * (grad_u * ui);
    const double cap = 0.5 * dt * ui.norm();
    if (extra.norm() > cap) extra *= cap / extra.norm();
    displacement[i] += extra;
  }
  for (std::int64_t i = 0; i < n; ++i) {
    const int own = P.phase[i];
    next.pressure[i] = pressure_of(static_cast<std::int32_t>(i), own);
    const bool two = phases == 2 && ref(static_cast<std::int32_t>(i), 1 - own).column >= 0 &&
                     (P.kind[i] != Kind::dummy || slot[walls_.anchor[i]][1 - own] >= 0);
    next.pressure_other[i] = two ? pressure_of(static_cast<std::int32_t>(i), 1 - own) : 0.0;
    if (!std::isfinite(next.pressure[i]) || !std::isfinite(next.pressure_other[i]) ||
        !next.velocity[i].allFinite()) {
      throw NumericalError(where(state_, dt) + ": non-finite pressure or velocity at particle " +
                           std::to_string(P.id[i]));
    }
    if (P.kind[i] != Kind::fluid) continue;
    Vec2 xn = domain.wrap(P.position[i] + displacement[i]);
    const bool outside = (!domain.periodic_x && (xn.x() < domain.min.x() || xn.x() > domain.max.x())) ||
                         (!domain.periodic_y && (xn.y() < domain.min.y() || xn.y() > domain.max.y()));
    if (outside) {
      std::ostringstream o;
      o << where(state_, dt) << ": particle " << P.id[i] << " left the domain at (" << xn.x() << ", " << xn.y()
        << ")";
      throw NumericalError(o.str());
    }
    next.position[i] = xn;
  }
  if (spec_.method.shifting) {
    // The cached wide lists (step_neighbours) hold every pair within 2 dx now unless a particle
    // moved by more than half their margin since they were built: filtered, they are the search's
    // result.
    NeighbourList moved;
    if (!narrow_neighbours(wide_neighbours_, wide_radius_, wide_positions_, next.position, domain, 2.0 * dx,
                           moved)) {
      moved = find_neighbours(next.position, domain, 2.0 * dx);
    }
    shift_particles(next, domain, moved, dx, dt, spec_.method.shifting_coefficient);
  }
  // The largest fluid-particle move of the step, shifting included, when method.remesh_travel reads it.
  const bool by_travel = spec_.method.remesh_travel > 0.0;
  double largest_move = 0.0;
  if (by_travel) {
    double largest_move2 = 0.0;
#pragma omp parallel for schedule(static) reduction(max : largest_move2)
    for (std::int64_t i = 0; i < n; ++i) {
      if (P.kind[i] == Kind::fluid)
        largest_move2 = std::max(largest_move2, domain.delta(P.position[i], next.position[i]).squaredNorm());
    }
    largest_move = std::sqrt(largest_move2);
  }
  std::vector<Vec2> acceleration(n, Vec2::Zero());
  for (std::int64_t i = 0; i < n; ++i) acceleration[i] = (next.velocity[i] - P.velocity[i]) / dt;
  std::vector<double> nodal(n, 0.0), nodal_other(n, 0.0);
  for (std::int64_t r = 0; r < np; ++r) {
    const std::int64_t i = particle_of[r];
    (phase_of[r] == P.phase[i] ? nodal : nodal_other)[i] = x[r];
  }
  // The pressures this step started from become the previous ones, when they came from a solve
  // (not the initial state's). When they came from a remeshing's interpolation instead
  // (State::pressure_interpolated), the increment it carried serves once more: previous =
  // p^{n+1} - (p^n - p^{n-1}), because p^{n+1} - p^n would hold the interpolation's error. The
  // three steps after a remeshing, bubble at dx = 1/80 to t = 0.6 on 2 threads: 9.43 / 10.02 /
  // 8.25 GMRES iterations with p^{n+1} - p^n, 9.27 / 8.84 / 8.05 with this (7.0 to 7.4 in the
  // other steps).
  if (spec_.method.pressure_extrapolation && state_.step > 0) {
    if (state_.pressure_interpolated && state_.nodal_pressure_previous.size() == nodal.size()) {
      for (std::size_t i = 0; i < nodal.size(); ++i)
        state_.nodal_pressure_previous[i] = nodal[i] - (state_.nodal_pressure[i] - state_.nodal_pressure_previous[i]);
    } else {
      state_.nodal_pressure_previous = std::move(state_.nodal_pressure);
    }
  } else {
    state_.nodal_pressure_previous.clear();
  }
  state_.pressure_interpolated = false;
  state_.nodal_pressure = std::move(nodal);
  state_.nodal_pressure_other = std::move(nodal_other);
  if (same_source) {
    PreconditionerSource& kept = state_.preconditioner;
    kept.uses += 1;
    kept.extra += extra;
    if (so.remap != nullptr) {
      kept.layout = std::move(source.layout);
      kept.remap_step = state_.step + 1;
      kept.remap_matrix = a;  // equilibrated, as the remap saw it
      kept.remap_origin = std::move(origin);
      hierarchy_step_ = kept.step;
      hierarchy_remap_step_ = kept.remap_step;
    }
  } else {
    state_.preconditioner = std::move(source);
  }
  state_.particles = std::move(next);
  state_.acceleration = std::move(acceleration);
  state_.pressure_acceleration = std::move(pressure_acceleration);
  state_.time += dt;
  state_.step += 1;
  state_.dt = dt;
  state_.remesh_travel += largest_move;  // stays 0 when remeshing goes by step count
  const bool remesh_now =
      by_travel ? state_.remesh_travel >= spec_.method.remesh_travel * dx
                : spec_.method.remesh_interval > 0 && state_.step % spec_.method.remesh_interval == 0;
  if (remesh_now) {
    state_.remesh_travel = 0.0;  // also when the remeshing is skipped: it is tried again a travel later
    PreconditionerSource kept_source = std::move(state_.preconditioner);  // (a remeshing makes a new state)
    if (two_phase_) {
      remesh_two_phase(rep);
    } else {
      remesh(state_, spec_);
    }
    // The particles are new: the next solve builds its multigrid hierarchy afresh, or remaps the
    // kept one onto them with method.preconditioner_remap (a remeshing may keep the count and the
    // order of the unknowns, so the layout test would not see it).
    state_.preconditioner = std::move(kept_source);
    if (rep.remeshed >= 0) {
      if (spec_.method.preconditioner_remap) {
        state_.preconditioner.layout.clear();
      } else {
        state_.preconditioner = PreconditionerSource{};
      }
    }
  }
  rep.interface_particles = 0;
  for (std::int64_t i = 0; i < n; ++i) rep.interface_particles += P.is_interface(i) ? 1 : 0;
  rep.one_sided_fallbacks = one_sided_fallbacks;
  rep.tangential_fallbacks = tangential_fallbacks;
  rep.failed_curvature_fits = geometry.failed_fits;
  rep.timings.correction = wall_clock() - t0;
  rep.timings.total = wall_clock() - t_start;
  report_ = rep;
  return report_;
}

void Simulation::implicit_viscous_velocity(const ParticleSet& P, const NeighbourList& nb, double dt,
                                           std::vector<Vec2>& u_star, StepReport& rep) {
  // The viscous term at the end of the step: v - dt nu lap v = u^n + dt q predicts u^{n+1} by
  // backward Euler with the last step's q, its acceleration less its diffusion (g - grad p / rho,
  // and the tangential-stress balance's change; State::pressure_acceleration, 0 before the first
  // step), and u* = u^n + dt nu lap v = v - dt q. The stencils are the explicit
  // Laplacian's (velocity_laplacian), the wall particles' velocities known, nu the explicit
  // step's (viscous_nu). One matrix, two right sides; BiCGSTAB with a
  // diagonal preconditioner from u^n + dt F_u.
  const std::int64_t n = static_cast<std::int64_t>(P.size());
  const double rs = spec_.method.support_radius * spec_.spacing;
  LaplacianStencils st;
  laplacian_stencils(P, spec_.domain, nb, rs, st);
  std::vector<std::int64_t> unknown(n, -1);
  std::int64_t m = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    u_star[i] = P.velocity[i];
    if (P.kind[i] == Kind::fluid) unknown[i] = m++;
  }
  if (m == 0) return;
  // Row r of unknown particle i: (1 + c sum_k w_k) v_i - c sum_k w_k v_k over its fluid stencil
  // particles k, c = dt nu_i; the wall particles' terms go to the right side. Filled in parallel
  // into compressed rows, each sorted by column.
  std::vector<std::int64_t> start(static_cast<std::size_t>(m) + 1, 0);
  for (std::int64_t i = 0; i < n; ++i) {
    if (unknown[i] < 0) continue;
    std::int64_t entries = 1;
    for (std::int64_t k = st.offsets[i]; k < st.offsets[i + 1]; ++k)
      entries += unknown[st.index[k]] >= 0 ? 1 : 0;
    start[unknown[i] + 1] = entries;
  }
  for (std::int64_t r = 0; r < m; ++r) start[r + 1] += start[r];
  SparseMatrix a(m, m);
  a.resizeNonZeros(start[m]);
  auto* outer = a.outerIndexPtr();
  auto* inner = a.innerIndexPtr();
  double* value = a.valuePtr();
  for (std::int64_t r = 0; r <= m; ++r) outer[r] = static_cast<SparseMatrix::StorageIndex>(start[r]);
  Eigen::MatrixX2d b(m, 2), guess(m, 2);
  std::vector<Vec2> shift(m, Vec2::Zero());  // dt q per unknown
#pragma omp parallel for schedule(dynamic, 256)
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t r = unknown[i];
    if (r < 0) continue;
    const double c = dt * viscous_nu(spec_, P, i);
    double diagonal = 1.0;
    Vec2 rhs = P.velocity[i];
    if (!state_.pressure_acceleration.empty()) {
      shift[r] = dt * state_.pressure_acceleration[i];
      rhs += shift[r];
    }
    std::int64_t at = start[r];
    for (std::int64_t k = st.offsets[i]; k < st.offsets[i + 1]; ++k) {
      const std::int32_t j = st.index[k];
      const double w = c * st.weight[k];
      diagonal += w;
      if (unknown[j] >= 0) {
        inner[at] = static_cast<SparseMatrix::StorageIndex>(unknown[j]);
        value[at++] = -w;
      } else {
        rhs += w * P.velocity[j];  // a wall particle: its velocity carries the wall condition
      }
    }
    inner[at] = static_cast<SparseMatrix::StorageIndex>(r);
    value[at++] = diagonal;
    // Insertion sort of the row by column (a stencil holds each particle once).
    for (std::int64_t e = start[r] + 1; e < at; ++e) {
      const auto col = inner[e];
      const double v = value[e];
      std::int64_t to = e;
      for (; to > start[r] && inner[to - 1] > col; --to) {
        inner[to] = inner[to - 1];
        value[to] = value[to - 1];
      }
      inner[to] = col;
      value[to] = v;
    }
    b.row(r) = rhs.transpose();
    guess.row(r) = (P.velocity[i] + dt * state_.acceleration[i]).transpose();
  }
  Eigen::BiCGSTAB<SparseMatrix, Eigen::DiagonalPreconditioner<double>> solver;
  solver.setTolerance(kViscousTolerance);
  solver.setMaxIterations(1000);
  solver.compute(a);
  Eigen::MatrixX2d x(m, 2);
  rep.viscous_iterations = 0;
  for (int c = 0; c < 2; ++c) {
    if (b.col(c).isZero(0.0)) {  // at rest (Eigen's BiCGSTAB reports its maximum iterations for b = 0)
      x.col(c).setZero();
      continue;
    }
    x.col(c) = solver.solveWithGuess(b.col(c), guess.col(c));
    rep.viscous_iterations += static_cast<int>(solver.iterations());
    if (solver.info() != Eigen::Success || !x.col(c).allFinite()) {
      std::ostringstream o;
      o << where(state_, dt) << ": the implicit viscous solve (velocity component " << c
        << ") did not converge: relative residual " << solver.error() << " after " << solver.iterations()
        << " iterations";
      throw NumericalError(o.str());
    }
  }
  for (std::int64_t i = 0; i < n; ++i) {
    if (unknown[i] >= 0) u_star[i] = x.row(unknown[i]).transpose() - shift[unknown[i]];
  }
}

void Simulation::step_neighbours(std::span<const Vec2> positions, double radius, NeighbourList& out) {
  if (narrow_neighbours(wide_neighbours_, wide_radius_, wide_positions_, positions, spec_.domain, radius,
                        out))
    return;
  wide_radius_ = radius + kNeighbourSkin * spec_.spacing;
  find_neighbours(positions, spec_.domain, wide_radius_, wide_neighbours_);
  wide_positions_.assign(positions.begin(), positions.end());
  if (!narrow_neighbours(wide_neighbours_, wide_radius_, wide_positions_, positions, spec_.domain, radius,
                         out)) {
    find_neighbours(positions, spec_.domain, radius, out);  // not reached: nothing has moved
  }
}

void Simulation::remesh_two_phase(StepReport& rep) {
  // The interface of the new positions, identified as the next step would (interface.hpp); the
  // state keeps the flags of the solve that gave its pressures, which the interpolation needs.
  const Domain& domain = spec_.domain;
  const double dx = spec_.spacing;
  const int layer = interface_layer_phase(spec_.fluids);
  ParticleSet cur = state_.particles;
  NeighbourList nb;
  step_neighbours(cur.position, (spec_.method.support_radius + spec_.method.subdomain_radius) * dx, nb);
  identify_interface(cur, domain, nb, spec_.fluids, dx, spec_.method.interface_radius * dx,
                     spec_.method.interface_threshold, layer);
  const InterfaceGeometry geometry = interface_geometry(cur, domain, nb, spec_.method.curvature_radius * dx,
                                                        spec_.method.curvature_smoothing * dx);
  const InterfaceRemeshReport r = remesh_interface(state_, spec_, cur, geometry.normal, layer);
  if (r.done) {
    setup_walls();
    rep.remeshed = 1;
  } else {
    rep.remeshed = -1;
    rep.remesh_skipped = r.skipped;
  }
}

}  // namespace mlpgr
