#include "mlpgr/shifting.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <vector>

#include "mlpgr/wls.hpp"

namespace mlpgr {

void shift_particles(ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours, double dx,
                     double dt, double coefficient) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  const double h = 2.0 * dx;                                 // kernel radius
  const double norm = 5.0 / (std::numbers::pi * h * h);      // int W dA = 1 for the quartic spline
  const double volume = dx * dx;
  const double cap = 0.2 * dx;
  std::vector<Vec2> shift(n, Vec2::Zero());
  std::vector<Vec2> velocity = particles.velocity;
  constexpr int L = detail::kWlsLanes;
  constexpr std::int64_t kChunk = 64;
  const std::int64_t chunks = (n + kChunk - 1) / kChunk;
  const double support = 2.5 * dx;
#pragma omp parallel
  {
    // The velocity correction's WLS stencils of up to L particles at once, in the WLS lanes; a
    // stencil they decline goes through wls_quadratic, which gives the lanes' bits wherever the
    // lanes accept (detail::wls_quadratic_lanes).
    std::array<std::vector<Vec2>, L> offsets;
    std::array<std::vector<std::int32_t>, L> used;
    detail::WlsLanes wls;
    std::vector<Vec2> grad;
    std::int64_t batch[L];
    int lanes = 0;
    // u_i + dr . grad u_i for the particles in the batch, with grad u from differences u_j - u_i.
    const auto correct_velocities = [&]() {
      wls.fit(offsets, lanes, support, true, false);
      for (int l = 0; l < lanes; ++l) {
        const std::int64_t i = batch[l];
        const Vec2& dr = shift[i];
        if (!wls.ok[l]) {
          grad.resize(offsets[l].size());
          if (!wls_quadratic(offsets[l], support, grad, {})) continue;
        }
        Vec2 du = Vec2::Zero();
        for (std::size_t k = 0; k < used[l].size(); ++k) {
          const Vec2 g = wls.ok[l] ? wls.grad(k, l) : grad[k];
          du += g.dot(dr) * (particles.velocity[used[l][k]] - particles.velocity[i]);
        }
        velocity[i] = particles.velocity[i] + du;
      }
      lanes = 0;
    };
#pragma omp for schedule(dynamic, 1)
    for (std::int64_t chunk = 0; chunk < chunks; ++chunk) {
      for (std::int64_t i = chunk * kChunk, end = std::min(n, (chunk + 1) * kChunk); i < end; ++i) {
        if (particles.kind[i] != Kind::fluid) continue;
        const bool on_interface = particles.is_interface(i);
        Vec2 grad_c = Vec2::Zero(), towards_other = Vec2::Zero(), towards_wall = Vec2::Zero();
        std::vector<Vec2>& offsets_i = offsets[lanes];
        std::vector<std::int32_t>& used_i = used[lanes];
        offsets_i.clear();
        used_i.clear();
        for (std::int32_t j : neighbours.of(i)) {
          const Vec2 d = domain.delta(particles.position[i], particles.position[j]);  // x_j - x_i
          const double r = d.norm();
          if (r >= h || r == 0.0) continue;
          const bool other = particles.kind[j] == Kind::fluid && particles.phase[j] != particles.phase[i];
          if (other) towards_other += d / r;
          if (particles.kind[j] != Kind::fluid) towards_wall += d / r;
          const double q = r / h;
          const double dw_dq = -12.0 * q * (1.0 - q) * (1.0 - q);  // w = (1-q)^3 (1+3q)
          grad_c += volume * norm * dw_dq / h * (-d / r);          // grad_i W(|x_i - x_j|)
          if (r < support && particles.kind[j] != Kind::dummy && (!other || particles.is_interface(j))) {
            offsets_i.push_back(d);
            used_i.push_back(j);
          }
        }
        const double diffusion = coefficient * dx * particles.velocity[i].norm() * dt;
        Vec2 dr = -diffusion * grad_c;
        // In the interface band: interface particles along the interface only, the others never
        // towards the other phase.
        const double t2 = towards_other.squaredNorm();
        if (on_interface) {
          // Interface particles only along the interface (the tangent across the other phase's
          // direction), so the interface keeps its place and its particles do not bunch up.
          if (!(t2 > 0.0)) continue;
          dr -= (dr.dot(towards_other) / t2) * towards_other;
        } else if (t2 > 0.0 && dr.dot(towards_other) > 0.0) {
          dr -= (dr.dot(towards_other) / t2) * towards_other;
        }
        // Walls: an interface particle never moves towards one (at the contact line the interface
        // tangent points into the wall: the Rayleigh-Taylor layer particles at the side walls went
        // through them at t = 0.74), another particle not to within dx / 2 of a wall or dummy
        // particle (forbidding every move towards a wall emptied the layer of liquid along the
        // bubble's slip side walls, and that run blew up there at t = 1.15).
        const double w2 = towards_wall.squaredNorm();
        if (w2 > 0.0 && dr.dot(towards_wall) > 0.0) {
          bool clear = !on_interface;
          for (std::int32_t j : neighbours.of(i)) {
            if (particles.kind[j] == Kind::fluid) continue;
            clear =
                clear && (domain.delta(particles.position[j], particles.position[i]) + dr).norm() >= 0.5 * dx;
          }
          if (!clear) dr -= (dr.dot(towards_wall) / w2) * towards_wall;
        }
        const double len = dr.norm();
        if (len > cap) dr *= cap / len;
        shift[i] = dr;
        if (!(len > 0.0)) continue;
        batch[lanes++] = i;
        if (lanes == L) correct_velocities();
      }
      if (lanes > 0) correct_velocities();
    }
  }
  for (std::int64_t i = 0; i < n; ++i) {
    if (particles.kind[i] != Kind::fluid) continue;
    particles.position[i] = domain.wrap(particles.position[i] + shift[i]);
    particles.velocity[i] = velocity[i];
  }
}

}  // namespace mlpgr
