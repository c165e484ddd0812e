#pragma once
// Shared helpers of the tests/runner/run_*.cpp tests: they drive the built mlpgr-runner as a user
// would (<build>/tests/test_runner_run_x -> <build>/bin/mlpgr-runner) and compare run directories
// through the store's readers.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../common/temp_dir.hpp"
#include "run_dir.hpp"
#include "store.hpp"

namespace run_support {

namespace fs = std::filesystem;

inline fs::path runner_binary() {
  return fs::canonical("/proc/self/exe").parent_path().parent_path() / "bin" / "mlpgr-runner";
}

inline fs::path source_dir() { return fs::path(MLPGR_SOURCE_DIR); }

inline fs::path case_file(const std::string& name) { return source_dir() / "cases" / (name + ".json"); }

using TempDir = test_common::TempDir;

inline std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void write_file(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << text;
}

/// Starts mlpgr-runner with `args` in the background, stdout and stderr to `output`.
inline pid_t spawn(const std::vector<std::string>& args, const fs::path& output) {
  std::vector<std::string> all = {runner_binary().string()};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (!freopen(output.c_str(), "w", stdout)) ::_exit(126);
    ::dup2(1, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

/// Exit code of a finished child: its code, or 128 + signal.
inline int wait_exit(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

struct Result {
  int code = -1;
  std::string output;  // stdout and stderr together
};

/// Runs mlpgr-runner to completion.
inline Result run(const std::vector<std::string>& args) {
  static int counter = 0;
  const fs::path out = fs::temp_directory_path() / ("mlpgr-run-output-" + std::to_string(::getpid()) + "-" +
                                                    std::to_string(counter++) + ".txt");
  Result r;
  r.code = wait_exit(spawn(args, out));
  r.output = read_file(out);
  fs::remove(out);
  return r;
}

/// Polls `ready` every 2 ms for at most `seconds`.
inline bool wait_until(const std::function<bool()>& ready, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (ready()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return ready();
}

/// Number of data rows in a history.csv (0 if absent).
inline int history_rows(const fs::path& run_dir) {
  const std::string text = read_file(run_dir / "history.csv");
  int lines = 0;
  for (char c : text) lines += c == '\n';
  return lines > 0 ? lines - 1 : 0;
}

/// The rows of history.csv with the wall-clock columns (wall_s and the t_* timings) left out.
inline std::vector<std::string> history_without_wall_clock(const fs::path& run_dir) {
  std::istringstream in(read_file(run_dir / "history.csv"));
  std::string line;
  std::vector<std::string> rows;
  std::vector<bool> keep;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) cells.push_back(cell);
    if (keep.empty()) {
      const auto& wall = mlpgr::runner::history_wall_clock_columns();
      for (const auto& c : cells) keep.push_back(std::find(wall.begin(), wall.end(), c) == wall.end());
    }
    std::string out;
    for (std::size_t i = 0; i < cells.size(); ++i) {
      if (i < keep.size() && !keep[i]) continue;
      out += (out.empty() ? "" : ",") + cells[i];
    }
    rows.push_back(out);
  }
  return rows;
}

template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

/// Empty when the two snapshots hold byte-identical datasets and the same step, time and dt;
/// otherwise what differs. (case_hash and code_version are not compared: a run stopped by
/// --end-time has another case.json.)
inline std::string snapshot_difference(const fs::path& a_file, const fs::path& b_file) {
  const mlpgr::store::Snapshot a = mlpgr::store::read_snapshot(a_file);
  const mlpgr::store::Snapshot b = mlpgr::store::read_snapshot(b_file);
  std::string d;
  if (a.header.step != b.header.step) d += " step";
  if (std::memcmp(&a.header.time, &b.header.time, sizeof(double)) != 0) d += " time";
  if (std::memcmp(&a.header.dt, &b.header.dt, sizeof(double)) != 0) d += " dt";
  if (!same_bytes(a.id, b.id)) d += " id";
  if (!same_bytes(a.position, b.position)) d += " position";
  if (!same_bytes(a.velocity, b.velocity)) d += " velocity";
  if (!same_bytes(a.pressure, b.pressure)) d += " pressure";
  if (!same_bytes(a.phase, b.phase)) d += " phase";
  if (!same_bytes(a.kind, b.kind)) d += " kind";
  if (!same_bytes(a.interface, b.interface)) d += " interface";
  if (a.extra.size() != b.extra.size()) {
    d += " extra-count";
  } else {
    for (std::size_t i = 0; i < a.extra.size(); ++i) {
      if (a.extra[i].name != b.extra[i].name || !same_bytes(a.extra[i].values, b.extra[i].values)) {
        d += " " + a.extra[i].name;
      }
    }
  }
  return d.empty() ? d : a_file.string() + " vs " + b_file.string() + ":" + d;
}

/// Step numbers of the snapshots of a run directory.
inline std::vector<std::int64_t> snapshot_steps(const fs::path& run_dir) {
  std::vector<std::int64_t> steps;
  for (const auto& f : mlpgr::store::list_snapshots(run_dir / "snapshots")) steps.push_back(f.step);
  return steps;
}

/// Expects two run directories to hold the same snapshots (same steps, identical datasets) and the
/// same history rows apart from the wall-clock columns.
inline void expect_same_results(const fs::path& reference, const fs::path& other) {
  const auto ref_steps = snapshot_steps(reference);
  EXPECT_EQ(ref_steps, snapshot_steps(other));
  EXPECT_GE(ref_steps.size(), 3u);
  for (std::int64_t step : ref_steps) {
    const std::string name = mlpgr::store::step_file_name(step);
    const fs::path b = other / "snapshots" / name;
    if (!fs::exists(b)) continue;
    EXPECT_EQ(snapshot_difference(reference / "snapshots" / name, b), "");
  }
  const auto ref_rows = history_without_wall_clock(reference);
  const auto rows = history_without_wall_clock(other);
  ASSERT_EQ(ref_rows.size(), rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) EXPECT_EQ(ref_rows[i], rows[i]) << "history row " << i;
}

inline bool contains(const std::string& text, const std::string& piece) {
  return text.find(piece) != std::string::npos;
}

/// The status.json of a run directory.
inline mlpgr::runner::RunStatus status_of(const fs::path& run_dir) {
  const auto st = mlpgr::runner::read_status(mlpgr::runner::RunPaths{run_dir});
  if (!st) throw std::runtime_error("no status.json in " + run_dir.string());
  return *st;
}

}  // namespace run_support
