#pragma once
/// Exact reference solutions the validation cases are compared with (../shared/spec/validation.md):
/// the Laplace pressure jump of a circular droplet and Prosperetti's capillary wave.
/// They back `mlpgr-postproc reference laplace` and `reference capillary-wave`
/// (../shared/spec/interfaces.md §1.2).
#include <span>
#include <vector>

namespace mlpgr::postproc {

/// Laplace pressure jump across a circular interface in 2-D, p_inside - p_outside = sigma / R
/// (one principal curvature 1/R). Throws mlpgr::InputError unless radius > 0 and sigma >= 0.
double laplace_jump(double radius, double sigma);

/// Planar capillary wave between two unbounded fluids, no gravity, released from rest with the
/// interface at y = a0 cos(k x), k = 2 pi / wavelength. Both fluids have the same kinematic
/// viscosity (the case Prosperetti's closed form covers). SI or any consistent units.
struct CapillaryWaveParameters {
  double density_l = 0.0;  ///< rho of one fluid (the order of the two does not matter without gravity)
  double density_k = 0.0;  ///< rho of the other fluid (0 gives the free-surface limit)
  double kinematic_viscosity = 0.0;  ///< nu, the same in both fluids (0: inviscid)
  double surface_tension = 0.0;      ///< sigma
  double wavelength = 0.0;           ///< lambda
  double amplitude = 0.0;            ///< a0, initial amplitude
};

/// Inviscid angular frequency omega0 = sqrt(sigma k^3 / (rho_l + rho_k)), k = 2 pi / lambda.
/// Throws mlpgr::InputError for invalid parameters (see prosperetti_amplitude).
double capillary_wave_omega0(const CapillaryWaveParameters& p);

/// Signed amplitude a(t) of the wave (same units as a0, so a(0) = a0) at each of `times` (>= 0),
/// from Prosperetti's initial-value solution, A. Prosperetti, Phys. Fluids 24 (1981) 1217, for equal
/// kinematic viscosities, zero initial velocity, no gravity; the steps are in
/// ../shared/notes/prosperetti.md §2.2-2.3. Linear theory: valid for k a0 << 1.
/// Throws mlpgr::InputError unless densities >= 0 with a positive sum, nu >= 0, sigma > 0,
/// lambda > 0, a0 and all times finite and times >= 0; mlpgr::NumericalError if the quartic's
/// roots cannot be separated (a repeated root, where the closed form degenerates).
std::vector<double> prosperetti_amplitude(const CapillaryWaveParameters& p, std::span<const double> times);

}  // namespace mlpgr::postproc
