// mlpgr-runner: runs case manifests (../shared/spec/interfaces.md §1.1). Only main() maps exceptions to
// exit codes (§2). Each subcommand is one add_<name>() that declares its options and returns the
// action to run after parsing; add a subcommand by writing one more and listing it in main().
#include <CLI/CLI.hpp>
#include <exception>
#include <filesystem>
#include <functional>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "manifest.hpp"
#include "mlpgr/case.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/memory.hpp"
#include "mlpgr/version.hpp"
#include "queue.hpp"
#include "run.hpp"
#include "slurm.hpp"
#include "store.hpp"

namespace {

using Action = std::function<int()>;

struct Subcommand {
  CLI::App* app = nullptr;
  Action action;
};

/// `--set KEY=VALUE`, repeatable, in the order given (validate, run, slurm).
void add_set_option(CLI::App* sub, std::vector<std::string>& sets, const std::string& what) {
  sub->add_option(
         "--set", sets,
         "Override " + what + " by its dotted path, KEY=VALUE (VALUE is JSON or a string); repeatable")
      ->type_name("KEY=VALUE")
      ->allow_extra_args(false);
}

/// `validate CASE.json [--set KEY=VALUE]...`: schema and physics checks only. Prints the resolved
/// case JSON on stdout (exactly what a run writes as RUNDIR/case.json) and a summary on stderr: the
/// case hash, the particle counts and, for a sweep, every job.
Subcommand add_validate(CLI::App& app) {
  struct Args {
    std::string file;
    std::vector<std::string> sets;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "validate", "Check a case manifest (schema and physics) and print the resolved case");
  sub->add_option("case", args->file, "Case manifest (JSON, format mlpgr-case-1)")->required();
  add_set_option(sub, args->sets, "a value");
  return {sub, [args]() {
            mlpgr::runner::ResolvedCase base;
            const auto jobs = mlpgr::runner::expand_sweep(args->file, args->sets, &base);
            std::cout << base.json << std::flush;
            const mlpgr::ParticleSet particles =
                mlpgr::build_particles(base.spec, mlpgr::dummy_layers_for(base.spec.method));
            std::size_t counts[3] = {0, 0, 0};
            for (mlpgr::Kind k : particles.kind) ++counts[static_cast<int>(k)];
            std::cerr << args->file << ": valid; case " << base.spec.name << ", hash " << base.hash << "; "
                      << counts[0] << " fluid, " << counts[1] << " wall, " << counts[2]
                      << " dummy particles\n";
            if (jobs.size() > 1 || !jobs.front().suffix.empty()) {
              std::cerr << "sweep: " << jobs.size() << " jobs\n";
              for (const auto& job : jobs)
                std::cerr << "  " << job.resolved.spec.name << "  hash " << job.resolved.hash << "\n";
            }
            return 0;
          }};
}

/// The options `run` and `resume` share.
void add_session_options(CLI::App* sub, mlpgr::runner::RunOptions& o, std::shared_ptr<double>& end_time) {
  sub->add_option("--threads", o.threads, "OpenMP threads (default: OpenMP's, usually all processors)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--max-wall", o.max_wall,
                  "Stop cleanly, with a checkpoint, before this many seconds of wall time (exit 75)")
      ->type_name("SECONDS")
      ->check(CLI::PositiveNumber);
  sub->add_option("--end-time", *end_time, "End time; on resume it extends (or shortens) the run")
      ->type_name("T")
      ->check(CLI::PositiveNumber);
  sub->add_flag("--quiet", o.quiet, "No progress line and no log lines on the terminal (log.txt has them)");
}

/// `run CASE.json --out RUNDIR [...]`: a new run, or the resume of the same case in RUNDIR.
Subcommand add_run(CLI::App& app) {
  auto o = std::make_shared<mlpgr::runner::RunOptions>();
  auto end_time = std::make_shared<double>(0.0);
  CLI::App* sub = app.add_subcommand(
      "run", "Run a case into a run directory (resumes it if the directory holds the same case)");
  sub->add_option("case", o->manifest, "Case manifest (JSON, format mlpgr-case-1)")->required();
  sub->add_option("--out", o->run_dir, "Run directory (created; an existing one must hold the same case)")
      ->required()
      ->type_name("RUNDIR");
  add_set_option(sub, o->sets, "a value");
  add_session_options(sub, *o, end_time);
  return {sub, [o, end_time, sub]() {
            if (sub->count("--end-time") > 0) o->end_time = *end_time;
            return mlpgr::runner::run_command(*o);
          }};
}

/// `resume RUNDIR [...]`: continue from the latest valid checkpoint.
Subcommand add_resume(CLI::App& app) {
  auto o = std::make_shared<mlpgr::runner::RunOptions>();
  auto end_time = std::make_shared<double>(0.0);
  o->resume = true;
  CLI::App* sub = app.add_subcommand("resume", "Continue a run from its latest valid checkpoint");
  sub->add_option("rundir", o->run_dir, "Run directory")->required();
  add_session_options(sub, *o, end_time);
  return {sub, [o, end_time, sub]() {
            if (sub->count("--end-time") > 0) o->end_time = *end_time;
            return mlpgr::runner::run_command(*o);
          }};
}

/// `status RUNDIR...`
Subcommand add_status(CLI::App& app) {
  auto dirs = std::make_shared<std::vector<std::filesystem::path>>();
  CLI::App* sub =
      app.add_subcommand("status", "One line per run: case, state, t / t_end, step, last checkpoint, ETA");
  sub->add_option("rundir", *dirs, "Run directories")->required();
  return {sub, [dirs]() { return mlpgr::runner::status_command(*dirs, std::cout); }};
}

/// `queue add|list|run`
Subcommand add_queue(CLI::App& app) {
  struct Args {
    std::filesystem::path queue = mlpgr::runner::default_queue_dir;
    std::vector<std::string> manifests;
    int jobs = 1;
    int threads = 0;
    bool quiet = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand("queue", "A queue of runs in a directory (default ./mlpgr-queue)");
  sub->require_subcommand(1);
  auto queue_option = [a](CLI::App* s) {
    s->add_option("--queue", a->queue, "Queue directory")->type_name("QDIR")->capture_default_str();
  };
  CLI::App* add =
      sub->add_subcommand("add", "Add cases (a manifest with \"sweep\" adds one job per combination)");
  add->add_option("case", a->manifests, "Case manifests")->required();
  queue_option(add);
  CLI::App* list = sub->add_subcommand("list", "One line per job: name, state, progress, message");
  queue_option(list);
  CLI::App* run = sub->add_subcommand("run", "Run the pending and interrupted jobs, resuming each");
  queue_option(run);
  run->add_option("--jobs", a->jobs, "Jobs run side by side")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  run->add_option("--threads", a->threads,
                  "OpenMP threads per job (default: the processors divided among the jobs)")
      ->check(CLI::PositiveNumber);
  run->add_flag("--quiet", a->quiet, "Nothing on the terminal (QDIR/log.txt has it)");
  return {sub, [a, add, list, run]() {
            if (add->parsed()) return mlpgr::runner::queue_add(a->queue, a->manifests, std::cout);
            if (list->parsed()) return mlpgr::runner::queue_list(a->queue, std::cout);
            if (run->parsed()) return mlpgr::runner::queue_run(a->queue, a->jobs, a->threads, a->quiet);
            return 2;
          }};
}

/// `slurm CASE.json... --out DIR [...]`: sbatch job arrays (slurm.hpp).
Subcommand add_slurm(CLI::App& app) {
  auto o = std::make_shared<mlpgr::runner::SlurmOptions>();
  CLI::App* sub = app.add_subcommand(
      "slurm",
      "Write sbatch job arrays (one task per sweep job) that checkpoint before the time limit and requeue "
      "themselves until done");
  sub->add_option("case", o->manifests, "Case manifests (a \"sweep\" gives one array task per combination)")
      ->required();
  sub->add_option("--out", o->out, "Directory for DIR/<case>.sbatch and DIR/<case>/{cases,runs,logs}")
      ->required()
      ->type_name("DIR");
  add_set_option(sub, o->sets, "a value of every manifest");
  sub->add_option("--time", o->time, "Time limit of each task (sbatch --time: MM, HH:MM:SS, D-HH:MM, ...)")
      ->capture_default_str();
  sub->add_option("--partition", o->partition, "Slurm partition (default: the cluster's)");
  sub->add_option("--account", o->account, "Slurm account (default: yours)");
  sub->add_option("--cpus-per-task", o->cpus_per_task, "CPUs per task, also the runner's --threads")
      ->capture_default_str();
  sub->add_option("--signal-lead", o->signal_lead,
                  "Seconds before the time limit at which Slurm sends SIGUSR1 (the runner then checkpoints)")
      ->type_name("SECONDS")
      ->capture_default_str();
  sub->add_option("--max-restarts", o->max_restarts, "Requeues per task at most")->capture_default_str();
  sub->add_flag("--submit", o->submit, "Submit the scripts with sbatch and print the job ids");
  return {sub, [o]() { return mlpgr::runner::slurm_command(*o, std::cout); }};
}

}  // namespace

int main(int argc, char** argv) {
  mlpgr::keep_freed_memory();
  CLI::App app{
      "mlpgr-runner: validates and runs mlpgr case manifests, resumes and queues runs, writes Slurm job "
      "arrays",
      "mlpgr-runner"};
  app.set_version_flag("--version",
                       std::string("mlpgr-runner ") + mlpgr::version + " (git " + mlpgr::git_commit + ")");
  app.require_subcommand(0, 1);
  const std::vector<Subcommand> subcommands = {add_validate(app), add_run(app),   add_resume(app),
                                               add_status(app),   add_queue(app), add_slurm(app)};
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    for (const Subcommand& s : subcommands) {
      if (s.app->parsed()) return s.action();
    }
    std::cout << app.help();
    return 0;
  } catch (const mlpgr::runner::ManifestError& e) {
    std::cerr << e.what() << "\n";
    return 2;
  } catch (const mlpgr::InputError& e) {
    std::cerr << "mlpgr-runner: " << e.what() << "\n";
    return 2;
  } catch (const mlpgr::NumericalError& e) {
    std::cerr << "mlpgr-runner: numerical failure: " << e.what() << "\n";
    return 3;
  } catch (const mlpgr::store::WriteError& e) {
    std::cerr << "mlpgr-runner: cannot write: " << e.what() << "\n";
    return 1;
  } catch (const std::filesystem::filesystem_error& e) {
    std::cerr << "mlpgr-runner: file system error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "mlpgr-runner: internal error (a bug, please report it): " << e.what() << "\n";
    return 1;
  }
}
