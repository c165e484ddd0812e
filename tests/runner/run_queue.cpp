// The run queue (issue 4 item 8, ../shared/spec/interfaces.md §1.1): `queue add` expands a sweep into
// one job per combination, named after its values, each with its resolved manifest; `queue run`
// runs jobs side by side as child processes, a failing job is marked failed with its message while
// the queue goes on, and a queue runner killed with SIGKILL loses nothing: the next `queue run`
// resumes its jobs, with results identical to a straight run.
#include <nlohmann/json.hpp>

#include "lock.hpp"
#include "run_support.hpp"

namespace {

using namespace run_support;
using nlohmann::json;

/// The channel case at dx = 0.05 (95 fluid particles), written to `file` with a name, an end time
/// and optional further edits.
json channel(const std::string& name, double end) {
  json m = json::parse(read_file(case_file("poiseuille-channel")));
  m["name"] = name;
  m["particles"]["spacing"] = 0.05;
  m["time"]["end"] = end;
  m["output"]["snapshot_interval"] = 0.01;
  return m;
}

void write_manifest(const fs::path& file, const json& m) { write_file(file, m.dump(2)); }

std::vector<std::string> job_names(const fs::path& queue) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(queue / "jobs")) {
    if (!e.path().filename().string().starts_with(".")) names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

json job_state(const fs::path& queue, const std::string& name) {
  return json::parse(read_file(queue / "jobs" / name / "state.json"));
}

TEST(QueueAdd, ASweepBecomesOneJobPerCombinationNamedAfterItsValues) {
  TempDir tmp("queue");
  const fs::path q = tmp / "q";
  json m = channel("chan", 0.01);
  m["sweep"] = {{"fluids.fluid.kinematic_viscosity", {1.0, 0.5}}, {"time.end", {0.01, 0.02}}};
  write_manifest(tmp / "sweep.json", m);
  Result r = run({"queue", "add", (tmp / "sweep.json").string(), "--queue", q.string()});
  ASSERT_EQ(r.code, 0) << r.output;
  const auto names = job_names(q);
  ASSERT_EQ(names.size(), 4u) << r.output;
  // Each job's resolved manifest has its combination set and no sweep; together they are the product.
  std::set<std::pair<double, double>> combos;
  for (const auto& n : names) {
    const json c = json::parse(read_file(q / "jobs" / n / "case.json"));
    EXPECT_FALSE(c.contains("sweep")) << n;
    const double nu = c["fluids"]["fluid"]["kinematic_viscosity"].get<double>();
    const double end = c["time"]["end"].get<double>();
    combos.insert({nu, end});
    EXPECT_EQ(c["name"].get<std::string>(), n);
    std::ostringstream nu_text, end_text;
    nu_text << "kinematic-viscosity-" << nu;
    end_text << "end-" << end;
    EXPECT_TRUE(contains(n, nu_text.str())) << n;
    EXPECT_TRUE(contains(n, end_text.str())) << n;
    EXPECT_EQ(job_state(q, n)["state"], "pending");
  }
  EXPECT_EQ(combos,
            (std::set<std::pair<double, double>>{{1.0, 0.01}, {1.0, 0.02}, {0.5, 0.01}, {0.5, 0.02}}));
  r = run({"queue", "list", "--queue", q.string()});
  EXPECT_EQ(r.code, 0);
  for (const auto& n : names) EXPECT_TRUE(contains(r.output, n + "  pending")) << r.output;

  // Adding the same sweep again adds nothing; a bad manifest among good ones adds nothing either.
  r = run({"queue", "add", (tmp / "sweep.json").string(), "--queue", q.string()});
  EXPECT_EQ(r.code, 0);
  EXPECT_TRUE(contains(r.output, "already queued")) << r.output;
  json bad = channel("bad", 0.01);
  bad["fluids"]["fluid"]["density"] = 0;
  write_manifest(tmp / "bad.json", bad);
  write_manifest(tmp / "good.json", channel("good", 0.01));
  r = run({"queue", "add", (tmp / "good.json").string(), (tmp / "bad.json").string(), "--queue", q.string()});
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "/fluids/fluid/density")) << r.output;
  EXPECT_EQ(job_names(q).size(), 4u);
}

