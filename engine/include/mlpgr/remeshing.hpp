#pragma once
/// Periodic remeshing, as in the public MLPG_R code (method-notes §10, "regenerated on a regular set
/// and u and p interpolated by MLS"): the fluid particles are put back on the case's initial lattice
/// and their velocity, pressures and lagged acceleration are interpolated there by MLS (quadratic,
/// support r_s) from the particles before remeshing. It undoes the anisotropic stretching of
/// Lagrangian particles near stagnation points. One fluid only: across an interface it would smear
/// the phases; two-phase states are remeshed by remesh_interface below. Off by default
/// (`method.remesh_interval` = 0).
#include <cstdint>
#include <string>
#include <vector>

#include "mlpgr/case.hpp"
#include "mlpgr/state.hpp"

namespace mlpgr {

/// Remeshes the fluid particles of `state` onto fluid_lattice(spec). Throws InputError when the case
/// has more than one fluid in use or the lattice count differs from the fluid particle count.
void remesh(State& state, const CaseSpec& spec);

/// What remesh_interface did.
struct InterfaceRemeshReport {
  bool done = false;         ///< false: the state is unchanged and `skipped` says why
  std::string skipped;
  int curves = 0;            ///< closed interface curves found
  std::int64_t fluid_before = 0, fluid_after = 0;
};

/// Two-phase remeshing onto a layout that conforms to the present interface: the two-phase
/// counterpart of remesh(), with the layout the case builder gives a circle (conforming layout,
/// case.hpp) built around the interface as it is now.
///   1. The interface particles (flagged, with normals, in `flagged`) are chained into closed
///      curves: from each particle to the nearest one ahead along the tangent (within 3 dx, normals
///      within 90 degrees).
///   2. Each curve is smoothed and resampled at spacing ~dx: a quadratic least-squares fit of x(s)
///      and y(s) over +-2 dx of arc length s, twice.
///   3. Rings: the curve itself (the layer phase) and its offsets at +-1, +-2, +-3 dx along the
///      normal (phase 1 on the side of the normal, phase 0 on the other), each resampled at spacing
///      ~dx, odd rings staggered by half a spacing. Beyond 3.5 dx the case's fluid lattice, each
///      point taking the phase of its side of the nearest curve.
///   4. Velocity, lagged acceleration and pressures (own phase; both at the new interface layer)
///      are interpolated by quadratic MLS (support r_s) from the old particles of the same phase,
///      the old interface particles (with their pressure of that phase) and the wall particles of
///      that phase. `state.particles` must hold the flags of the solve that produced its pressures.
/// The new fluid particles come first with fresh ids; walls and dummies keep their order and ids.
/// Nothing is changed (done = false) when an interface curve does not close (it meets a wall or
/// wraps around a periodic axis), curves more tightly than the band allows (3 dx kappa > 0.6), comes
/// within 4.5 dx of a wall, when a particle away from every curve lies on the wrong side of it (an
/// interface that was not chained), or when an MLS interpolation has no donor.
InterfaceRemeshReport remesh_interface(State& state, const CaseSpec& spec, const ParticleSet& flagged,
                                       const std::vector<Vec2>& normal, int layer_phase);

}  // namespace mlpgr
