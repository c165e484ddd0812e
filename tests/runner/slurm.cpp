// `mlpgr-runner slurm` (issue 9): the time formats sbatch takes, the generated job script (one array
// task per sweep job, --signal, --requeue, the resolved manifests beside it), argument errors (exit 2,
// nothing written), and the script's own logic run under bash with a stand-in scontrol: SIGUSR1 ->
// checkpoint -> self-requeue, SIGTERM -> no requeue, --max-restarts, a failing runner, and what
// `status` makes of each. The real Slurm test is tests/slurm/run.sh.
#include "slurm.hpp"

#include <fcntl.h>
#include <spawn.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "manifest.hpp"
#include "run.hpp"
#include "run_support.hpp"

namespace {

using namespace run_support;
using mlpgr::runner::parse_slurm_time;
using nlohmann::json;

TEST(SlurmTime, AcceptsEveryFormOfSbatchTime) {
  EXPECT_EQ(parse_slurm_time("90"), 90 * 60);  // minutes
  EXPECT_EQ(parse_slurm_time("1:30"), 90);     // minutes:seconds
  EXPECT_EQ(parse_slurm_time("01:00:00"), 3600);
  EXPECT_EQ(parse_slurm_time("2-0"), 2 * 86400);  // days-hours
  EXPECT_EQ(parse_slurm_time("1-2:3"), 86400 + 2 * 3600 + 3 * 60);
  EXPECT_EQ(parse_slurm_time("1-2:3:4"), 86400 + 2 * 3600 + 3 * 60 + 4);
}

TEST(SlurmTime, RejectsWhatIsNotATimeLimit) {
  for (const char* bad : {"", "0", "0:00:00", "1h", "1:2:3:4", "-5", "1-", "a:b", "1::2", "1-2-3"}) {
    EXPECT_THROW((void)parse_slurm_time(bad), mlpgr::InputError) << '"' << bad << '"';
  }
}

/// The channel case at dx = 0.05 (95 fluid particles), with a two-value sweep over its end time:
/// the first job ends almost at once, the second runs until it is stopped.
json channel_sweep(const std::string& name) {
  json m = json::parse(read_file(case_file("poiseuille-channel")));
  m["name"] = name;
  m["particles"]["spacing"] = 0.05;
  m["time"]["end"] = 0.01;
  m["output"]["snapshot_interval"] = 0.01;
  m["sweep"] = {{"time.end", {0.01, 1000.0}}};
  return m;
}

fs::path write_manifest(const TempDir& tmp, const std::string& file, const json& m) {
  write_file(tmp / file, m.dump(2));
  return tmp / file;
}

TEST(SlurmScript, OneArrayTaskPerSweepJobWithSignalRequeueAndTheResolvedManifests) {
  TempDir tmp("slurm");
  const fs::path manifest = write_manifest(tmp, "chan.json", channel_sweep("chan"));
  const fs::path out = tmp / "out";
  Result r =
      run({"slurm", manifest.string(), "--out", out.string(), "--time", "2:00:00", "--signal-lead", "600",
           "--cpus-per-task", "4", "--partition", "short", "--account", "proj-42", "--max-restarts", "7"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "chan.sbatch: 2 array tasks")) << r.output;
  const std::string script = read_file(out / "chan.sbatch");
  for (const char* line :
       {"#!/bin/bash\n", "\n#SBATCH --job-name=chan\n", "\n#SBATCH --array=0-1\n",
        "\n#SBATCH --cpus-per-task=4\n", "\n#SBATCH --time=2:00:00\n", "\n#SBATCH --partition=short\n",
        "\n#SBATCH --account=proj-42\n", "\n#SBATCH --signal=B:USR1@600\n", "\n#SBATCH --requeue\n",
        "\n#SBATCH --open-mode=append\n", "\nMAX_RESTARTS=7 ", "scontrol requeue \"$JOB\"",
        "JOB=${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-local}}_$TASK", "\"$RUNNER\" resume \"$RUN\"",
        "\"$RUNNER\" run \"$CASE\" --out \"$RUN\""}) {
    EXPECT_TRUE(contains(script, line)) << "missing: " << line << "\n" << script;
  }
  EXPECT_TRUE(contains(script, "#SBATCH --output=" + out.string() + "/chan/logs/%A_%a.out\n"));
  // The tasks in sweep order, each with the resolved manifest that expand_sweep gives.
  const auto jobs = mlpgr::runner::expand_sweep(manifest);
  ASSERT_EQ(jobs.size(), 2u);
  std::size_t previous = 0;
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    const std::string name = jobs[i].resolved.spec.name;
    const std::size_t at = script.find("\n  " + name + "  # " + std::to_string(i) + ": case hash " +
                                       jobs[i].resolved.hash + "\n");
    ASSERT_NE(at, std::string::npos) << name << "\n" << script;
    EXPECT_GT(at, previous);
    previous = at;
    EXPECT_EQ(read_file(out / "chan" / "cases" / (name + ".json")), jobs[i].resolved.json);
  }
  EXPECT_TRUE(fs::is_directory(out / "chan" / "runs"));
  EXPECT_TRUE(fs::is_directory(out / "chan" / "logs"));  // sbatch does not create --output's directory
  EXPECT_EQ(std::system(("bash -n '" + (out / "chan.sbatch").string() + "'").c_str()), 0);
  // Regenerating with the same cases is fine (the same file); the defaults leave out partition and
  // account.
  r = run({"slurm", manifest.string(), "--out", out.string()});
  ASSERT_EQ(r.code, 0) << r.output;
  const std::string again = read_file(out / "chan.sbatch");
  EXPECT_FALSE(contains(again, "--partition")) << again;
  EXPECT_FALSE(contains(again, "--account")) << again;
  EXPECT_TRUE(contains(again, "\n#SBATCH --time=01:00:00\n#SBATCH --signal=B:USR1@300\n")) << again;
  EXPECT_TRUE(contains(again, "\n#SBATCH --cpus-per-task=1\n")) << again;
}