TEST(QueueRun, AFailingJobIsMarkedFailedAndTheQueueGoesOn) {
  TempDir tmp("queue");
  const fs::path q = tmp / "q";
  write_manifest(tmp / "a.json", channel("a-good", 0.01));
  json diverges = channel("b-fails", 0.01);
  diverges["method"]["solver_max_iterations"] = 1;  // one BiCGSTAB iteration: step 2 fails
  diverges["method"]["solver_fallback"] = false;    // and UMFPACK does not rescue it
  diverges["method"]["solver_tolerance"] = 1e-15;
  write_manifest(tmp / "b.json", diverges);
  write_manifest(tmp / "c.json", channel("c-good", 0.02));
  write_manifest(tmp / "d.json", channel("d-broken", 0.01));
  const Result add = run({"queue", "add", (tmp / "a.json").string(), (tmp / "b.json").string(),
                          (tmp / "c.json").string(), (tmp / "d.json").string(), "--queue", q.string()});
  ASSERT_EQ(add.code, 0) << add.output;
  // A job whose stored manifest got damaged after it was queued.
  write_file(q / "jobs" / "d-broken" / "case.json", "{ this is not json");

  const Result r = run({"queue", "run", "--queue", q.string(), "--jobs", "2", "--threads", "1"});
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(job_state(q, "a-good")["state"], "done");
  EXPECT_EQ(job_state(q, "c-good")["state"], "done");
  EXPECT_EQ(status_of(q / "jobs" / "c-good" / "run").time, 0.02);
  const json b = job_state(q, "b-fails");
  EXPECT_EQ(b["state"], "failed");
  EXPECT_EQ(b["exit_code"], 3);
  EXPECT_TRUE(contains(b["message"].get<std::string>(), "numerical failure")) << b.dump();
  const json d = job_state(q, "d-broken");
  EXPECT_EQ(d["state"], "failed");
  EXPECT_EQ(d["exit_code"], 2);
  EXPECT_TRUE(contains(d["message"].get<std::string>(), "case.json")) << d.dump();
  const Result list = run({"queue", "list", "--queue", q.string()});
  EXPECT_TRUE(contains(list.output, "b-fails  failed")) << list.output;
  EXPECT_TRUE(contains(list.output, "a-good  done")) << list.output;
  // Failed jobs are not retried by the next queue run; nothing is left to do.
  const Result again = run({"queue", "run", "--queue", q.string(), "--threads", "1"});
  EXPECT_EQ(again.code, 0);
  EXPECT_TRUE(contains(again.output, "0 done, 0 failed, 0 interrupted; 0 left to run")) << again.output;
}

TEST(QueueRun, AKilledQueueRunnerLosesNothing) {
  TempDir tmp("queue");
  const fs::path q = tmp / "q";
  // Two jobs of 960 steps each, run side by side (direct solver: at this coarse spacing BiCGSTAB
  // breaks down near t = 0.2, see run_restart.cpp).
  json x = channel("x", 0.3), y = channel("y", 0.3);
  x["method"]["solver"] = y["method"]["solver"] = "umfpack";
  write_manifest(tmp / "x.json", x);
  write_manifest(tmp / "y.json", y);
  ASSERT_EQ(
      run({"queue", "add", (tmp / "x.json").string(), (tmp / "y.json").string(), "--queue", q.string()}).code,
      0);
  const pid_t runner =
      spawn({"queue", "run", "--queue", q.string(), "--jobs", "2", "--threads", "1", "--quiet"},
            tmp / "queue-1.txt");
  const fs::path x_run = q / "jobs" / "x" / "run", y_run = q / "jobs" / "y" / "run";
  ASSERT_TRUE(wait_until([&] { return history_rows(x_run) >= 40 && history_rows(y_run) >= 40; }, 30.0));
  const long x_pid = job_state(q, "x")["pid"].get<long>();
  ::kill(runner, SIGKILL);
  ASSERT_EQ(wait_exit(runner), 128 + SIGKILL);
  // Its jobs are told (SIGTERM on the parent's death): they checkpoint and stop.
  ASSERT_TRUE(wait_until([&] { return !mlpgr::runner::process_start_ticks(x_pid); }, 20.0));
  EXPECT_EQ(status_of(x_run).state, "interrupted");
  EXPECT_TRUE(contains(status_of(x_run).message, "SIGTERM")) << status_of(x_run).message;
  EXPECT_LT(status_of(x_run).step, 960);
  const Result list = run({"queue", "list", "--queue", q.string()});
  EXPECT_TRUE(contains(list.output, "x  interrupted")) << list.output;

  const Result r = run({"queue", "run", "--queue", q.string(), "--jobs", "2", "--threads", "1"});
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "resuming")) << r.output;
  EXPECT_EQ(job_state(q, "x")["state"], "done");
  EXPECT_EQ(job_state(q, "y")["state"], "done");
  EXPECT_EQ(status_of(y_run).step, 960);
  // The resumed job equals a straight run of its manifest.
  const fs::path straight = tmp / "straight";
  ASSERT_EQ(run({"run", (q / "jobs" / "x" / "case.json").string(), "--out", straight.string(), "--threads",
                 "1", "--quiet"})
                .code,
            0);
  expect_same_results(straight, x_run);
}

}  // namespace
