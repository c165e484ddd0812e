#pragma once
/// `mlpgr-runner slurm`: sbatch job arrays that checkpoint before the time limit and requeue
/// themselves (issue 9; ../shared/notes/deps-and-slurm.md section 3 has what was measured).
///
/// For each manifest, under `--out DIR`:
///
///     DIR/<case>.sbatch           the job script: one array task per job of the manifest's sweep
///     DIR/<case>/cases/<job>.json each task's resolved manifest (sweep values set)
///     DIR/<case>/runs/<job>/      each task's run directory (plus slurm.json, below)
///     DIR/<case>/logs/            Slurm's output files, <array job id>_<task id>.out
///
/// A task runs `mlpgr-runner run` (the first time) or `resume` in the background and waits for it.
/// Slurm sends SIGUSR1 to the batch shell `--signal-lead` seconds before the time limit
/// (`--signal=B:USR1@N`); the script passes it on, the runner finishes its step, writes a
/// checkpoint and exits with 75, and the script requeues the task (`scontrol requeue
/// <array job id>_<task id>`) until the run is done or `--max-restarts` requeues were made.
/// The script records each task's state in RUNDIR/slurm.json, which `status` reads.
#include <filesystem>
#include <optional>
#include <ostream>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace mlpgr::runner {

/// The file a job script keeps in each run directory (docs/formats.md).
inline constexpr const char* slurm_record_file = "slurm.json";

struct SlurmOptions {
  std::vector<std::string> manifests;
  std::vector<std::string> sets;  ///< --set KEY=VALUE, applied to every manifest
  std::filesystem::path out;
  std::string time = "01:00:00";  ///< Slurm's --time, any of its formats
  std::string partition;          ///< "" : the cluster's default
  std::string account;            ///< "" : the user's default
  int cpus_per_task = 1;          ///< also the runner's --threads
  int signal_lead = 300;          ///< seconds before the time limit that SIGUSR1 comes
  int max_restarts = 20;          ///< requeues per task at most
  bool submit = false;            ///< run sbatch on each script
  std::filesystem::path runner;   ///< the mlpgr-runner the scripts call (absolute)
};

/// Slurm's --time text ("minutes", "minutes:seconds", "hours:minutes:seconds", "days-hours",
/// "days-hours:minutes", "days-hours:minutes:seconds") in seconds. Throws InputError when the
/// text is none of these or is zero.
[[nodiscard]] long parse_slurm_time(std::string_view text);

/// One array task of a job script.
struct SlurmTask {
  std::string name;  ///< file-system safe job name (cases/<name>.json, runs/<name>/)
  std::string hash;  ///< its case hash
};

/// What one job script is made of.
struct SlurmScript {
  std::string case_name;
  std::filesystem::path source;  ///< the manifest (absolute)
  std::filesystem::path base;    ///< DIR/<case> (absolute)
  std::vector<SlurmTask> tasks;
};

/// The text of a job script (deterministic: no dates, so a regenerated script is the same file).
[[nodiscard]] std::string slurm_script_text(const SlurmOptions& options, const SlurmScript& script);

/// Checks the options and every manifest, then writes the scripts (and, with --submit, submits
/// them, printing each job id). Nothing is written when something is wrong (InputError /
/// ManifestError: exit 2). Returns 0, or 1 when sbatch failed.
int slurm_command(const SlurmOptions& options, std::ostream& out);

/// RUNDIR/slurm.json, as the job script writes it.
struct SlurmRecord {
  std::string job;    ///< "<array job id>_<task id>"
  std::string state;  ///< running, requeued, interrupted, done, failed
  int restarts = 0;   ///< requeues so far (SLURM_RESTART_COUNT, plus one once requeued)
  int max_restarts = 0;
  std::optional<int> exit_code;  ///< the runner's last exit code
  std::string message;
  std::string updated;
};

/// Reads RUNDIR/slurm.json; nullopt if there is none; InputError if it does not parse.
[[nodiscard]] std::optional<SlurmRecord> read_slurm_record(const std::filesystem::path& run_dir);

}  // namespace mlpgr::runner