TEST(SlurmScript, BadArgumentsExitWithTwoAndWriteNothing) {
  TempDir tmp("slurm");
  const fs::path manifest = write_manifest(tmp, "chan.json", channel_sweep("chan"));
  json bad = channel_sweep("other");
  bad["fluids"]["fluid"]["density"] = -1.0;
  const fs::path bad_manifest = write_manifest(tmp, "bad.json", bad);
  const fs::path twin = write_manifest(tmp, "twin.json", channel_sweep("chan"));
  const fs::path out = tmp / "out";
  const std::string m = manifest.string();
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{m, "--time", "1h"}, "--time \"1h\""},
      {{m, "--time", "0"}, "must be positive"},
      {{m, "--time", "10", "--signal-lead", "600"}, "is not shorter than --time"},
      {{m, "--signal-lead", "0"}, "--signal-lead must be between 1 and 65535"},
      {{m, "--max-restarts", "-1"}, "--max-restarts must be >= 0"},
      {{m, "--cpus-per-task", "0"}, "--cpus-per-task must be >= 1"},
      {{m, "--partition", "a b"}, "cannot go into an #SBATCH line"},
      {{m, "--account", "x\ny"}, "cannot go into an #SBATCH line"},
      {{m, "--set", "particles.spacing=-1"}, "/particles/spacing"},
      {{m, bad_manifest.string()}, "/fluids/fluid/density"},
      {{m, twin.string()}, "also named \"chan\""},
      {{(tmp / "missing.json").string()}, "missing.json"},
  };
  for (const Case& c : cases) {
    std::vector<std::string> args = {"slurm"};
    args.insert(args.end(), c.args.begin(), c.args.end());
    args.insert(args.end(), {"--out", out.string()});
    Result r = run(args);
    EXPECT_EQ(r.code, 2) << c.message << "\n" << r.output;
    EXPECT_TRUE(contains(r.output, c.message)) << "expected \"" << c.message << "\" in:\n" << r.output;
    EXPECT_FALSE(fs::exists(out)) << c.message;
  }
  // An --out path that #SBATCH --output cannot hold (% would be expanded by Slurm).
  Result r = run({"slurm", m, "--out", (tmp / "a%b").string()});
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_FALSE(fs::exists(tmp / "a%b"));
  // An --out that already holds other cases for the same task names is refused, and left as it was.
  ASSERT_EQ(run({"slurm", m, "--out", out.string()}).code, 0);
  const std::string before = read_file(out / "chan.sbatch");
  r = run({"slurm", m, "--out", out.string(), "--set", "fluids.fluid.density=2", "--time", "30"});
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "holds a different case")) << r.output;
  EXPECT_EQ(read_file(out / "chan.sbatch"), before);
}

