#pragma once
/// Solid walls (method-notes §3.6): wall particles on the wall carry Neumann pressure rows
/// n . grad p = rho g . n and the velocity condition; dummy particles outside complete the supports.
/// A dummy particle's pressure is tied to its anchor (the nearest wall particle) by the same
/// Neumann condition, p_d = p_w + rho g . (x_d - x_w), and its velocity is its anchor's.
#include <cstdint>
#include <span>
#include <vector>

#include "mlpgr/case.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

/// What the walls are; computed once (wall and dummy particles never move).
struct WallGeometry {
  std::vector<Vec2> normal;            ///< outward unit normal of wall particles (corners: the diagonal); 0 elsewhere
  std::vector<std::int32_t> anchor;    ///< wall particle a dummy is tied to; the particle itself for walls; -1 for fluid
  std::vector<std::uint8_t> no_slip;   ///< wall particles: 1 no-slip, 0 slip
};

/// Classifies the wall and dummy particles of `particles` against the box sides of `domain`.
/// Throws InputError if a dummy particle finds no wall particle within 5 spacings.
WallGeometry classify_walls(const ParticleSet& particles, const Domain& domain, const Boundaries& boundaries,
                            double spacing);

/// Velocity of wall particles after a step: zero on no-slip walls; on slip walls zero normal
/// component and the tangential component of a least-squares fit over the fluid neighbours
/// within `support` with basis [1, s, s^2, n^2] (s along the wall, n along its normal), which
/// builds in d u_t / d n = 0, clamped to [lo - (hi - lo), hi + (hi - lo)] where lo and hi are the
/// smallest and largest u_t of those neighbours. Dummy particles take their anchor's velocity.
void apply_wall_velocity(ParticleSet& particles, const WallGeometry& walls, const Domain& domain,
                         std::span<const std::int64_t> nb_offsets, std::span<const std::int32_t> nb_indices,
                         double support);

}  // namespace mlpgr
