#pragma once
/// Interface particles of a two-phase flow (seed §3.2, method-notes §6-7): which fluid particles
/// carry two pressures, and the unit normal and curvature of the interface at each of them.
///
/// The interface is one layer of particles, as in the seed (§4.1: "sharp pressure jump across a
/// single interface particle layer"): the particles of one phase (the denser one, phase 0 when the
/// densities are equal) that have neighbours of the other phase. The interface conditions (seed
/// Eqs. 8 and 14) are imposed at these particles, so the interface passes through their centres.
/// Marking the first layer of both phases instead puts the jump at two places half a spacing
/// apart: even a hydrostatic two-layer state then violates Eqs. (20)-(21) by
/// (rho_l - rho_k) g dx / 2 (measured: the two-layer-hydrostatic case at density ratio 2 moved at
/// 4e-3 after one step).
///
/// Identification, the normalised absolute density gradient of method-notes §6:
///   G_i = dx sum_j |rho_j - rho_i| w_ij / r_ij / (|rho_0 - rho_1| sum_j w_ij),
/// over the fluid neighbours j within r_c (quartic weight of mls.hpp, radius r_c); particle i is an
/// interface particle when G_i > beta. On a lattice with r_c = 1.5 dx a flat interface gives
/// G = 0.25 in the first layer on each side and 0 in the second, so any beta in (0.002, 0.25)
/// selects exactly one layer per side; beta = 0.05 (the default) also marks a particle whose
/// nearest other-phase neighbour is up to ~1.3 dx away. The absolute value makes contributions add
/// up instead of cancelling, so thin filaments and isolated particles are interface particles too.
/// A fluid particle with no fluid neighbour within r_c is marked as well when the other phase is
/// within the neighbour list (it cannot have an MLPG_R row of its own phase). Finally the nearest
/// layer-phase particle (within the neighbour list) of every other-phase particle is marked, so the
/// layer has no holes where the interface stretches and the gap across it exceeds r_c.
///
/// Geometry: the Appendix curve fit (curvature.hpp) over the interface particles of both phases
/// within the curvature radius, its normal oriented from phase 0 to phase 1 (the side of the
/// phase-1 neighbours) and kappa > 0 when the interface curves around phase 0, so that
/// p_0 - p_1 = sigma kappa for a static drop of phase 0 (method-notes §5.1). Where the fit fails
/// (fewer than 3 interface particles, a blob-shaped neighbourhood) the normal is the direction of
/// the weighted sum of offsets to the phase-1 neighbours minus those to phase 0 (other interface
/// particles left out: they lie along the interface), and kappa = 0.
#include <cstdint>
#include <span>
#include <vector>

#include "mlpgr/case.hpp"
#include "mlpgr/neighbours.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

/// Sets flag::interface on the fluid particles of phase layer_phase (every phase when < 0) selected
/// by the criterion above and clears it on all others. neighbours must cover at least `radius`
/// (absolute). Returns the interface count.
/// With one fluid (or equal densities, where |rho_j - rho_i| carries no information) the phase index
/// is compared instead of the density.
std::int64_t identify_interface(ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours,
                                const std::vector<Fluid>& fluids, double spacing, double radius, double threshold,
                                int layer_phase);

/// The phase whose particles form the interface layer: the denser fluid, 0 on a tie or with one fluid.
[[nodiscard]] int interface_layer_phase(const std::vector<Fluid>& fluids);

struct InterfaceGeometry {
  std::vector<Vec2> normal;          ///< unit normal from phase 0 to phase 1 (interface particles; else 0)
  std::vector<double> kappa;         ///< signed curvature, > 0 curving around phase 0 (else 0)
  std::vector<std::uint8_t> fitted;  ///< 1 where the curve fit succeeded
  std::int64_t failed_fits = 0;      ///< interface particles that fell back to the neighbour normal
};

/// Normal and curvature at every interface particle. `neighbours` (radius >= 1.5 dx) orients the
/// normals; `fit_radius` is the absolute curve-fit radius (method.curvature_radius * dx). With
/// smoothing_radius > 0 (method.curvature_smoothing * dx) each fitted curvature is then replaced by
/// the quartic-weighted mean of the fitted curvatures of the interface particles within that radius.
InterfaceGeometry interface_geometry(const ParticleSet& particles, const Domain& domain,
                                     const NeighbourList& neighbours, double fit_radius,
                                     double smoothing_radius = 0.0);

}  // namespace mlpgr
