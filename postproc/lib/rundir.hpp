#pragma once
/// Read access to a run directory (../shared/spec/interfaces.md §4) for mlpgr-postproc: the resolved
/// case.json (name, fluids, particle spacing) and the snapshots, through the store library
/// (runner/store/store.hpp). Every failure is a mlpgr::InputError (exit code 2) whose message names the
/// file and what was expected.
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "store.hpp"

namespace mlpgr::postproc {

class RunDir {
 public:
  /// Opens RUNDIR: checks that it is a directory, reads and checks case.json (object with a string
  /// "name", an object "fluids" and a positive number particles.spacing) and lists snapshots/<step>.h5.
  /// Throws InputError when any of this is missing or wrong, or when there is no snapshot at all.
  explicit RunDir(std::filesystem::path dir);

  [[nodiscard]] const std::filesystem::path& path() const { return dir_; }
  [[nodiscard]] const std::string& case_name() const { return name_; }
  [[nodiscard]] double spacing() const { return spacing_; }
  /// Period of the domain in x (domain.max - domain.min) when its left and right boundaries are
  /// "periodic", else 0; domain_min_x() is domain.min[0] (0 when the manifest has no domain).
  [[nodiscard]] double period_x() const { return period_x_; }
  [[nodiscard]] double domain_min_x() const { return domain_min_x_; }
  /// Fluid names in phase order: the phase index of a fluid is its position in the alphabetical order of
  /// the keys of "fluids" (the order the case builder assigns).
  [[nodiscard]] const std::vector<std::string>& fluids() const { return fluids_; }
  /// Phase index of fluid `name`; throws InputError naming the known fluids when there is none.
  [[nodiscard]] std::uint8_t phase_of(const std::string& name) const;

  [[nodiscard]] const std::vector<store::StepFile>& snapshot_files() const { return files_; }
  /// Reads snapshot i (0-based, in step order); DamagedFile (an InputError) when it fails its checks.
  [[nodiscard]] store::Snapshot read(std::size_t i) const;
  /// The times of all snapshots (reads every file once; cached).
  [[nodiscard]] const std::vector<double>& times() const;
  /// Index of the snapshot nearest to time t. Throws InputError when t lies outside the run, i.e. more
  /// than half the mean snapshot interval (1e-9 relative for a single snapshot) before the first or after
  /// the last snapshot time; the message gives the run's time range.
  [[nodiscard]] std::size_t nearest(double t) const;

 private:
  std::filesystem::path dir_;
  std::string name_;
  double spacing_ = 0.0;
  double period_x_ = 0.0;
  double domain_min_x_ = 0.0;
  std::vector<std::string> fluids_;
  std::vector<store::StepFile> files_;
  mutable std::vector<double> times_;
};

}  // namespace mlpgr::postproc
