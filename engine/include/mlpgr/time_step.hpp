#pragma once
/// Time-step limits, method-notes §10: advective (CFL), explicit viscous, gravity and capillary.
#include <limits>
#include <string_view>

#include "mlpgr/case.hpp"

namespace mlpgr {

/// A limit that does not apply is infinite: the viscous one with method.viscous_term = implicit.
struct TimeStepLimits {
  double advective = std::numeric_limits<double>::infinity();  ///< cfl dx / |u|max
  double viscous = std::numeric_limits<double>::infinity();    ///< viscous_factor dx^2 / nu_max
  double gravity = std::numeric_limits<double>::infinity();    ///< gravity_factor sqrt(dx / |g|)
  double capillary = std::numeric_limits<double>::infinity();  ///< capillary_factor sqrt(rho_m dx^3 / (2 pi sigma))
  double chosen = 0;                                           ///< the dt taken
  std::string_view limited_by;                                 ///< which limit chose it ("end": the cap)
  /// Which limit chose it before the cap: "advective", "viscous", "gravity", "capillary", "max_dt",
  /// "fixed_dt" or "default" (nothing limits it). The progress line shows it.
  std::string_view binding;
};

/// The step for the current maximum speed. fixed_dt > 0 overrides the limits; max_dt and cap
/// (e.g. the time left to the end) bound the result.
TimeStepLimits time_step(const CaseSpec& spec, double max_speed, double cap);

}  // namespace mlpgr
