#pragma once
/// The run directory of ../shared/spec/interfaces.md §4: its paths, status.json, history.csv and
/// log.txt, plus the small file helpers the runner and the queue share (atomic text writes).
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace mlpgr::runner {

/// Writes `text` to `path` atomically (../shared/style.md convention 6): `<path>.tmp`, fsync, rename,
/// fsync of the directory. A crash leaves the old file or the new one, never half of one.
/// Throws std::runtime_error naming the file when the file system fails.
void write_file_atomic(const std::filesystem::path& path, std::string_view text);

/// The whole file as text. Throws InputError naming the file when it cannot be read.
[[nodiscard]] std::string read_text_file(const std::filesystem::path& path);

/// A file-system (and shell) friendly name for a job: letters, digits and ._+- kept, anything else
/// becomes '_'; a name that would be empty or hidden gets a leading 'j'.
[[nodiscard]] std::string safe_file_name(const std::string& s);

/// Shortest decimal text that reads back as the same double (std::to_chars), e.g. "0.1", "1e-08".
[[nodiscard]] std::string format_double(double v);

/// "host" as gethostname gives it ("unknown" if that fails).
[[nodiscard]] std::string host_name();

/// Local time as "2026-12-13T10:17:20+0000".
[[nodiscard]] std::string now_iso8601();

/// Wall-clock duration as "1:02:03" (hours unbounded), "--" for a negative or non-finite value.
[[nodiscard]] std::string format_duration(double seconds);

/// The files of one run directory.
struct RunPaths {
  std::filesystem::path root;

  [[nodiscard]] std::filesystem::path case_json() const { return root / "case.json"; }
  [[nodiscard]] std::filesystem::path status_json() const { return root / "status.json"; }
  [[nodiscard]] std::filesystem::path history_csv() const { return root / "history.csv"; }
  [[nodiscard]] std::filesystem::path log_txt() const { return root / "log.txt"; }
  [[nodiscard]] std::filesystem::path lock() const { return root / "lock"; }
  [[nodiscard]] std::filesystem::path snapshots() const;
  [[nodiscard]] std::filesystem::path checkpoints() const;
};

/// What status.json holds. `state` is one of running, interrupted, done, failed.
struct RunStatus {
  std::string case_name;
  std::string case_hash;
  std::string state;
  double time = 0.0;
  double t_end = 0.0;
  std::int64_t step = 0;
  std::string last_checkpoint;  ///< relative to the run directory ("checkpoints/000000120.h5"); "" if none
  double wall_time = 0.0;       ///< wall-clock seconds spent on the run, all sessions
  std::string message;
  double steps_per_second = 0.0;  ///< recent rate; 0 if unknown
  double eta_s = -1.0;            ///< estimated wall seconds to t_end; < 0 if unknown
  int threads = 0;
  long pid = 0;
  std::string host;
  std::string updated;  ///< when status.json was written (now_iso8601)

  [[nodiscard]] nlohmann::json to_json() const;
  /// Throws InputError (naming `label`) when a field is missing or has the wrong type.
  static RunStatus from_json(const nlohmann::json& j, const std::string& label);
};

/// Writes status.json atomically (sets `updated`).
void write_status(const RunPaths& paths, RunStatus status);

/// Reads status.json; nullopt if the file does not exist; InputError if it cannot be parsed.
[[nodiscard]] std::optional<RunStatus> read_status(const RunPaths& paths);

/// One row of history.csv (interfaces.md §4 plus the per-part timings at the end of the row).
struct HistoryRow {
  std::int64_t step = 0;
  double time = 0, dt = 0, max_speed = 0, kinetic_energy = 0;
  std::vector<double> area;  ///< per fluid, in the order of CaseSpec::fluids
  int solver_iterations = 0;
  double solver_residual = 0;
  // Wall-clock columns (they differ between runs that are otherwise identical):
  double wall_s = 0;  ///< wall seconds the run has spent up to the end of this step, all sessions
  double t_neighbours = 0, t_viscous = 0, t_assembly = 0, t_solve = 0, t_correction = 0;
  double t_interface = 0;  ///< interface identification, normals and curvature
  double t_io = 0;         ///< writing this step's snapshot and checkpoint (step 0: the initial snapshot)
  double t_other = 0;      ///< t_step minus every part above: the rest of the engine step and the runner
  double t_step = 0;       ///< the whole step in the runner, from the engine call to the end of its I/O
  double t_mls = 0;        ///< MLS shape functions and stencils of the pressure rows (not in t_assembly)
};

/// Names of the wall-clock columns of history.csv (the ones a bit-exact comparison leaves out).
[[nodiscard]] const std::vector<std::string>& history_wall_clock_columns();

/// The header line of history.csv for these fluid names (no newline).
[[nodiscard]] std::string history_header(const std::vector<std::string>& fluids);

/// history.csv, opened for appending: each row is written and flushed at once, so a killed run
/// loses at most the row it was writing.
class History {
 public:
  /// Opens (or creates) the file. Rows with a step greater than `keep_through_step` are dropped
  /// first (the file is rewritten atomically), so a resumed run continues exactly after its
  /// checkpoint; a torn last line of a killed run goes the same way. `warnings` receives what was
  /// odd (a header that does not match, a missing row).
  History(const std::filesystem::path& path, const std::vector<std::string>& fluids,
          std::int64_t keep_through_step, std::vector<std::string>& warnings);

  /// Step of the last row kept or written (-1 if none).
  [[nodiscard]] std::int64_t last_step() const { return last_step_; }

  void append(const HistoryRow& row);

 private:
  std::filesystem::path path_;
  std::ofstream out_;
  std::int64_t last_step_ = -1;
};

/// What the runner prints: every line goes to log.txt (once it is open) and, unless quiet, to
/// stderr. Errors go to stderr even when quiet.
class Log {
 public:
  explicit Log(bool quiet) : quiet_(quiet) {}
  /// Opens log.txt for appending; the lines logged before are written to it first.
  void open(const std::filesystem::path& file);
  void info(const std::string& line);
  void warning(const std::string& line);  ///< "warning: " + line
  void error(const std::string& line);    ///< to stderr even when quiet
  /// A line for log.txt only (e.g. the periodic progress line when the terminal shows a live one).
  void file_only(const std::string& line);
  /// The live progress line of a terminal: redrawn in place (\r), stderr only, not when quiet.
  /// Other lines clear it first; end_live() moves past it.
  void live(const std::string& line);
  void end_live();
  [[nodiscard]] bool quiet() const { return quiet_; }

 private:
  void to_file(const std::string& line);
  void to_stderr(const std::string& line);
  bool quiet_;
  bool live_shown_ = false;
  std::ofstream file_;
  std::vector<std::string> pending_;
};

}  // namespace mlpgr::runner
