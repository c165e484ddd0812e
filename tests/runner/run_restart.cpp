// Bit-exact restart (issue 4 item 5, ../shared/spec/interfaces.md §4): a run stopped and resumed —
// by --max-wall, by --end-time then extended, by SIGTERM, after SIGKILL at a random step, and from
// a fallback checkpoint when the latest ones are damaged — writes byte-identical snapshot datasets
// and history rows (wall-clock columns aside) to the uninterrupted run with the same thread count.
//
// The flow is the start-up of the gravity-driven channel (cases/poiseuille-channel.json) at a coarse
// dx = 0.05 (95 fluid particles), so every velocity and pressure is non-trivial and changes each step.
// The comparison is exact (memcmp of the doubles): the contract is "the same bytes", not a tolerance.
#include <random>

#include "run_support.hpp"

namespace {

using namespace run_support;

// 320 steps of dt = 0.0003125 (viscous limit 0.125 dx^2 / nu) to t = 0.1, snapshots every 0.01.
// The iterative solver warm-starts from the checkpointed nodal pressures, so these runs check that
// they are restored exactly.
std::vector<std::string> channel_args(const fs::path& out, const std::string& end_time,
                                      std::vector<std::string> extra = {}) {
  std::vector<std::string> a = {"run",
                                case_file("poiseuille-channel").string(),
                                "--out",
                                out.string(),
                                "--threads",
                                "1",
                                "--quiet",
                                "--set",
                                "particles.spacing=0.05",
                                "--set",
                                "output.snapshot_interval=0.01",
                                "--end-time",
                                end_time};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// The longer runs (960 steps to t = 0.3) use the direct solver: at this coarse spacing BiCGSTAB
// breaks down near t = 0.2 (seen at step 651), which is the engine's business, not the runner's.
const std::vector<std::string> long_run = {"--set", "method.solver=umfpack"};

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

class Restart : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("restart-ref");
    const Result r = run(channel_args(reference(), "0.1"));
    ASSERT_EQ(r.code, 0) << r.output;
    const Result r_long = run(channel_args(long_reference(), "0.3", long_run));
    ASSERT_EQ(r_long.code, 0) << r_long.output;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static fs::path reference() { return *dir_ / "ref"; }            // uninterrupted, to t = 0.1
  static fs::path long_reference() { return *dir_ / "ref-long"; }  // uninterrupted, to t = 0.3

  TempDir tmp_{"restart"};

 private:
  static TempDir* dir_;
};
TempDir* Restart::dir_ = nullptr;

TEST_F(Restart, UninterruptedRunEndsExactlyOnEndTime) {
  const auto st = status_of(reference());
  EXPECT_EQ(st.state, "done");
  EXPECT_EQ(st.time, 0.1);  // exact: the last step lands on time.end
  EXPECT_EQ(st.step, 320);  // 0.1 / 0.0003125
  const auto steps = snapshot_steps(reference());
  ASSERT_FALSE(steps.empty());
  EXPECT_EQ(steps.front(), 0);
  EXPECT_EQ(steps.back(), 320);
  EXPECT_EQ(
      mlpgr::store::read_snapshot(reference() / "snapshots" / mlpgr::store::step_file_name(320)).header.time,
      0.1);
}

TEST_F(Restart, MaxWallStopsResumedRepeatedlyGiveTheSameBytes) {
  const fs::path out = tmp_ / "run";
  // Each session stops before half of the uninterrupted run's wall time (exit 75) and the next
  // resumes it; every session takes at least one step, so this ends.
  const std::string budget = std::to_string(std::max(0.02, status_of(reference()).wall_time / 2.0));
  Result r = run(channel_args(out, "0.1", {"--max-wall", budget}));
  int sessions = 1;
  while (r.code == 75 && sessions < 400) {
    EXPECT_EQ(status_of(out).state, "interrupted");
    EXPECT_TRUE(contains(status_of(out).message, "--max-wall")) << status_of(out).message;
    r = run({"resume", out.string(), "--threads", "1", "--quiet", "--max-wall", budget});
    ++sessions;
  }
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_GE(sessions, 2) << "the budget never stopped the run: the test did not test a restart";
  std::cout << "[          ] " << sessions << " sessions of at most " << budget << " s\n";
  expect_same_results(reference(), out);
}

TEST_F(Restart, EndTimeStopThenExtendGivesTheSameBytes) {
  // With --end-time the first part's last step is cut to land on the end, which changes its dt
  // unless the step grid hits the end exactly; a dyadic fixed dt makes every sum exact, so the cut
  // is a no-op and the extended run must equal the straight one: dt = 2^-12, ends 2^-5 and 2^-4.
  const std::vector<std::string> fixed = {"--set", "time.fixed_dt=0.000244140625", "--set",
                                          "output.snapshot_interval=0.0078125"};
  const fs::path straight = tmp_ / "straight";
  ASSERT_EQ(run(channel_args(straight, "0.0625", fixed)).code, 0);
  const fs::path out = tmp_ / "run";
  Result r = run(channel_args(out, "0.03125", fixed));
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(status_of(out).step, 128);
  r = run({"resume", out.string(), "--threads", "1", "--end-time", "0.0625"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "end time changed from 0.03125 to 0.0625")) << r.output;
  EXPECT_EQ(status_of(out).step, 256);
  EXPECT_EQ(status_of(out).t_end, 0.0625);
  expect_same_results(straight, out);
}

TEST_F(Restart, SigtermWritesACheckpointExits75AndResumesExactly) {
  const fs::path out = tmp_ / "run";
  const pid_t pid = spawn(channel_args(out, "0.3", long_run), tmp_ / "out.txt");
  ASSERT_TRUE(wait_until([&] { return history_rows(out) >= 40; }, 20.0));
  ::kill(pid, SIGTERM);
  ASSERT_EQ(wait_exit(pid), 75) << read_file(tmp_ / "out.txt");
  const auto st = status_of(out);
  EXPECT_EQ(st.state, "interrupted");
  EXPECT_TRUE(contains(st.message, "SIGTERM")) << st.message;
  EXPECT_LT(st.step, 960) << "the run ended before the signal: nothing was interrupted";
  // The checkpoint is the stopping step's, and it reads back.
  ASSERT_FALSE(st.last_checkpoint.empty());
  const auto ck = mlpgr::store::read_checkpoint(out / st.last_checkpoint);
  EXPECT_EQ(ck.header.step, st.step);
  EXPECT_FALSE(fs::exists(out / "lock"));
  const Result r = run({"resume", out.string(), "--threads", "1", "--quiet"});
  ASSERT_EQ(r.code, 0) << r.output;
  expect_same_results(long_reference(), out);
}

TEST_F(Restart, SigintAndSigusr1StopLikeSigterm) {
  for (int sig : {SIGINT, SIGUSR1}) {
    const fs::path out = tmp_ / ("run-" + std::to_string(sig));
    const pid_t pid = spawn(channel_args(out, "0.3", long_run), tmp_ / "out.txt");
    ASSERT_TRUE(wait_until([&] { return history_rows(out) >= 10; }, 20.0));
    ::kill(pid, sig);
    EXPECT_EQ(wait_exit(pid), 75) << read_file(tmp_ / "out.txt");
    EXPECT_EQ(status_of(out).state, "interrupted");
    EXPECT_EQ(mlpgr::store::list_checkpoints(out / "checkpoints").back().step, status_of(out).step);
  }
}

TEST_F(Restart, SigkillAtARandomStepThenResumeGivesTheSameFinalState) {
  std::random_device rd;
  const unsigned seed = rd();
  std::mt19937 rng(seed);
  const int kill_after = std::uniform_int_distribution<int>(5, 700)(rng);
  SCOPED_TRACE("seed " + std::to_string(seed) + ": SIGKILL after " + std::to_string(kill_after) +
               " history rows");
  const fs::path out = tmp_ / "run";
  // Checkpoints every 16 steps (plus wall-clock ones), so the resume starts from a recent one.
  const pid_t pid =
      spawn(channel_args(out, "0.3", with(long_run, {"--set", "output.checkpoint_interval_steps=16"})),
            tmp_ / "out.txt");
  ASSERT_TRUE(wait_until([&] { return history_rows(out) >= kill_after; }, 30.0));
  ::kill(pid, SIGKILL);
  ASSERT_EQ(wait_exit(pid), 128 + SIGKILL);
  EXPECT_EQ(status_of(out).state, "running");  // the runner had no chance to say anything
  const Result r = run({"resume", out.string(), "--threads", "1"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "took over the stale lock")) << r.output;
  expect_same_results(long_reference(), out);
}

TEST_F(Restart, DamagedLatestCheckpointsAreSkippedForAnOlderOne) {
  const fs::path out = tmp_ / "run";
  ASSERT_EQ(run(channel_args(
                    out, "0.1",
                    {"--set", "output.checkpoint_interval_steps=50", "--set", "output.keep_checkpoints=3"}))
                .code,
            0);
  const auto cks = mlpgr::store::list_checkpoints(out / "checkpoints");
  ASSERT_EQ(cks.size(), 3u);  // rotation: steps 250, 300 and the final 320
  EXPECT_EQ(cks[0].step, 250);
  EXPECT_EQ(cks[2].step, 320);
  // The newest is cut in half, the next one gets one flipped byte in its middle.
  fs::resize_file(cks[2].path, fs::file_size(cks[2].path) / 2);
  {
    std::fstream f(cks[1].path, std::ios::in | std::ios::out | std::ios::binary);
    const auto middle = static_cast<std::streamoff>(fs::file_size(cks[1].path) / 2);
    f.seekg(middle);
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x5a);
    f.seekp(middle);
    f.write(&c, 1);
  }
  const Result r = run({"resume", out.string(), "--threads", "1"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "damaged checkpoint skipped: " + cks[2].path.string())) << r.output;
  EXPECT_TRUE(contains(r.output, "damaged checkpoint skipped: " + cks[1].path.string())) << r.output;
  EXPECT_TRUE(contains(r.output, "falling back to the previous checkpoint")) << r.output;
  EXPECT_TRUE(contains(r.output, "resuming from checkpoints/000000250.h5")) << r.output;
  EXPECT_TRUE(fs::exists(cks[2].path.string() + ".damaged"));  // kept aside for inspection
  expect_same_results(reference(), out);
}

}  // namespace
