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
  int curves = 0;            ///< interface curves found (closed, or open from wall to wall)
  std::int64_t fluid_before = 0, fluid_after = 0;
};

/// Two-phase remeshing onto a layout that conforms to the present interface: the two-phase
/// counterpart of remesh(), with the layout the case builder gives a circle (conforming layout,
/// case.hpp) built around the interface as it is now.
///   1. The interface particles (flagged, with normals, in `flagged`) are chained into curves: from
///      each particle to the nearest one ahead (within 4 dx and 78 degrees of the direction between
///      its tangent and the chain's last step; normals within 120 degrees). Open curves start at an
///      interface particle within 3 dx of a wall whose tangent leads away from it and end within
///      3 dx of a wall; the rest must close. Chains of fewer than 8 particles that stop at a wall
///      (debris at a contact line) are dropped.
///   2. Each curve is smoothed and resampled: a quadratic least-squares fit of x(s) and y(s) over
///      +-3 dx of arc length s, at steps of dx, then again at steps of dx / 4. Open curves are
///      continued along their end tangents to their walls (and must meet them within 73 degrees
///      of the wall normal).
///   3. Candidates, in order: the curve at steps of ~dx (the layer phase); its offsets at +-1, +-2,
///      +-3 dx along the normal (phase 1 on the side of the normal, phase 0 on the other; odd rings
///      of closed curves staggered by half a step; open rings continued to the walls); the case's
///      fluid lattice. A ring point is kept when it is as far from every curve as its ring is and
///      on its ring's side (where an offset folds over, towards a centre of curvature tighter than
///      the ring, it is not), at least 0.75 dx from walls and 0.55 dx from the points kept before.
///      A lattice point is kept beyond 3.5 dx of every curve, and within that band where the rings
///      left a hole (no point within 0.8 dx, at least dx from the curve); it takes the phase of its
///      side of the nearest curve (point in polygon; open curves are closed along the box's sides).
///   4. Velocity, lagged acceleration and pressures (own phase; both at the new interface layer)
///      are interpolated by quadratic MLS (support r_s) from the old particles of the same phase,
///      the old interface particles (with their pressure of that phase) and the wall particles of
///      that phase. `state.particles` must hold the flags of the solve that produced its pressures.
/// The new fluid particles come first with fresh ids; walls and dummies keep their order and ids.
/// Nothing is changed (done = false) when an interface curve does not close and does not end at
/// walls, wraps around a periodic axis, meets a wall in a domain that is periodic on one axis, when
/// a particle away from every curve lies on the wrong side of it (an interface that was not
/// chained), or when an MLS interpolation has no donor.
InterfaceRemeshReport remesh_interface(State& state, const CaseSpec& spec, const ParticleSet& flagged,
                                       const std::vector<Vec2>& normal, int layer_phase);

}  // namespace mlpgr
