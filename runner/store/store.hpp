#pragma once
/// mlpgr_store: the one place where the HDF5 layout of snapshots and checkpoints is written down
/// (../shared/spec/interfaces.md §4, docs/formats.md). The runner writes with it, postproc reads with it.
///
/// Writes are atomic: the file is written as `<path>.tmp`, flushed, closed, fsync'ed, renamed to
/// `<path>`, and the directory is fsync'ed, so a crash never leaves a half-written file under a real
/// name. Every dataset is chunked with HDF5's Fletcher32 checksum filter, metadata carry HDF5's own
/// checksums (file format 1.10), and the root attribute `complete` = 1 is written last. Readers check
/// all of that and throw DamagedFile, naming the file and what is wrong.
///
/// Doubles are stored as IEEE F64LE and read back without conversion: a round trip gives the same bytes.
///
/// HDF5 errors become exceptions: the store switches HDF5's automatic error printing off for the process.
/// Not thread-safe (Debian's serial HDF5 is not): call from one thread at a time.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "mlpgr/errors.hpp"
#include "mlpgr/geometry.hpp"
#include "mlpgr/particles.hpp"
#include "mlpgr/state.hpp"

namespace mlpgr::store {

/// A snapshot or checkpoint that cannot be trusted: not HDF5, truncated, wrong format, no completeness
/// mark, a checksum failure, a missing dataset, inconsistent sizes or values. The message starts with
/// the file's path. It is an InputError, so the programs map it to exit code 2 (bad run directory).
class DamagedFile : public InputError {
 public:
  using InputError::InputError;
};

/// Writing failed (directory missing, disk full, permissions, ...); the message names the file.
/// Nothing was left under the final name.
class WriteError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

inline constexpr std::string_view snapshot_format = "mlpgr-snapshot-1";
inline constexpr std::string_view checkpoint_format = "mlpgr-checkpoint-1";

/// The sub-directories of a run directory that hold the files (interfaces.md §4).
inline constexpr std::string_view snapshots_dir = "snapshots";
inline constexpr std::string_view checkpoints_dir = "checkpoints";

/// "mlpgr <version> (git <commit>)", written as the root attribute `code_version`.
[[nodiscard]] std::string code_version();

/// The root attributes common to both kinds of file.
struct Header {
  std::string format;        ///< snapshot_format or checkpoint_format
  std::string case_hash;     ///< hash of the resolved case.json: which run the file belongs to
  std::int64_t step = 0;     ///< State::step
  double time = 0.0;         ///< State::time
  double dt = 0.0;           ///< State::dt
  std::string code_version;  ///< of the program that wrote the file
};

/// An extra per-particle double field of a snapshot (e.g. `curvature`, `pressure_other`), stored as the
/// dataset `name`, of shape (N) when components == 1 or (N x 2) when components == 2.
struct ExtraField {
  std::string name;
  int components = 1;
  std::span<const double> values;  ///< N * components values, row-major (x0, y0, x1, y1, ...)

  [[nodiscard]] static ExtraField scalar(std::string name, std::span<const double> values);
  [[nodiscard]] static ExtraField vector(std::string name, std::span<const Vec2> values);
};

struct SnapshotInfo {
  std::string case_hash;
  std::vector<ExtraField> extra;  ///< names must differ from the standard datasets and from each other
};

struct CheckpointInfo {
  std::string case_hash;
  /// Opaque text the runner keeps for itself (JSON: next snapshot time, snapshot count, ...), stored as
  /// the root attribute `runner_state`. Must not end with a NUL character.
  std::string runner_state;
};

/// Writes the snapshot of `state` to `path` (atomically, see above). Throws InputError when the state or
/// an extra field is inconsistent (nothing is created), WriteError when HDF5 or the file system fails.
void write_snapshot(const std::filesystem::path& path, const State& state, const SnapshotInfo& info);

/// Writes a checkpoint: everything in `state` needed to continue bit for bit, plus info.runner_state.
/// Same atomicity and errors as write_snapshot.
void write_checkpoint(const std::filesystem::path& path, const State& state, const CheckpointInfo& info);

/// An extra dataset read back from a snapshot.
struct ExtraData {
  std::string name;
  int components = 1;          ///< 1: shape (N); 2: shape (N x 2)
  std::vector<double> values;  ///< N * components values, row-major
};

/// What a snapshot holds. `interface` is 0/1 per particle.
struct Snapshot {
  Header header;
  std::vector<std::int64_t> id;
  std::vector<Vec2> position;
  std::vector<Vec2> velocity;
  std::vector<double> pressure;
  std::vector<std::uint8_t> phase;
  std::vector<Kind> kind;
  std::vector<std::uint8_t> interface;
  std::vector<ExtraData> extra;  ///< sorted by name

