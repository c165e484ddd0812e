#pragma once
/// Viscous term nu lap u with the quadratic least-squares (GFD) Laplacian of wls.hpp, method-notes §8,
/// over the fluid neighbours of the same phase and the wall particles (whose velocity carries the
/// wall condition); dummy particles are left out so the stencil is one-sided at walls.
#include <span>
#include <vector>

#include "mlpgr/neighbours.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

/// lap_u[i] = lap u at every fluid particle i (0 at wall and dummy particles). Throws NumericalError
/// naming the particle when its stencil is singular.
void velocity_laplacian(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, std::span<Vec2> lap_u);

}  // namespace mlpgr