// ---------------------------------------------------------------------------------------------
// The job script's logic, under bash, with SLURM_* set by hand and a stand-in scontrol.

class JobScript : public ::testing::Test {
 protected:
  void SetUp() override {
    manifest_ = write_manifest(tmp_, "chan.json", channel_sweep("chan"));
    ASSERT_EQ(
        run({"slurm", manifest_.string(), "--out", (tmp_ / "out").string(), "--max-restarts", "2"}).code, 0);
    for (const auto& job : mlpgr::runner::expand_sweep(manifest_)) names_.push_back(job.resolved.spec.name);
    fs::create_directories(tmp_ / "bin");
    write_file(tmp_ / "bin" / "scontrol",
               "#!/bin/sh\necho \"$@\" >> '" + (tmp_ / "scontrol.log").string() + "'\n");
    fs::permissions(tmp_ / "bin" / "scontrol", fs::perms::owner_all);
  }

  /// Starts the script as Slurm would start array task `task` after `restarts` requeues.
  pid_t start(int task, int restarts, const std::string& runner = runner_binary().string()) {
    const std::string path = (tmp_ / "bin").string() + ":" + std::getenv("PATH");
    std::vector<std::string> all = {"/usr/bin/env",
                                    "PATH=" + path,
                                    "MLPGR_RUNNER=" + runner,
                                    "SLURM_JOB_ID=" + std::to_string(100 + task),
                                    "SLURM_ARRAY_JOB_ID=77",
                                    "SLURM_ARRAY_TASK_ID=" + std::to_string(task),
                                    "SLURM_RESTART_COUNT=" + std::to_string(restarts),
                                    "bash",
                                    (tmp_ / "out" / "chan.sbatch").string()};
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    const fs::path output = tmp_ / ("task" + std::to_string(task) + ".out");
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, output.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    pid_t pid = 0;
    const int error = ::posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (error != 0) throw std::runtime_error("cannot start bash: " + std::string(std::strerror(error)));
    return pid;
  }

  /// One segment of array task 1, started after `restarts` requeues and sent `sig` once it is
  /// stepping. Returns the batch shell's exit code.
  int segment(int restarts, int sig) {
    const pid_t pid = start(1, restarts);
    signal_when_running(pid, 1, sig);
    return wait_exit(pid);
  }

  fs::path run_dir(int task) const { return tmp_ / "out" / "chan" / "runs" / names_[task]; }

  /// Waits until the task's runner is stepping, then signals the batch shell.
  void signal_when_running(pid_t pid, int task, int sig) {
    ASSERT_TRUE(wait_until(
        [&] {
          try {
            const auto st = mlpgr::runner::read_status(mlpgr::runner::RunPaths{run_dir(task)});
            return st && st->state == "running" && st->step > 0;
          } catch (const std::exception&) {
            return false;
          }
        },
        60))
        << read_file(tmp_ / ("task" + std::to_string(task) + ".out"));
    ::kill(pid, sig);
  }

  json record(int task) const { return json::parse(read_file(run_dir(task) / "slurm.json")); }
  std::string scontrol_calls() const { return read_file(tmp_ / "scontrol.log"); }
  std::string output(int task) const { return read_file(tmp_ / ("task" + std::to_string(task) + ".out")); }

