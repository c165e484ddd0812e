#include "mlpgr/simulation.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <utility>

#include "mlpgr/errors.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/pressure_equation.hpp"
#include "mlpgr/remeshing.hpp"
#include "mlpgr/shifting.hpp"
#include "mlpgr/viscous.hpp"
#include "mlpgr/wls.hpp"

namespace mlpgr {

namespace {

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
void merge_row(Row& row) {
  std::stable_sort(row.begin(), row.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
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

}  // namespace

State Simulation::initial_state(const CaseSpec& spec) {
  State s;
  s.particles = build_particles(spec, dummy_layers_for(spec.method));
  const std::size_t n = s.particles.size();
  s.acceleration.assign(n, Vec2::Zero());
  s.nodal_pressure.assign(n, 0.0);
  s.nodal_pressure_other.assign(n, 0.0);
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
  if (std::count(used.begin(), used.end(), 1) > 1) {
    throw InputError("Simulation: this build steps one fluid only; the two-phase interface treatment is not "
                     "implemented yet");
  }
  // A period shorter than twice the neighbour radius would let a particle meet another from both
  // sides at once; the minimum image then drops one of the two and the stencils are wrong.
  const double reach = 2.0 * (spec_.method.support_radius + spec_.method.subdomain_radius) * spec_.spacing;
  const Vec2 length = spec_.domain.length();
  if ((spec_.domain.periodic_x && !(length.x() > reach)) || (spec_.domain.periodic_y && !(length.y() > reach))) {
    throw InputError("Simulation: a periodic extent must exceed 2 (support_radius + subdomain_radius) spacings = " +
                     std::to_string(reach));
  }
  walls_ = classify_walls(state_.particles, spec_.domain, spec_.boundaries, spec_.spacing);
  // The highest wall particle, leftmost among equals (walls never move).
  const ParticleSet& p = state_.particles;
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
  const ParticleSet& P = state_.particles;
  const Domain& domain = spec_.domain;
  const std::int64_t n = static_cast<std::int64_t>(P.size());
  const double dx = spec_.spacing;
  const double rs = spec_.method.support_radius * dx;
  const double ri = spec_.method.subdomain_radius * dx;
  const double rg = spec_.method.gradient_radius * dx;

  // 1. Neighbours within the MLS support of every quadrature point: r_s + R_I.
  double t0 = wall_clock();
  const NeighbourList nb = find_neighbours(P.position, domain, rs + ri);
  rep.timings.neighbours = wall_clock() - t0;

  // 2. Time step.
  double max_speed = 0.0;
  for (std::int64_t i = 0; i < n; ++i) {
    if (P.kind[i] == Kind::fluid) max_speed = std::max(max_speed, P.velocity[i].norm());
  }
  rep.dt = time_step(spec_, max_speed, max_dt);
  const double dt = rep.dt.chosen;
  if (!(dt > 0.0)) throw NumericalError(where(state_, dt) + ": time step is not positive");

  // 3. Intermediate velocity, seed Eq. (3) without gravity: u* = u^n + dt nu lap u^n. Gravity is
  //    added in the correction; since div g = 0 the PPE is unchanged and the wall Neumann condition
  //    on the total pressure is n . grad p = rho g . n (method-notes §1, §3.6).
  t0 = wall_clock();
  std::vector<Vec2> lap_u(n);
  velocity_laplacian(P, domain, nb, rs, lap_u);
  std::vector<Vec2> u_star(n);
  for (std::int64_t i = 0; i < n; ++i) {
    const Fluid& f = spec_.fluids[P.phase[i]];
    u_star[i] = P.velocity[i];
    if (P.kind[i] == Kind::fluid) u_star[i] += dt * (f.viscosity / f.density) * lap_u[i];
  }
  rep.timings.viscous = wall_clock() - t0;

  // 4. Unknowns: one nodal pressure per fluid and wall particle; dummy pressures are tied to
  //    their anchor wall particle, p_d = p_w + rho g . (x_d - x_w).
  t0 = wall_clock();
  std::vector<std::int64_t> column(n, -1);
  std::vector<std::int64_t> particle_of;
  std::vector<double> dummy_offset(n, 0.0);
  for (std::int64_t i = 0; i < n; ++i) {
    if (P.kind[i] == Kind::dummy) {
      const std::int32_t w = walls_.anchor[i];
      dummy_offset[i] = spec_.fluids[P.phase[w]].density * spec_.gravity.dot(domain.delta(P.position[w], P.position[i]));
    } else {
      column[i] = static_cast<std::int64_t>(particle_of.size());
      particle_of.push_back(i);
    }
  }
  const std::int64_t np = static_cast<std::int64_t>(particle_of.size());
  // With only Neumann and periodic conditions the operator has the constants as null space (its
  // rows sum to zero), and the discrete right side is compatible only up to truncation error.
  // Pinning one particle would dump that incompatibility on it as a point source, which grows
  // (seen on the Taylor-Green vortex). Instead the system is bordered: one more unknown lambda, a
  // uniform source added to every MLPG_R row, and one more row fixing the mean nodal pressure:
  //   L p - (R_I^2/4) lambda = b,   (1/N) sum p = 0.
  const std::int64_t nu = np + 1;
  const std::int64_t lambda_column = np;
  rep.unknowns = nu;
  // Output level: p = 0 at the highest wall particle; without walls the mean nodal pressure is zero.
  const std::int64_t reference = reference_wall_;

  std::vector<Row> rows(nu), centre_rows(np);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(nu);
  std::vector<double> centre_const(np, 0.0);
  MlpgrGeometry geo{rs, ri, spec_.method.quadrature_points, MlsOptions{}, spec_.method.centre_term};
  std::int64_t fallback_rows = 0;
  bool neumann_failed = false;
  std::int64_t neumann_failed_id = -1;

#pragma omp parallel reduction(+ : fallback_rows)
  {
    MlpgrScratch scratch;
    std::vector<double> lhs, centre;
    std::vector<Vec2> flux, offsets, grad;
    std::vector<std::int32_t> nodes;
#pragma omp for schedule(dynamic, 64)
    for (std::int64_t r = 0; r < np; ++r) {
      const std::int64_t i = particle_of[r];
      const Fluid& f = spec_.fluids[P.phase[i]];
      nodes.clear();
      nodes.push_back(static_cast<std::int32_t>(i));
      for (std::int32_t j : nb.of(i)) nodes.push_back(j);
      const std::size_t m = nodes.size();
      lhs.resize(m);
      centre.resize(m);
      flux.resize(m);
      Row& row = rows[r];
      Row& crow = centre_rows[r];
      row.clear();
      crow.clear();
      if (P.kind[i] == Kind::fluid) {
        const MlsBasis worst = mlpgr_row(P.position[i], P.position, domain, nodes, geo, scratch, lhs, centre, flux);
        if (worst != MlsBasis::quadratic) ++fallback_rows;
        double b = 0.0;
        for (std::size_t k = 0; k < m; ++k) b += flux[k].dot(u_star[nodes[k]]);
        b *= f.density * ri / (2.0 * dt);
        for (std::size_t k = 0; k < m; ++k) {
          const std::int32_t j = nodes[k];
          if (lhs[k] != 0.0) {
            if (column[j] >= 0) {
              row.emplace_back(column[j], lhs[k]);
            } else {
              row.emplace_back(column[walls_.anchor[j]], lhs[k]);
              b -= lhs[k] * dummy_offset[j];
            }
          }
        }
        rhs[r] = b;
        row.emplace_back(lambda_column, -0.25 * ri * ri);
      } else {
        // Wall particle: Neumann row n . grad p = rho g . n with the one-sided quadratic
        // least-squares gradient over fluid and wall neighbours (SFDI if that is singular).
        offsets.clear();
        std::vector<std::int32_t>& used = scratch.nodes;
        used.clear();
        for (std::int32_t j : nb.of(i)) {
          if (P.kind[j] == Kind::dummy) continue;
          const Vec2 d = domain.delta(P.position[i], P.position[j]);
          if (d.squaredNorm() >= rs * rs) continue;
          offsets.push_back(d);
          used.push_back(j);
        }
        grad.resize(offsets.size());
        bool ok = wls_quadratic(offsets, rs, grad, {});
        if (!ok) ok = sfdi_gradient(offsets, rs, grad);
        if (!ok) {
#pragma omp critical
          {
            if (!neumann_failed || P.id[i] < neumann_failed_id) neumann_failed_id = P.id[i];
            neumann_failed = true;
          }
        }
        const Vec2& nrm = walls_.normal[i];
        double diag = 0.0;
        for (std::size_t k = 0; k < used.size(); ++k) {
          const double c = grad[k].dot(nrm);
          row.emplace_back(column[used[k]], c);
          diag -= c;
        }
        row.emplace_back(column[i], diag);
        rhs[r] = f.density * spec_.gravity.dot(nrm);
        mls_at(P.position[i], P.position, domain, nodes, rs, geo.mls, scratch, centre);
      }
      // Centre shape functions: the physical pressure p_i = p^h(x_i) after the solve.
      double cc = 0.0;
      for (std::size_t k = 0; k < m; ++k) {
        const std::int32_t j = nodes[k];
        if (centre[k] == 0.0) continue;
        if (column[j] >= 0) {
          crow.emplace_back(column[j], centre[k]);
        } else {
          crow.emplace_back(column[walls_.anchor[j]], centre[k]);
          cc += centre[k] * dummy_offset[j];
        }
      }
      centre_const[r] = cc;
      merge_row(row);
      merge_row(crow);
    }
  }
  if (neumann_failed) {
    throw NumericalError(where(state_, dt) + ": singular Neumann stencil at wall particle " +
                         std::to_string(neumann_failed_id));
  }
  rep.rows_with_fallback = fallback_rows;
  rows[lambda_column].reserve(np);
  for (std::int64_t r = 0; r < np; ++r) rows[lambda_column].emplace_back(r, 1.0 / static_cast<double>(np));

  SparseMatrix a(nu, nu), c(np, nu);
  {
    std::vector<std::int64_t> nnz(nu), cnnz(np);
    for (std::int64_t r = 0; r < nu; ++r) nnz[r] = static_cast<std::int64_t>(rows[r].size());
    for (std::int64_t r = 0; r < np; ++r) cnnz[r] = static_cast<std::int64_t>(centre_rows[r].size());
    a.reserve(nnz);
    c.reserve(cnnz);
    for (std::int64_t r = 0; r < nu; ++r) {
      for (const auto& [col, v] : rows[r]) a.insert(r, col) = v;
    }
    for (std::int64_t r = 0; r < np; ++r) {
      for (const auto& [col, v] : centre_rows[r]) c.insert(r, col) = v;
    }
    a.makeCompressed();
    c.makeCompressed();
  }
  rep.timings.assembly = wall_clock() - t0;

  // 5. Solve, warm-started from the last nodal pressures.
  t0 = wall_clock();
  Eigen::VectorXd x(nu);
  for (std::int64_t r = 0; r < np; ++r) x[r] = state_.nodal_pressure[particle_of[r]];
  x[lambda_column] = 0.0;
  SolverOptions so;
  so.kind = spec_.method.solver;
  so.tolerance = spec_.method.solver_tolerance;
  so.max_iterations = spec_.method.solver_max_iterations;
  const Eigen::VectorXd guess = x;
  rep.solve = solve_linear(a, rhs, x, so);
  if (!rep.solve.ok && so.kind == LinearSolverKind::bicgstab && spec_.method.solver_fallback) {
    // BiCGSTAB/ILUT can break down on these non-symmetric systems (seen on coarse channels);
    // the direct solver then decides, and the report says so.
    const std::string why = rep.solve.message;
    x = guess;
    so.kind = LinearSolverKind::umfpack;
    rep.solve = solve_linear(a, rhs, x, so);
    rep.solve.fell_back = true;
    rep.solve.message = "BiCGSTAB failed (" + why + "); " + (rep.solve.ok ? "solved with UMFPACK" : rep.solve.message);
  }
  rep.timings.solve = wall_clock() - t0;
  if (!rep.solve.ok) throw NumericalError(where(state_, dt) + ": pressure solve failed: " + rep.solve.message);

  // 6. Physical pressures p_i = p^h(x_i), gradient and correction, seed Eq. (5):
  //    u^{n+1} = u* + dt g - dt grad p / rho.
  t0 = wall_clock();
  const Eigen::VectorXd p_unknowns = c * x;
  std::vector<double> pressure(n, 0.0);
  for (std::int64_t r = 0; r < np; ++r) pressure[particle_of[r]] = p_unknowns[r] + centre_const[r];
  if (reference >= 0) {
    const double level = pressure[reference];
    for (std::int64_t r = 0; r < np; ++r) {
      pressure[particle_of[r]] -= level;
      x[r] -= level;
    }
  }
  for (std::int64_t i = 0; i < n; ++i) {
    if (P.kind[i] == Kind::dummy) pressure[i] = pressure[walls_.anchor[i]] + dummy_offset[i];
  }
  ParticleSet next = P;
  bool gradient_failed = false;
  constexpr double gradient_max_condition = 30.0;
#pragma omp parallel
  {
    std::vector<Vec2> offsets, coeff;
    std::vector<std::int32_t> used;
#pragma omp for schedule(static)
    for (std::int64_t i = 0; i < n; ++i) {
      if (P.kind[i] != Kind::fluid) continue;
      // The SFDI weights vanish at rg; where particles have stretched along one direction (near
      // stagnation points) the moment matrix then loses that direction and the coefficients blow
      // up. Widen the radius, up to the neighbour-list radius, until it is well conditioned.
      bool ok = false;
      for (double radius = rg;; radius = std::min(1.25 * radius, rs + ri)) {
        offsets.clear();
        used.clear();
        for (std::int32_t j : nb.of(i)) {
          const Vec2 d = domain.delta(P.position[i], P.position[j]);
          if (d.squaredNorm() >= radius * radius) continue;
          offsets.push_back(d);
          used.push_back(j);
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
      Vec2 gp = Vec2::Zero();
      for (std::size_t k = 0; k < used.size(); ++k) gp += coeff[k] * (pressure[used[k]] - pressure[i]);
      const double rho = spec_.fluids[P.phase[i]].density;
      next.velocity[i] = u_star[i] + dt * spec_.gravity - (dt / rho) * gp;
    }
  }
  if (gradient_failed) throw NumericalError(where(state_, dt) + ": singular pressure-gradient stencil");
  apply_wall_velocity(next, walls_, domain, nb.offsets, nb.indices, rs);

  // 7. Positions, x^{n+1} = x^n + dt u^{n+1} (method-notes §1), and the checks.
  for (std::int64_t i = 0; i < n; ++i) {
    next.pressure[i] = pressure[i];
    if (!std::isfinite(pressure[i]) || !next.velocity[i].allFinite()) {
      throw NumericalError(where(state_, dt) + ": non-finite pressure or velocity at particle " +
                           std::to_string(P.id[i]));
    }
    if (P.kind[i] != Kind::fluid) continue;
    Vec2 xn = domain.wrap(P.position[i] + dt * next.velocity[i]);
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
    const NeighbourList moved = find_neighbours(next.position, domain, 2.0 * dx);
    shift_particles(next, domain, moved, dx, dt, spec_.method.shifting_coefficient);
  }
  std::vector<Vec2> acceleration(n, Vec2::Zero());
  for (std::int64_t i = 0; i < n; ++i) acceleration[i] = (next.velocity[i] - P.velocity[i]) / dt;
  for (std::int64_t r = 0; r < np; ++r) state_.nodal_pressure[particle_of[r]] = x[r];
  state_.particles = std::move(next);
  state_.acceleration = std::move(acceleration);
  state_.time += dt;
  state_.step += 1;
  state_.dt = dt;
  if (spec_.method.remesh_interval > 0 && state_.step % spec_.method.remesh_interval == 0) remesh(state_, spec_);
  rep.timings.correction = wall_clock() - t0;
  rep.timings.total = wall_clock() - t_start;
  report_ = rep;
  return report_;
}

}  // namespace mlpgr
