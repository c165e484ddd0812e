#pragma once
/// Where a run's wall time went: the per-phase sums of a session's history.csv rows, and the table
/// that `mlpgr-runner` prints and writes to log.txt when the session ends (docs/formats.md).

#include <string>
#include <vector>

#include "run_dir.hpp"

namespace mlpgr::runner {

class Profile {
 public:
  /// Adds one step's row (not the step-0 row: its only cost is the initial snapshot, see add_io).
  void add_step(const HistoryRow& row);
  /// Adds I/O that belongs to no step: the initial snapshot, the checkpoint written on interruption.
  void add_io(double seconds) { io_outside_steps_ += seconds; }

  [[nodiscard]] long steps() const { return steps_; }

  /// The table, one line per entry: each phase's total seconds, seconds per step and share of the
  /// steps' time, then the steps' sum, the time outside steps and the session's wall time.
  [[nodiscard]] std::vector<std::string> table(double session_wall_s) const;

 private:
  long steps_ = 0;
  // In the order of the table: neighbours, interface, viscous, assembly, solve, correction, io, other.
  double phase_[9] = {};
  double steps_s_ = 0.0;
  double io_outside_steps_ = 0.0;
};

}  // namespace mlpgr::runner
