#include "mlpgr/remeshing.hpp"

#include <string>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/mls.hpp"
#include "mlpgr/neighbours.hpp"

namespace mlpgr {

void remesh(State& state, const CaseSpec& spec) {
  const ParticleSet& old = state.particles;
  const std::int64_t n = static_cast<std::int64_t>(old.size());
  std::vector<std::int64_t> fluid;
  for (std::int64_t i = 0; i < n; ++i) {
    if (old.kind[i] != Kind::fluid) continue;
    if (!fluid.empty() && old.phase[i] != old.phase[fluid.front()]) {
      throw InputError("remeshing works with one fluid only; this case has fluid particles of two fluids");
    }
    fluid.push_back(i);
  }
  const std::vector<Vec2> lattice = fluid_lattice(spec);
  if (lattice.size() != fluid.size()) {
    throw InputError("remeshing: the lattice has " + std::to_string(lattice.size()) + " points for " +
                     std::to_string(fluid.size()) + " fluid particles");
  }
  const double support = spec.method.support_radius * spec.spacing;
  // Donors: every non-dummy particle (walls carry the boundary velocity).
  std::vector<Vec2> donor_position;
  std::vector<std::int64_t> donor;
  for (std::int64_t i = 0; i < n; ++i) {
    if (old.kind[i] == Kind::dummy) continue;
    donor.push_back(i);
    donor_position.push_back(old.position[i]);
  }
  CellList cells(spec.domain, support);
  cells.build(donor_position);

  State next = state;
  const std::int64_t m = static_cast<std::int64_t>(fluid.size());
  bool failed = false;
#pragma omp parallel
  {
    std::vector<std::int32_t> found;
    std::vector<Vec2> offsets;
    std::vector<double> phi;
#pragma omp for schedule(static)
    for (std::int64_t k = 0; k < m; ++k) {
      const Vec2& x = lattice[k];
      found.clear();
      cells.query(x, support, -1, found);
      offsets.resize(found.size());
      for (std::size_t q = 0; q < found.size(); ++q) offsets[q] = spec.domain.delta(x, donor_position[found[q]]);
      phi.resize(found.size());
      const MlsReport rep = mls_shape(offsets, support, MlsOptions{}, phi);
      if (rep.basis == MlsBasis::none) {
#pragma omp atomic write
        failed = true;
        continue;
      }
      Vec2 u = Vec2::Zero(), a = Vec2::Zero();
      double p = 0.0, pn = 0.0;
      for (std::size_t q = 0; q < found.size(); ++q) {
        const std::int64_t j = donor[found[q]];
        u += phi[q] * old.velocity[j];
        a += phi[q] * state.acceleration[j];
        p += phi[q] * old.pressure[j];
        pn += phi[q] * state.nodal_pressure[j];
      }
      const std::int64_t slot = fluid[k];
      next.particles.position[slot] = x;
      next.particles.velocity[slot] = u;
      next.particles.pressure[slot] = p;
      next.acceleration[slot] = a;
      next.nodal_pressure[slot] = pn;
    }
  }
  if (failed) throw NumericalError("remeshing: a lattice point has no particle within the MLS support");
  state = std::move(next);
}

}  // namespace mlpgr
