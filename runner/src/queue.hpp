#pragma once
/// The run queue: `queue add | list | run` (../shared/spec/interfaces.md §1.1).
///
/// A queue is a directory (default ./mlpgr-queue):
///
///     QDIR/lock                   held by the one `queue run` at work
///     QDIR/log.txt                what `queue run` printed
///     QDIR/jobs/<name>/job.json   name, order, source manifest, case hash, when added
///     QDIR/jobs/<name>/case.json  the job's resolved manifest (a sweep's values set)
///     QDIR/jobs/<name>/state.json pending | running | interrupted | done | failed, message, exit code
///     QDIR/jobs/<name>/run/       the job's run directory
///     QDIR/jobs/<name>/output.txt what the job's runner printed
///
/// `queue run` starts each job as a child process of mlpgr-runner itself
/// (/proc/self/exe run case.json --out run --quiet), so a job is an ordinary run: interrupted jobs
/// resume from their checkpoints. Everything is on disk; a queue runner that is killed loses
/// nothing: its children get SIGTERM (they checkpoint and exit 75), and the next `queue run`
/// resumes every job left running or interrupted.
#include <filesystem>
#include <ostream>
#include <span>
#include <string>

namespace mlpgr::runner {

inline constexpr const char* default_queue_dir = "mlpgr-queue";

/// Validates every manifest (a sweep gives one job per combination) and adds the jobs; nothing is
/// added when one manifest is bad (ManifestError, exit 2). A job whose case is already queued is
/// skipped. Prints one line per job. Returns 0.
int queue_add(const std::filesystem::path& queue_dir, std::span<const std::string> manifests,
              std::ostream& out);

/// One line per job, in the order they were added: name, state, t / t_end, step, message.
int queue_list(const std::filesystem::path& queue_dir, std::ostream& out);

/// Runs the pending and interrupted jobs, `jobs` at a time, each with `threads` OpenMP threads
/// (0: the processors divided among the jobs). A failing job is marked failed and the queue goes
/// on. Returns 0 when no job is left to run, 75 when stopped by a signal (the running jobs were
/// interrupted with a checkpoint), 2 if another queue runner holds the queue.
int queue_run(const std::filesystem::path& queue_dir, int jobs, int threads, bool quiet);

}  // namespace mlpgr::runner
