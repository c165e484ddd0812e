#pragma once
/// Periodic remeshing, as in the public MLPG_R code (method-notes §10, "regenerated on a regular set
/// and u and p interpolated by MLS"): the fluid particles are put back on the case's initial lattice
/// and their velocity, pressures and lagged acceleration are interpolated there by MLS (quadratic,
/// support r_s) from the particles before remeshing. It undoes the anisotropic stretching of
/// Lagrangian particles near stagnation points. One fluid only: across an interface it would smear
/// the phases. Off by default (`method.remesh_interval` = 0).
#include "mlpgr/case.hpp"
#include "mlpgr/state.hpp"

namespace mlpgr {

/// Remeshes the fluid particles of `state` onto fluid_lattice(spec). Throws InputError when the case
/// has more than one fluid in use or the lattice count differs from the fluid particle count.
void remesh(State& state, const CaseSpec& spec);

}  // namespace mlpgr
