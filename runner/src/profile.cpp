// The end-of-session profile table (profile.hpp).
#include "profile.hpp"

#include <cstdio>

namespace mlpgr::runner {

namespace {

// Phase names as in the t_<name> columns of history.csv, with what each one covers.
constexpr int kPhases = 9;
constexpr const char* phase_names[kPhases] = {"neighbours", "interface", "viscous", "mls",  "assembly",
                                              "solve",      "correction", "io",     "other"};
constexpr const char* phase_meaning[kPhases] = {
    "neighbour search",
    "interface identification, normals, curvature",
    "viscous term and interface velocity conditions",
    "MLS shape functions and stencils of the pressure rows",
    "the rest of the pressure matrix assembly",
    "linear solve",
    "pressure gradient, velocity and position update",
    "snapshot and checkpoint writing",
    "the rest of the step (engine and runner)",
};

std::string line(const char* name, double total, double per_step, double share, const char* meaning) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "  %-11s %11.3f %12.6f %6.1f %%  %s", name, total, per_step, 100.0 * share,
                meaning);
  return buf;
}

}  // namespace

void Profile::add_step(const HistoryRow& row) {
  ++steps_;
  const double parts[kPhases] = {row.t_neighbours, row.t_interface,  row.t_viscous, row.t_mls, row.t_assembly,
                                 row.t_solve,      row.t_correction, row.t_io,      row.t_other};
  for (int k = 0; k < kPhases; ++k) phase_[k] += parts[k];
  steps_s_ += row.t_step;
}

std::vector<std::string> Profile::table(double session_wall_s) const {
  std::vector<std::string> out;
  const double n = steps_ > 0 ? static_cast<double>(steps_) : 1.0;
  out.push_back("profile of this session: " + std::to_string(steps_) + " step" + (steps_ == 1 ? "" : "s") +
                ", wall-clock seconds");
  char head[160];
  std::snprintf(head, sizeof head, "  %-11s %11s %12s %8s  %s", "phase", "total s", "s per step", "share",
                "what");
  out.push_back(head);
  for (int k = 0; k < kPhases; ++k) {
    out.push_back(line(phase_names[k], phase_[k], phase_[k] / n, steps_s_ > 0.0 ? phase_[k] / steps_s_ : 0.0,
                       phase_meaning[k]));
  }
  out.push_back(line("steps", steps_s_, steps_s_ / n, steps_s_ > 0.0 ? 1.0 : 0.0, "sum of the above"));
  const double outside = session_wall_s - steps_s_;
  char buf[256];
  std::snprintf(
      buf, sizeof buf,
      "  %-11s %11.3f %12s %8s  start-up, loading, end (%.3f s of it writing snapshots and checkpoints)",
      "outside", outside, "", "", io_outside_steps_);
  out.push_back(buf);
  std::snprintf(buf, sizeof buf, "  %-11s %11.3f %12s %8s  %s", "session", session_wall_s, "", "",
                "wall time of this session");
  out.push_back(buf);
  return out;
}

}  // namespace mlpgr::runner