  [[nodiscard]] std::size_t size() const { return id.size(); }
  /// The extra dataset `name`, or nullptr.
  [[nodiscard]] const ExtraData* find_extra(std::string_view name) const;
};

struct Checkpoint {
  Header header;
  State state;  ///< time, step and dt equal header.time, header.step, header.dt
  std::string runner_state;
};

/// Reads and checks a snapshot; throws DamagedFile (message: path and what is wrong).
[[nodiscard]] Snapshot read_snapshot(const std::filesystem::path& path);

/// Reads and checks a checkpoint; throws DamagedFile (message: path and what is wrong).
[[nodiscard]] Checkpoint read_checkpoint(const std::filesystem::path& path);

/// File name of the snapshot or checkpoint of a step: the step zero-padded to 9 digits, ".h5"
/// (e.g. "000001200.h5"; steps of 10 digits or more just get longer). Throws InputError if step < 0.
[[nodiscard]] std::string step_file_name(std::int64_t step);

/// One `<step>.h5` file of a snapshots/ or checkpoints/ directory.
struct StepFile {
  std::int64_t step = 0;
  std::filesystem::path path;
};

/// The `<digits>.h5` files of `dir`, sorted by step (ascending). Everything else (`*.tmp` leftovers of
/// interrupted writes, other names) is ignored. A directory that does not exist gives an empty list.
[[nodiscard]] std::vector<StepFile> list_step_files(const std::filesystem::path& dir);
[[nodiscard]] inline std::vector<StepFile> list_snapshots(const std::filesystem::path& dir) {
  return list_step_files(dir);
}
[[nodiscard]] inline std::vector<StepFile> list_checkpoints(const std::filesystem::path& dir) {
  return list_step_files(dir);
}

struct FoundCheckpoint {
  std::filesystem::path path;
  Checkpoint checkpoint;
};

/// Called for each checkpoint that latest_valid_checkpoint skips: its path and why (the DamagedFile
/// message).
using SkipCallback = std::function<void(const std::filesystem::path& path, const std::string& reason)>;

/// Reads the checkpoints of `dir` from the newest down and returns the first one that passes every
/// check; each damaged one on the way is reported to on_skip (may be empty). nullopt when none is valid
/// or there are none.
[[nodiscard]] std::optional<FoundCheckpoint> latest_valid_checkpoint(const std::filesystem::path& dir,
                                                                     const SkipCallback& on_skip = {});

/// Deletes the oldest checkpoints of `dir` (by step) so that at most `keep` remain; returns the deleted
/// paths. Throws InputError if keep < 1, WriteError if a file cannot be removed.
std::vector<std::filesystem::path> rotate_checkpoints(const std::filesystem::path& dir, int keep);

namespace testing {
/// Test hook: when set, the writers call it at each stage of a write ("create", "dataset:<name>" after
/// each dataset, "complete" just before the completeness mark, "closed" after close and fsync, before
/// the rename). A hook that throws makes the write fail there; one that calls _exit simulates a crash.
void set_write_hook(std::function<void(std::string_view stage)> hook);
}  // namespace testing

}  // namespace mlpgr::store
