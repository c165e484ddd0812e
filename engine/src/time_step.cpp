#include "mlpgr/time_step.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace mlpgr {

TimeStepLimits time_step(const CaseSpec& spec, double max_speed, double cap) {
  TimeStepLimits lim;
  const double dx = spec.spacing;
  const TimeOptions& t = spec.time;
  if (max_speed > 0.0) lim.advective = t.cfl * dx / max_speed;
  double nu_max = 0.0, rho_sum = 0.0;
  for (const Fluid& f : spec.fluids) {
    nu_max = std::max(nu_max, f.viscosity / f.density);
    rho_sum += f.density;
  }
  // The implicit viscous term is unconditionally stable: no viscous limit (reported as infinite).
  if (nu_max > 0.0 && spec.method.viscous_term == ViscousTerm::explicit_euler) {
    lim.viscous = t.viscous_factor * dx * dx / nu_max;
  }
  const double g = spec.gravity.norm();
  if (g > 0.0) lim.gravity = t.gravity_factor * std::sqrt(dx / g);
  if (spec.surface_tension > 0.0 && !spec.fluids.empty()) {
    const double rho_mean = rho_sum / static_cast<double>(spec.fluids.size());
    lim.capillary = t.capillary_factor * std::sqrt(rho_mean * dx * dx * dx / (2.0 * std::numbers::pi * spec.surface_tension));
  }
  struct Candidate {
    double value;
    std::string_view name;
  };
  const Candidate candidates[] = {{lim.advective, "advective"},
                                  {lim.viscous, "viscous"},
                                  {lim.gravity, "gravity"},
                                  {lim.capillary, "capillary"},
                                  {t.max_dt > 0.0 ? t.max_dt : INFINITY, "max_dt"}};
  lim.chosen = INFINITY;
  for (const auto& c : candidates) {
    if (c.value < lim.chosen) {
      lim.chosen = c.value;
      lim.limited_by = c.name;
    }
  }
  if (t.fixed_dt > 0.0) {
    lim.chosen = t.fixed_dt;
    lim.limited_by = "fixed_dt";
  }
  if (!std::isfinite(lim.chosen)) {
    // Nothing limits the step (no flow, no viscosity, no gravity): take one CFL step at unit speed.
    lim.chosen = t.cfl * dx;
    lim.limited_by = "default";
  }
  lim.binding = lim.limited_by;
  if (cap < lim.chosen) {
    lim.chosen = cap;
    lim.limited_by = "end";
  }
  return lim;
}

}  // namespace mlpgr
