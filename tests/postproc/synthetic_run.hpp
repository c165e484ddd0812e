#pragma once
// Synthetic run directories for the postproc tests: case.json written here, snapshots through the store
// library (runner/store/store.hpp), so the tests do not depend on the runner.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "mlpgr/state.hpp"
#include "store.hpp"

namespace synth {

namespace fs = std::filesystem;

/// A fresh empty directory under the temporary directory, removed by the destructor.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& tag) {
    path = fs::temp_directory_path() / ("mlpgr_postproc_" + tag + "_" + std::to_string(::getpid()));
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

/// Writes RUNDIR/case.json: name, fluids (given in any order), spacing, domain [0, lx] x [0, ly].
inline void write_case(const fs::path& run, const std::string& name, const std::vector<std::string>& fluids,
                       double spacing, double lx = 1.0, double ly = 1.0, bool periodic_x = false) {
  fs::create_directories(run / "snapshots");
  std::ofstream f(run / "case.json");
  f << "{\"format\": \"mlpgr-case-1\", \"name\": \"" << name << "\", \"fluids\": {";
  for (std::size_t i = 0; i < fluids.size(); ++i) {
    f << (i ? ", " : "") << "\"" << fluids[i] << "\": {\"density\": 1.0, \"kinematic_viscosity\": 0.01}";
  }
  const char* b = periodic_x ? "periodic" : "wall";
  f << "}, \"particles\": {\"spacing\": " << spacing << "}, \"domain\": {\"min\": [0.0, 0.0], \"max\": [" << lx
    << ", " << ly << "], \"boundaries\": {\"left\": \"" << b << "\", \"right\": \"" << b
    << "\", \"bottom\": \"wall\", \"top\": \"wall\"}}}\n";
}

/// Writes RUNDIR/snapshots/<step>.h5 of `state` (time and step taken from it), with optional extras.
inline void write_snap(const fs::path& run, const mlpgr::State& state,
                       const std::vector<mlpgr::store::ExtraField>& extra = {}) {
  mlpgr::store::SnapshotInfo info;
  info.case_hash = "synthetic";
  info.extra = extra;
  mlpgr::store::write_snapshot(run / "snapshots" / mlpgr::store::step_file_name(state.step), state, info);
}

inline mlpgr::State make_state(double time, std::int64_t step) {
  mlpgr::State s;
  s.time = time;
  s.step = step;
  return s;
}

/// Finishes a state built with particles.add(): sizes the other per-particle vectors.
inline void finish(mlpgr::State& s) {
  const auto n = s.particles.size();
  s.acceleration.assign(n, mlpgr::Vec2::Zero());
  s.nodal_pressure.assign(n, 0.0);
  s.nodal_pressure_other.assign(n, 0.0);
}

/// Runs a shell command, returns its exit status; stdout+stderr into *output.
inline int run_command(const std::string& cmd, std::string* output = nullptr) {
  std::string full = cmd + " 2>&1";
  FILE* p = ::popen(full.c_str(), "r");
  if (p == nullptr) return -1;
  std::string text;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) text.append(buf, n);
  const int status = ::pclose(p);
  if (output != nullptr) *output = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

inline std::string exe() { return std::string("'") + MLPGR_POSTPROC_EXE + "'"; }

/// Numeric rows of a CSV text after its header; header returned in *header.
inline std::vector<std::vector<double>> parse_csv(const std::string& text, std::string* header = nullptr) {
  std::vector<std::vector<double>> rows;
  std::size_t pos = 0;
  bool first = true;
  while (pos < text.size()) {
    auto end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(pos, end - pos);
    pos = end + 1;
    if (line.empty()) continue;
    if (first) {
      first = false;
      if (header) *header = line;
      continue;
    }
    std::vector<double> row;
    std::size_t p = 0;
    while (p <= line.size()) {
      auto c = line.find(',', p);
      if (c == std::string::npos) c = line.size();
      row.push_back(std::stod(line.substr(p, c - p)));
      p = c + 1;
    }
    rows.push_back(row);
  }
  return rows;
}

}  // namespace synth
