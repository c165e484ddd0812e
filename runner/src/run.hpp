#pragma once
/// `run`, `resume` and `status` of mlpgr-runner (../shared/spec/interfaces.md §1.1, §2, §4).
///
/// A session: validate the case (nothing is created when it is bad), check the run directory
/// (a different case there is refused and left untouched), take its lock, start from t = 0 or from
/// the latest valid checkpoint (falling back past damaged ones), then step until time.end, a stop
/// signal or the --max-wall budget. Each step appends a history row; the step that crosses the next
/// snapshot time writes a snapshot; checkpoints follow the output options; the end, an interruption
/// and a failure are recorded in status.json.
///
/// Bit-exact resume: everything the loop decides from (the engine State and the runner's own
/// counters: next snapshot index, end time, wall total) is in the checkpoint, and on resume the
/// history rows and snapshots after the checkpoint's step are dropped, so the replay writes the same
/// bytes as the uninterrupted run (wall-clock columns aside).
#include <filesystem>
#include <optional>
#include <ostream>
#include <span>
#include <string>
#include <vector>

namespace mlpgr::runner {

/// Exit code of a run that stopped cleanly with a checkpoint (signal or --max-wall).
inline constexpr int exit_interrupted = 75;

struct RunOptions {
  std::filesystem::path manifest;  ///< `run`: the case file; empty for `resume`
  std::filesystem::path run_dir;
  std::vector<std::string> sets;   ///< --set KEY=VALUE, in order (`run` only)
  std::optional<double> end_time;  ///< --end-time: `run`: --set time.end=T; `resume`: the new end
  int threads = 0;                 ///< --threads; 0: OpenMP's default
  double max_wall = 0.0;           ///< --max-wall seconds; 0: none
  bool quiet = false;
  bool resume = false;  ///< `resume RUNDIR` rather than `run CASE --out RUNDIR`
};

/// Runs or resumes. Returns 0 (done) or exit_interrupted; throws ManifestError / InputError (bad
/// case, command line or run directory: exit 2), NumericalError (exit 3, status failed, the last good
/// checkpoint kept), anything else for a bug (exit 1). When it throws after the run directory was
/// taken, the message is already in log.txt and status.json; main() prints it.
int run_command(const RunOptions& options);

/// One line for `status RUNDIR`: case, state, t / t_end, step, last checkpoint, ETA. Throws
/// InputError when the directory is not a readable run directory.
[[nodiscard]] std::string status_line(const std::filesystem::path& run_dir);

/// `status RUNDIR...`: one line per run directory on `out` (errors on stderr). Returns 0, or 2 if
/// some directory could not be read.
int status_command(std::span<const std::filesystem::path> run_dirs, std::ostream& out);

}  // namespace mlpgr::runner
