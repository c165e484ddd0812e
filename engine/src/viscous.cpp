#include "mlpgr/viscous.hpp"

#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/wls.hpp"

namespace mlpgr {

void velocity_laplacian(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, std::span<Vec2> lap_u) {
  const std::int64_t n = static_cast<std::int64_t>(particles.size());
  bool failed = false;
  std::int64_t failed_id = -1;
#pragma omp parallel
  {
    std::vector<Vec2> offsets;
    std::vector<std::int32_t> used;
    std::vector<double> lap;
#pragma omp for schedule(static)
    for (std::int64_t i = 0; i < n; ++i) {
      lap_u[i].setZero();
      if (particles.kind[i] != Kind::fluid) continue;
      offsets.clear();
      used.clear();
      for (std::int32_t j : neighbours.of(i)) {
        const Kind kj = particles.kind[j];
        if (kj == Kind::dummy) continue;
        if (kj == Kind::fluid && particles.phase[j] != particles.phase[i]) continue;
        const Vec2 d = domain.delta(particles.position[i], particles.position[j]);
        if (d.squaredNorm() >= support * support) continue;
        offsets.push_back(d);
        used.push_back(j);
      }
      lap.resize(offsets.size());
      if (!wls_quadratic(offsets, support, {}, lap)) {
#pragma omp critical
        {
          if (!failed || particles.id[i] < failed_id) failed_id = particles.id[i];
          failed = true;
        }
        continue;
      }
      Vec2 sum = Vec2::Zero();
      for (std::size_t k = 0; k < used.size(); ++k) sum += lap[k] * (particles.velocity[used[k]] - particles.velocity[i]);
      lap_u[i] = sum;
    }
  }
  if (failed) {
    throw NumericalError("viscous Laplacian: singular least-squares stencil at particle " + std::to_string(failed_id) +
                         " (too few neighbours of its phase)");
  }
}

}  // namespace mlpgr
