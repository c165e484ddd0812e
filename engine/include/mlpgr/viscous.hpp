#pragma once
/// Viscous term nu lap u with the quadratic least-squares (GFD) Laplacian of wls.hpp, method-notes §8,
/// over the fluid neighbours of the same phase and the wall particles (whose velocity carries the
/// wall condition); dummy particles are left out so the stencil is one-sided at walls and at the
/// interface.
#include <array>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "mlpgr/neighbours.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

using Mat2 = Eigen::Matrix2d;

/// lap_u[i] = lap u at every fluid particle i (0 at wall and dummy particles): over the fluid
/// neighbours of its phase, the interface particles (flag::interface) and the walls; at interface
/// particles over all fluid neighbours. Throws NumericalError naming the particle when its stencil
/// is singular.
void velocity_laplacian(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, std::span<Vec2> lap_u);

/// The stencils of velocity_laplacian as weights: lap u_i = sum_k weight[k] (u_index[k] - u_i) over
/// k in [offsets[i], offsets[i + 1]); empty at wall and dummy particles.
struct LaplacianStencils {
  std::vector<std::int64_t> offsets;
  std::vector<std::int32_t> index;
  std::vector<double> weight;
};

/// The stencils velocity_laplacian applies (the same particles and fallbacks), for the implicit
/// viscous term. Throws NumericalError as velocity_laplacian does.
void laplacian_stencils(const ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                        double support, LaplacianStencils& out);

/// Reusable buffers of velocity_derivatives (one per thread).
struct VelocityScratch {
  std::vector<Vec2> offsets, grad;
  std::vector<double> lap;
  std::vector<std::int32_t> used;
};

/// One-sided velocity derivatives at particle i for one phase: the quadratic WLS stencil over the
/// fluid neighbours of `phase` and the interface particles (all fluid neighbours when phase < 0)
/// and the wall particles within
/// `support`, centred at i (whatever i's own phase: an interface particle lies on the interface and
/// its velocity is shared by both phases). grad(a, b) = d u_a / d x_b. Returns false (outputs zero)
/// when the stencil is singular.
///
/// With max_support > support, a stencil whose Laplacian weights are large, sum_k |l_k| >
/// kMaxOneSidedLaplacianWeight / support^2, is built again over 1.1 times the radius, up to
/// max_support (the neighbour list must reach it), until its weights fall below that bound; the
/// last one built is kept. Such stencils have their phase's particles in about two rows along the
/// interface, so the quadratic's normal second derivative rests on the small bend of the interface
/// row and amplifies velocity noise: on the capillary wave at 128 per wavelength (conforming layout,
/// where the interface row wanders +-1.3 dx across the lattice rows) 32 of the 256 one-sided
/// stencils summed to 27 to 1426 / dx^2 at 2.5 dx, against 3.4 to 12.8 for the rest (all but four
/// below 6.6) and at most 5.8 at 64 per wavelength, and the high-viscosity jump terms built on them
/// blew the run up at t = 0.042.
bool velocity_derivatives(const ParticleSet& particles, const Domain& domain, std::span<const std::int32_t> neighbours,
                          std::size_t i, int phase, double support, VelocityScratch& scratch, Mat2& grad, Vec2& lap,
                          double max_support = 0.0);

/// The bound of velocity_derivatives' widening, in units of 1 / support^2: 20 / dx^2 at the
/// default support of 2.5 dx, three to four times a lattice stencil's sum (about 5.5 / dx^2).
inline constexpr double kMaxOneSidedLaplacianWeight = 125.0;

/// Tangential-stress continuity, seed Eq. (9), at an interface particle i as an affine map of the
/// velocities around it: u_i . t = sum_k weight_k . u_k + normal_weight (u_i . n), t = n rotated by
/// +90 degrees, is the tangential velocity at which the one-sided tangential tractions of the two
/// phases agree, mu_0 (t . G_0 n + n . G_0 t) = mu_1 (t . G_1 n + n . G_1 t); G_a is the one-sided
/// quadratic WLS velocity gradient of phase a (the stencils of velocity_derivatives).
struct TangentialStressMap {
  std::vector<std::int32_t> index;
  std::vector<Vec2> weight;
  double normal_weight = 0.0;
};

/// Builds the map of TangentialStressMap at interface particle i; `normal` points from phase 0 to
/// phase 1, mu are the dynamic viscosities. The weights of a uniform field sum to one. Returns false
/// when a phase has too few particles for its stencil or the balance is ill-conditioned (its
/// coefficient below 0.25 (mu_0 + mu_1) / h, h = support).
bool tangential_stress_map(const ParticleSet& particles, const Domain& domain, std::span<const std::int32_t> neighbours,
                           std::size_t i, const Vec2& normal, const std::array<double, 2>& mu, double support,
                           VelocityScratch& scratch, TangentialStressMap& map);

}  // namespace mlpgr
