#pragma once
/// What a run tells its user while it runs (interfaces.md §1.1): the case summary at start
/// (particle counts and dimensionless numbers) and the progress line.
#include <chrono>
#include <cstdint>
#include <deque>
#include <string>
#include <string_view>
#include <vector>

#include "mlpgr/case.hpp"
#include "mlpgr/particles.hpp"
#include "run_dir.hpp"

namespace mlpgr::runner {

/// Lines describing a case for the log: spacing and particle counts, then the dimensionless
/// numbers that apply, each with the scales it was computed from:
/// * length scale L: the diameter of the last circle or ellipse of the fill (a bubble or a drop),
///   else the smaller side of the domain;
/// * velocity scale U: the largest initial fill speed (constant plus vortex amplitude), else
///   sqrt(|g| L) with gravity;
/// * Reynolds rho U L / mu of each viscous fluid (when U is known);
/// * with surface tension: Ohnesorge mu / sqrt(rho sigma L) of each fluid and, with gravity and two
///   fluids, Eotvos rho_1 g L^2 / sigma (rho_1: the fluid of the first fill entry, as in Hysing et
///   al. 2009) and Bond (rho_1 - rho_2) g L^2 / sigma;
/// * with two fluids: density and viscosity ratios and, with gravity, the Atwood number.
[[nodiscard]] std::vector<std::string> case_summary(const CaseSpec& spec, const ParticleSet& particles);

/// The progress of a run: on a terminal a live line redrawn in place, otherwise (or in log.txt) one
/// line every `log_interval` seconds. Rates are measured over the last `window` seconds.
class Progress {
 public:
  Progress(Log& log, bool terminal, double t_end, double log_interval = 5.0, double window = 30.0);

  /// After each step. Returns true when the periodic line was written (a good moment to refresh
  /// status.json too).
  /// `limit` names the time-step limit that set dt (TimeStepLimits::binding); empty: not shown.
  bool update(double t, std::int64_t step, double dt, std::string_view limit = {});

  /// The line as it is shown:
  /// "t = 0.25 / 1 (25.0 %)  step 120  dt 0.002 (capillary)  35.1 steps/s  ETA 0:00:21".
  [[nodiscard]] std::string line(double t, std::int64_t step, double dt, std::string_view limit = {}) const;

  [[nodiscard]] double steps_per_second() const;
  /// Wall seconds to t_end at the recent rate; < 0 if unknown.
  [[nodiscard]] double eta_seconds(double t) const;
  void set_t_end(double t_end) { t_end_ = t_end; }

 private:
  using Clock = std::chrono::steady_clock;
  struct Sample {
    Clock::time_point wall;
    double t;
    std::int64_t step;
  };
  Log& log_;
  bool terminal_;
  double t_end_;
  double log_interval_;
  double window_;
  std::deque<Sample> samples_;
  Clock::time_point last_log_;
  Clock::time_point last_live_;
};

}  // namespace mlpgr::runner
