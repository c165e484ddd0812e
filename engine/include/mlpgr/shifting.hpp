#pragma once
/// Particle shifting (Fickian form of Lind, Xu, Stansby & Rogers 2012, after Xu, Stansby & Laurence
/// 2009): Lagrangian particles cluster along the outflow lines of stagnation points until stencils
/// degenerate; shifting moves each particle down the gradient of the particle concentration,
///   dr_i = -D grad C_i,  C_i = sum_j dx^2 W(|x_i - x_j|),  D = A dx |u_i| dt,
/// with W the normalised quartic spline of radius 2 dx, |dr_i| capped at 0.2 dx, and the velocity
/// carried along by a first-order Taylor correction u_i += dr_i . grad u_i (quadratic WLS gradient).
/// Off by default (method-notes §10). The concentration counts every particle (both fluids, walls
/// and dummies), so an interface does not look like a free surface; interface particles are only
/// shifted along the interface (across the sum of the unit vectors to their other-phase neighbours),
/// so that the interface stays where it is while its particles do not bunch up where the flow
/// converges along it (the rear of the rising bubble: pairs of layer particles 0.06 dx apart at
/// t = 1.4 when they were not shifted, and the run failed at t = 1.84 instead of 2.4), and in the
/// interface band (an other-phase particle within 2 dx) a shift towards the
/// other phase loses that component, so particles move along the interface or away from it, never
/// towards it (method-notes §10 proposes removing the interface-normal component both ways; that
/// left the gas particles that the bubble's internal circulation packs against the top and the
/// bottom of the interface to close in on the layer: 0.55 dx at t = 0.56, and the bubble blew up at
/// t = 0.63; moving them away keeps it running past t = 1). The velocity correction uses the
/// particle's own phase and the interface particles.
#include "mlpgr/neighbours.hpp"
#include "mlpgr/particles.hpp"

namespace mlpgr {

/// Shifts the fluid particles of `particles` (positions wrapped into periodic domains) and corrects
/// their velocities. `neighbours` must hold every pair within 2 dx (a larger radius is fine).
void shift_particles(ParticleSet& particles, const Domain& domain, const NeighbourList& neighbours, double dx,
                     double dt, double coefficient);

}  // namespace mlpgr