  TempDir tmp_{"slurm-script"};
  fs::path manifest_;
  std::vector<std::string> names_;
};

TEST_F(JobScript, AFinishedRunIsRecordedDoneWithoutRequeue) {
  EXPECT_EQ(wait_exit(start(0, 0)), 0) << output(0);
  const json rec = record(0);
  EXPECT_EQ(rec["state"], "done");
  EXPECT_EQ(rec["restarts"], 0);
  EXPECT_EQ(rec["job"], "77_0");
  EXPECT_EQ(scontrol_calls(), "");
  const std::string line = mlpgr::runner::status_line(run_dir(0));
  EXPECT_TRUE(contains(line, "  done  ")) << line;
  EXPECT_TRUE(contains(line, "slurm 77_0, 0 restarts")) << line;
}

TEST_F(JobScript, UsrOneCheckpointsAndRequeuesSigtermDoesNotAndMaxRestartsStops) {
  // Segment 1: Slurm's warning -> the runner checkpoints (75) -> the task requeues itself.
  EXPECT_EQ(segment(0, SIGUSR1), 0) << output(1);
  EXPECT_EQ(scontrol_calls(), "requeue 77_1\n");
  json rec = record(1);
  EXPECT_EQ(rec["state"], "requeued");
  EXPECT_EQ(rec["restarts"], 1);
  EXPECT_EQ(rec["exit_code"], 75);
  EXPECT_TRUE(contains(read_file(run_dir(1) / "log.txt"), "interrupted by SIGUSR1"));
  std::string line = mlpgr::runner::status_line(run_dir(1));
  EXPECT_TRUE(contains(line, "  requeued  ")) << line;
  EXPECT_TRUE(contains(line, "slurm 77_1, 1 restart")) << line;

  // Segment 2 resumes; SIGTERM (scancel) checkpoints too, but the task is not requeued.
  EXPECT_EQ(segment(1, SIGTERM), 75) << output(1);
  EXPECT_EQ(scontrol_calls(), "requeue 77_1\n");
  EXPECT_TRUE(contains(output(1), "restart 1: resuming")) << output(1);
  EXPECT_TRUE(contains(read_file(run_dir(1) / "log.txt"), "resuming from checkpoints/"));
  rec = record(1);
  EXPECT_EQ(rec["state"], "interrupted");
  line = mlpgr::runner::status_line(run_dir(1));
  EXPECT_TRUE(contains(line, "  interrupted  ")) << line;
  EXPECT_TRUE(contains(line, "not requeued")) << line;

  // Segment 3, after --max-restarts 2 requeues: checkpointed, not requeued, exit 75.
  EXPECT_EQ(segment(2, SIGUSR1), 75) << output(1);
  EXPECT_EQ(scontrol_calls(), "requeue 77_1\n");
  rec = record(1);
  EXPECT_EQ(rec["state"], "interrupted");
  EXPECT_EQ(rec["restarts"], 2);
  EXPECT_TRUE(contains(rec["message"].get<std::string>(), "MAX_RESTARTS")) << rec.dump();
}

TEST_F(JobScript, AFailingRunnerIsRecordedFailedAndNotRequeued) {
  EXPECT_EQ(wait_exit(start(0, 0, "/bin/false")), 1) << output(0);
  EXPECT_EQ(record(0)["state"], "failed");
  EXPECT_EQ(scontrol_calls(), "");
  const std::string line = mlpgr::runner::status_line(run_dir(0));
  EXPECT_TRUE(contains(line, "failed")) << line;
  EXPECT_TRUE(contains(line, "exited with code 1")) << line;
  // An index outside the array is refused.
  EXPECT_EQ(wait_exit(start(5, 0)), 2);
  EXPECT_TRUE(contains(output(5), "no task 5 in this array (0..1)")) << output(5);
}

}  // namespace
