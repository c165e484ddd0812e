#include "mlpgr/viscous.hpp"

#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/wls.hpp"

namespace mlpgr {

bool velocity_derivatives(const ParticleSet& particles, const Domain& domain, std::span<const std::int32_t> neighbours,
                          std::size_t i, int phase, double support, VelocityScratch& s, Mat2& grad, Vec2& lap) {
  s.offsets.clear();
  s.used.clear();
  for (std::int32_t j : neighbours) {
    const Kind kj = particles.kind[j];
    if (kj == Kind::dummy) continue;
    if (kj == Kind::fluid && phase >= 0 && particles.phase[j] != phase && !particles.is_interface(j)) continue;
    const Vec2 d = domain.delta(particles.position[i], particles.position[j]);
    if (d.squaredNorm() >= support * support) continue;
    s.offsets.push_back(d);
    s.used.push_back(j);
  }
  s.lap.resize(s.offsets.size());
  s.grad.resize(s.offsets.size());
  grad.setZero();
  lap.setZero();
  if (!wls_quadratic(s.offsets, support, s.grad, s.lap)) return false;
  const Vec2& ui = particles.velocity[i];
  for (std::size_t k = 0; k < s.used.size(); ++k) {
    const Vec2 du = particles.velocity[s.used[k]] - ui;
    lap += s.lap[k] * du;
    grad += du * s.grad[k].transpose();
  }
  return true;
}

void velocity_laplacian(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, std::span<Vec2> lap_u) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  bool failed = false;
  std::int64_t failed_id = -1;
#pragma omp parallel
  {
    VelocityScratch scratch;
    Mat2 grad;
#pragma omp for schedule(static)
    for (std::int64_t i = 0; i < n; ++i) {
      lap_u[i].setZero();
      if (particles.kind[i] != Kind::fluid) continue;
      // Interface particles see both sides (their velocity is continuous across the interface);
      // every other particle its own phase plus the interface particles, which bound its stencil
      // as the wall particles do. A one-sided stencil with no such boundary row makes the explicit
      // viscous step unstable (measured: growth at a rate ~ nu / dx^2 at a flat interface).
      const int phase = particles.is_interface(i) ? -1 : particles.phase[i];
      // A thin filament of one phase has too few particles of its own: take both phases' velocities
      // (continuous across the interface) rather than stop.
      if (!velocity_derivatives(particles, domain, neighbours.of(i), i, phase, support, scratch, grad, lap_u[i]) &&
          (phase < 0 ||
           !velocity_derivatives(particles, domain, neighbours.of(i), i, -1, support, scratch, grad, lap_u[i]))) {
#pragma omp critical
        {
          if (!failed || particles.id[i] < failed_id) failed_id = particles.id[i];
          failed = true;
        }
      }
    }
  }
  if (failed) {
    throw NumericalError("viscous Laplacian: singular least-squares stencil at particle " + std::to_string(failed_id) +
                         " (too few neighbours of its phase)");
  }
}

}  // namespace mlpgr
