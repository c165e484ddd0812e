// The run directory of ../shared/spec/interfaces.md §4 and the rules of §1.1 and §2 around it: what
// a run writes (files, history columns, snapshot times, checkpoint rotation, status), what it refuses
// (a bad manifest creates nothing; a different case or a busy directory is refused, exit 2, untouched),
// stale locks, a numerical failure (exit 3, status failed, last checkpoint kept), `status`, and the
// start-of-run summary (dimensionless numbers checked against Hysing et al. 2009's published values).
#include <map>
#include <nlohmann/json.hpp>

#include "lock.hpp"
#include "manifest.hpp"
#include "mlpgr/simulation.hpp"
#include "progress.hpp"
#include "run_support.hpp"

namespace {

using namespace run_support;
using nlohmann::json;

// The hydrostatic tank at dx = 0.1 (81 fluid particles), fixed dt 0.005 to t = 0.2: 40 steps.
// Snapshots every 0.03 (not a multiple of dt: the crossing step writes each), checkpoints every 7
// steps, 2 kept.
std::vector<std::string> tank_args(const fs::path& out, std::vector<std::string> extra = {},
                                   const std::string& end_time = "0.2") {
  std::vector<std::string> a = {"run",        case_file("hydrostatic-tank").string(),
                                "--out",      out.string(),
                                "--threads",  "1",
                                "--set",      "particles.spacing=0.1",
                                "--set",      "output.snapshot_interval=0.03",
                                "--set",      "output.checkpoint_interval_steps=7",
                                "--set",      "output.keep_checkpoints=2",
                                "--end-time", end_time};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

/// Every file under `dir` with its size, contents and modification time, to prove nothing changed.
std::map<std::string, std::string> tree(const fs::path& dir) {
  std::map<std::string, std::string> t;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string rel = fs::relative(e.path(), dir).string();
    if (e.is_directory()) {
      t[rel] = "dir";
      continue;
    }
    t[rel] = std::to_string(fs::file_size(e.path())) + ":" +
             std::to_string(fs::last_write_time(e.path()).time_since_epoch().count()) + ":" +
             read_file(e.path());
  }
  return t;
}

json lock_json(long pid, unsigned long long ticks) {
  return {{"pid", pid},
          {"host", mlpgr::runner::host_name()},
          {"started", "2026-01-01T00:00:00+0000"},
          {"start_ticks", ticks},
          {"program", "mlpgr-runner run"}};
}

TEST(RunDirectory, BadManifestCreatesNothing) {
  TempDir tmp("rundir");
  const fs::path out = tmp / "run";
  const Result r = run(tank_args(out, {"--set", "fluids.water.density=-1"}));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "/fluids/water/density")) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(RunDirectory, HoldsTheFilesSnapshotsCheckpointsAndStatusOfTheContract) {
  TempDir tmp("rundir");
  const fs::path out = tmp / "run";
  const Result r = run(tank_args(out));
  ASSERT_EQ(r.code, 0) << r.output;
  for (const char* f : {"case.json", "status.json", "history.csv", "log.txt", "snapshots", "checkpoints"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  EXPECT_FALSE(fs::exists(out / "lock"));

  // case.json is the resolved case: what `validate` prints for the same manifest and overrides.
  const Result v =
      run({"validate", case_file("hydrostatic-tank").string(), "--set", "particles.spacing=0.1", "--set",
           "output.snapshot_interval=0.03", "--set", "output.checkpoint_interval_steps=7", "--set",
           "output.keep_checkpoints=2", "--set", "time.end=0.2"});
  ASSERT_EQ(v.code, 0);
  EXPECT_TRUE(contains(v.output, read_file(out / "case.json")));

  // history.csv: the columns of interfaces.md §4 then the per-part timings, one row per step.
  std::istringstream history(read_file(out / "history.csv"));
  std::string header;
  std::getline(history, header);
  EXPECT_EQ(header,
            "step,time,dt,max_speed,kinetic_energy,area_water,solver_iterations,solver_residual,wall_s,"
            "t_neighbours,t_viscous,t_assembly,t_solve,t_correction,t_interface,t_io,t_other,t_step,t_mls");
  std::vector<double> times;
  std::vector<double> io;
  std::string row;
  for (int step = 0; std::getline(history, row); ++step) {
    EXPECT_EQ(row.substr(0, row.find(',')), std::to_string(step));
    std::vector<double> cells;
    std::stringstream ls(row);
    std::string cell;
    while (std::getline(ls, cell, ',')) cells.push_back(std::stod(cell));
    ASSERT_EQ(cells.size(), 19u) << row;
    times.push_back(cells[1]);
    // The parts t_neighbours ... t_io, t_other and t_mls add up to t_step (docs/formats.md); every
    // part is a measured duration, so none is negative (t_other by more than clock rounding).
    double parts = 0.0;
    for (std::size_t c : {9u, 10u, 11u, 12u, 13u, 14u, 15u, 16u, 18u}) {
      EXPECT_GE(cells[c], c == 16 ? -1e-9 : 0.0) << "column " << c << " of " << row;
      parts += cells[c];
    }
    EXPECT_NEAR(parts, cells[17], 1e-9) << row;
    if (step > 0) {
      EXPECT_GT(cells[18], 0.0) << "t_mls of " << row;  // every step builds MLPG_R rows
    }
    io.push_back(cells[15]);
  }
  ASSERT_EQ(times.size(), 41u);
  // t_io is the snapshot and checkpoint writing of that step: step 0 writes the initial snapshot,
  // step 7 a checkpoint, step 40 both; step 1 writes nothing.
  EXPECT_GT(io[0], 0.0);
  EXPECT_GT(io[7], 0.0);
  EXPECT_GT(io[40], 0.0);
  EXPECT_LT(io[1], io[40]);
  EXPECT_EQ(times.back(), 0.2);  // exactly: the last step lands on time.end

  // Snapshots: t = 0, then the first step at or past each multiple of 0.03 (with its own time),
  // then the end.
  std::vector<std::int64_t> expected = {0};
  for (int k = 1; k * 0.03 < 0.2; ++k) {
    std::size_t s = 0;
    while (times[s] < k * 0.03 - 1e-12) ++s;
    if (expected.back() != static_cast<std::int64_t>(s)) expected.push_back(static_cast<std::int64_t>(s));
  }
  if (expected.back() != 40) expected.push_back(40);
  EXPECT_EQ(snapshot_steps(out), expected);
  for (std::int64_t s : expected) {
    const auto snap = mlpgr::store::read_snapshot(out / "snapshots" / mlpgr::store::step_file_name(s));
    EXPECT_EQ(snap.header.time, times[static_cast<std::size_t>(s)]);
    EXPECT_EQ(snap.header.step, s);
  }

  // Checkpoints every 7 steps, 2 kept: 35 and the final one.
  std::vector<std::int64_t> cks;
  for (const auto& f : mlpgr::store::list_checkpoints(out / "checkpoints")) cks.push_back(f.step);
  EXPECT_EQ(cks, (std::vector<std::int64_t>{35, 40}));

  const auto st = status_of(out);
  EXPECT_EQ(st.state, "done");
  EXPECT_EQ(st.case_name, "hydrostatic-tank");
  EXPECT_EQ(st.time, 0.2);
  EXPECT_EQ(st.t_end, 0.2);
  EXPECT_EQ(st.step, 40);
  EXPECT_EQ(st.last_checkpoint, "checkpoints/000000040.h5");
  EXPECT_GT(st.wall_time, 0.0);
  EXPECT_EQ(st.case_hash, mlpgr::store::read_snapshot(out / "snapshots" / "000000040.h5").header.case_hash);

  // What was printed is in log.txt: the particle count and the Reynolds number rho sqrt(g H) H / mu
  // = 1 * 1 * 1 / 0.01 = 100.
  const std::string log = read_file(out / "log.txt");
  EXPECT_TRUE(contains(log, "particles: 289 (81 water, 40 wall, 168 dummy)")) << log;
  EXPECT_TRUE(contains(log, "Re(water) = 100")) << log;
  EXPECT_TRUE(contains(r.output, "Re(water) = 100")) << r.output;
  EXPECT_TRUE(contains(log, "done: t = 0.2, step 40")) << log;

  // The profile of the session, on the terminal and in log.txt, before the final line.
  for (const char* l : {"profile of this session: 40 steps", "  neighbours ", "  interface ", "  viscous ",
                        "  assembly ", "  solve ", "  correction ", "  io ", "  other ", "  steps ",
                        "  outside ", "  session "}) {
    EXPECT_TRUE(contains(log, l)) << l << "\n" << log;
    EXPECT_TRUE(contains(r.output, l)) << l << "\n" << r.output;
  }
  EXPECT_LT(log.find("profile of this session"), log.find("done: t = 0.2, step 40"));
}

TEST(RunDirectory, AHistoryWithoutTheNewerTimingColumnsIsKeptOnResume) {
  // A run directory written by a runner that had only the first six wall-clock columns: its rows
  // stay, with empty cells in the columns added since, and the new rows have every column.
  TempDir tmp("rundir");
  const fs::path out = tmp / "run";
  ASSERT_EQ(run(tank_args(out, {"--quiet"})).code, 0);
  std::istringstream in(read_file(out / "history.csv"));
  std::string line, old_text;
  while (std::getline(in, line)) {
    for (int k = 0; k < 5; ++k) line.erase(line.rfind(','));
    old_text += line + "\n";
  }
  write_file(out / "history.csv", old_text);
  const Result r = run({"resume", out.string(), "--end-time", "0.25", "--threads", "1"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_FALSE(contains(r.output, "unexpected header")) << r.output;
  EXPECT_FALSE(contains(r.output, "missing")) << r.output;
  std::istringstream now(read_file(out / "history.csv"));
  std::vector<std::string> rows;
  while (std::getline(now, line)) rows.push_back(line);
  ASSERT_EQ(rows.size(), 52u);  // header, steps 0 to 50
  EXPECT_TRUE(rows[0].ends_with(",t_correction,t_interface,t_io,t_other,t_step,t_mls"));
  EXPECT_TRUE(rows[41].ends_with(",,,,,")) << rows[41];  // step 40, from the older runner
  EXPECT_EQ(std::count(rows[42].begin(), rows[42].end(), ','), 18);
  EXPECT_FALSE(rows[42].ends_with(",")) << rows[42];
}

TEST(RunDirectory, QuietPrintsNothing) {
  TempDir tmp("rundir");
  const Result r = run(tank_args(tmp / "run", {"--quiet"}));
  ASSERT_EQ(r.code, 0);
  EXPECT_EQ(r.output, "");
  EXPECT_TRUE(contains(read_file(tmp / "run" / "log.txt"), "done: t = 0.2"));
}

TEST(RunDirectory, DifferentCaseIsRefusedAndNothingIsTouched) {
  TempDir tmp("rundir");
  const fs::path out = tmp / "run";
  ASSERT_EQ(run(tank_args(out, {"--quiet"})).code, 0);
  const auto before = tree(out);
  Result r = run(tank_args(out, {"--set", "particles.spacing=0.2"}));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "holds a run of a different case")) << r.output;
  EXPECT_TRUE(contains(r.output, "Nothing was touched")) << r.output;
  EXPECT_EQ(tree(out), before);
  // Only the end time differs: refused too, with the command that does it.
  r = run(tank_args(out, {}, "0.3"));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "resume " + out.string() + " --end-time")) << r.output;
  EXPECT_EQ(tree(out), before);
}

TEST(RunDirectory, ARunBegunBeforeAKeyExistedGoesOnAsItBegan) {
  // A case.json without method.position_update was written before that key existed, by a runner
  // that moved particles by x + dt u: resume and run of the same manifest go on with
  // "first-order", and say so; asking for the second-order update is another case.
  TempDir tmp("rundir");
  const fs::path out = tmp / "run", straight = tmp / "straight";
  const std::vector<std::string> first = {"--set", "method.position_update=first-order"};
  std::vector<std::string> quiet_first = first;
  quiet_first.push_back("--quiet");
  ASSERT_EQ(run(tank_args(out, quiet_first)).code, 0);
  json stored = json::parse(read_file(out / "case.json"));
  ASSERT_EQ(stored["method"]["position_update"], "first-order");
  stored["method"].erase("position_update");
  write_file(out / "case.json", stored.dump(2) + "\n");
  const std::string note = "case.json was written by a version without method.position_update (taken as \"first-order\")";

  Result r = run(tank_args(out));
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, note)) << r.output;
  EXPECT_TRUE(contains(r.output, "already done")) << r.output;

  const auto before = tree(out);
  r = run(tank_args(out, {"--set", "method.position_update=second-order"}));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "holds a run of a different case")) << r.output;
  EXPECT_TRUE(contains(r.output, "without method.position_update")) << r.output;
  EXPECT_EQ(tree(out), before);

  r = run({"resume", out.string(), "--end-time", "0.25", "--threads", "1"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, note)) << r.output;
  // The same run with the key spelled out, stopped at 0.2 and extended alike.
  ASSERT_EQ(run(tank_args(straight, quiet_first)).code, 0);
  ASSERT_EQ(run({"resume", straight.string(), "--end-time", "0.25", "--threads", "1"}).code, 0);
  EXPECT_EQ(history_without_wall_clock(out), history_without_wall_clock(straight));
}

TEST(RunDirectory, SameCaseResumesAndADoneRunHasNothingToDo) {
  TempDir tmp("rundir");
  const fs::path out = tmp / "run";
  ASSERT_EQ(run(tank_args(out, {"--quiet"})).code, 0);
  const std::string history = read_file(out / "history.csv");
  const Result r = run(tank_args(out));
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "resuming from checkpoints/000000040.h5")) << r.output;
  EXPECT_TRUE(contains(r.output, "already done")) << r.output;
  EXPECT_EQ(read_file(out / "history.csv"), history);
}

TEST(RunDirectory, ADirectoryThatIsNotARunIsRefused) {
  TempDir tmp("rundir");
  const fs::path out = tmp / "mine";
  fs::create_directories(out);
  write_file(out / "notes.txt", "my notes");
  const auto before = tree(out);
  const Result r = run(tank_args(out));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "not a run directory")) << r.output;
  EXPECT_EQ(tree(out), before);
  EXPECT_EQ(run({"resume", out.string()}).code, 2);
  EXPECT_EQ(tree(out), before);
}

TEST(Lock, ASecondRunnerIsRefusedNamingTheFirst) {
  TempDir tmp("lock");
  const fs::path out = tmp / "run";
  // A long run: the channel start-up at dx = 0.05 to t = 1 (3200 steps; direct solver, see run_restart.cpp).
  const std::vector<std::string> channel = {case_file("poiseuille-channel").string(),
                                            "--out",
                                            out.string(),
                                            "--set",
                                            "particles.spacing=0.05",
                                            "--set",
                                            "method.solver=umfpack",
                                            "--end-time",
                                            "1"};
  std::vector<std::string> first_args = {"run", "--threads", "1", "--quiet"};
  first_args.insert(first_args.end(), channel.begin(), channel.end());
  const pid_t first = spawn(first_args, tmp / "first.txt");
  ASSERT_TRUE(wait_until([&] { return history_rows(out) >= 3; }, 20.0));
  Result r = run({"resume", out.string(), "--threads", "1"});
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "in use by pid " + std::to_string(first))) << r.output;
  std::vector<std::string> second_args = {"run"};
  second_args.insert(second_args.end(), channel.begin(), channel.end());
  r = run(second_args);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "in use by pid " + std::to_string(first))) << r.output;
  ::kill(first, SIGTERM);
  EXPECT_EQ(wait_exit(first), 75);
  EXPECT_EQ(status_of(out).state, "interrupted");
}

TEST(Lock, ALockNamingALiveProcessIsRespected) {
  TempDir tmp("lock");
  const fs::path out = tmp / "run";
  ASSERT_EQ(run(tank_args(out, {"--quiet"})).code, 0);
  // This test process holds it (same host, same process start time).
  write_file(out / "lock", lock_json(::getpid(), *mlpgr::runner::process_start_ticks(::getpid())).dump());
  const auto before = tree(out);
  const Result r = run({"resume", out.string(), "--end-time", "0.25"});
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_TRUE(contains(r.output, "in use by pid " + std::to_string(::getpid()))) << r.output;
  EXPECT_EQ(tree(out), before);
}

TEST(Lock, AStaleLockIsTakenOverWithAMessage) {
  TempDir tmp("lock");
  const fs::path out = tmp / "run";
  ASSERT_EQ(run(tank_args(out, {"--quiet"})).code, 0);
  // A process that has exited: its pid is free.
  const pid_t dead = ::fork();
  if (dead == 0) ::_exit(0);
  wait_exit(dead);
  write_file(out / "lock", lock_json(dead, 12345).dump());
  Result r = run({"resume", out.string(), "--end-time", "0.25"});
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "took over the stale lock")) << r.output;
  EXPECT_TRUE(contains(r.output, "pid " + std::to_string(dead))) << r.output;
  EXPECT_FALSE(fs::exists(out / "lock"));
  EXPECT_EQ(status_of(out).step, 50);
  // A pid that is alive but belongs to another process start (a reused pid) is stale as well.
  write_file(out / "lock", lock_json(::getpid(), 1).dump());
  r = run({"resume", out.string(), "--end-time", "0.3"});
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(contains(r.output, "reuses the pid")) << r.output;
}

TEST(Failure, ANumericalFailureExits3AndKeepsTheLastCheckpoint) {
  TempDir tmp("failure");
  const fs::path out = tmp / "run";
  // One BiCGSTAB iteration to a 1e-15 residual: the first step's system is solved in one iteration
  // (it is trivial from rest), the second is not, so the solver fails at step 2.
  const Result r =
      run({"run", case_file("poiseuille-channel").string(), "--out", out.string(), "--threads", "1", "--set",
           "particles.spacing=0.05", "--set", "method.solver_max_iterations=1", "--set", "method.solver_fallback=false", "--set",
           "method.solver_tolerance=1e-15", "--set", "output.checkpoint_interval_steps=1"});
  EXPECT_EQ(r.code, 3) << r.output;
  EXPECT_TRUE(contains(r.output, "numerical failure")) << r.output;
  const auto st = status_of(out);
  EXPECT_EQ(st.state, "failed");
  EXPECT_TRUE(contains(st.message, "step 2")) << st.message;
  EXPECT_EQ(st.last_checkpoint, "checkpoints/000000001.h5");
  EXPECT_EQ(mlpgr::store::read_checkpoint(out / st.last_checkpoint).header.step, 1);
  EXPECT_TRUE(
      contains(read_file(out / "log.txt"), "the last good checkpoint stays: checkpoints/000000001.h5"));
  EXPECT_FALSE(fs::exists(out / "lock"));
}

TEST(TimeStepNote, TheExplicitViscousLimitIsNamedOnceAndNotWithTheImplicitTerm) {
  // The channel at dx = 0.05 with nu = 1: the viscous limit 0.125 dx^2 / nu = 3.125e-4 is far below
  // gravity's, so it sets every step; the log says so once, with the way out.
  TempDir tmp("dt-note");
  const std::string note = "the explicit viscous term's limit sets the time step (dt 0.000313; gravity";
  const auto args = [&](const fs::path& out, const std::string& term) {
    std::vector<std::string> a = {"run", case_file("poiseuille-channel").string(), "--out", out.string()};
    for (const char* word :
         {"--threads", "1", "--quiet", "--end-time", "0.003", "--set", "particles.spacing=0.05"}) {
      a.emplace_back(word);
    }
    a.insert(a.end(), {"--set", "method.viscous_term=" + term});
    return a;
  };
  ASSERT_EQ(run(args(tmp / "explicit", "explicit")).code, 0);
  const std::string log = read_file(tmp / "explicit" / "log.txt");
  EXPECT_TRUE(contains(log, note)) << log;
  EXPECT_EQ(log.find(note), log.rfind(note)) << log;  // once, though it sets all 10 steps
  EXPECT_TRUE(contains(log, "method.viscous_term = \"implicit\" has no such limit")) << log;
  std::istringstream history(read_file(tmp / "explicit" / "history.csv"));
  std::string line;
  while (std::getline(history, line) && line.rfind("1,", 0) != 0) {
  }
  ASSERT_EQ(line.rfind("1,", 0), 0u) << "no row for step 1";  // step,time,dt,...
  const double dt = std::stod(line.substr(line.find(',', line.find(',') + 1) + 1));
  EXPECT_NEAR(dt, 0.125 * 0.05 * 0.05, 1e-15);
  ASSERT_EQ(run(args(tmp / "implicit", "implicit")).code, 0);
  EXPECT_FALSE(contains(read_file(tmp / "implicit" / "log.txt"), "viscous term's limit"));
}

TEST(Status, OneLinePerRunDirectory) {
  TempDir tmp("status");
  ASSERT_EQ(run(tank_args(tmp / "a", {"--quiet"})).code, 0);
  ASSERT_EQ(run(tank_args(tmp / "b", {"--quiet", "--max-wall", "0.000001"})).code, 75);
  Result r = run({"status", (tmp / "a").string(), (tmp / "b").string()});
  EXPECT_EQ(r.code, 0) << r.output;
  std::istringstream lines(r.output);
  std::string a, b;
  std::getline(lines, a);
  std::getline(lines, b);
  EXPECT_TRUE(
      contains(a, "hydrostatic-tank  done  t = 0.2 / 0.2  step 40  checkpoint checkpoints/000000040.h5"))
      << a;
  // --max-wall below one step: the one step a session always takes, then a checkpoint.
  EXPECT_TRUE(contains(
      b, "hydrostatic-tank  interrupted  t = 0.005 / 0.2  step 1  checkpoint checkpoints/000000001.h5"))
      << b;
  r = run({"status", (tmp / "a").string(), (tmp / "nothing").string()});
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(contains(r.output, "not a run directory")) << r.output;
}

TEST(Summary, DimensionlessNumbersOfTheHysingBubbleAreThePublishedOnes) {
  // Hysing et al. 2009, test case 1: Re = rho_1 sqrt(g d) d / mu_1 = 35, Eo = rho_1 g d^2 / sigma = 10,
  // density and viscosity ratios 10 (their Table I).
  const auto c = mlpgr::runner::load_case(case_file("bubble-hysing-tc1"));
  const auto lines = mlpgr::runner::case_summary(c.spec, mlpgr::Simulation::initial_state(c.spec).particles);
  std::string all;
  for (const auto& l : lines) all += l + "\n";
  EXPECT_TRUE(contains(all, "L = 0.5 (diameter of the circle")) << all;
  EXPECT_TRUE(contains(all, "Re(liquid) = 35")) << all;
  EXPECT_TRUE(contains(all, "Eotvos rho_liquid g L^2 / sigma = 10,")) << all;
  EXPECT_TRUE(contains(all, "Bond |rho_liquid - rho_gas| g L^2 / sigma = 9")) << all;
  EXPECT_TRUE(contains(all, "density 10, viscosity 10")) << all;
}

// method.remesh_travel on the bubble manifest (dx = 1/40) to t = 0.4: in each step that ends
// without a remeshing the travel grows by that step's largest fluid-particle move, measured here
// from the positions by particle id (the remeshing makes new ids), and stays below the threshold;
// each remeshing comes at the first step that brings the travel to the threshold (the travel
// before it, plus at most the largest move seen in a step, reaches it) and sets it back to 0.
TEST(RemeshTravel, RemeshesWhenTheLargestMovesAddUpToTheThreshold) {
  auto c = mlpgr::runner::load_case(case_file("bubble-hysing-tc1"));
  mlpgr::CaseSpec spec = c.spec;
  spec.method.remesh_travel = 0.3;
  const double limit = 0.3 * spec.spacing;
  mlpgr::Simulation sim(spec, mlpgr::Simulation::initial_state(spec));
  std::map<std::int64_t, mlpgr::Vec2> before;
  const auto fluid_positions = [&] {
    std::map<std::int64_t, mlpgr::Vec2> out;
    const mlpgr::ParticleSet& p = sim.state().particles;
    for (std::size_t i = 0; i < p.size(); ++i)
      if (p.kind[i] == mlpgr::Kind::fluid) out[p.id[i]] = p.position[i];
    return out;
  };
  before = fluid_positions();
  int remeshings = 0, steps = 0;
  double largest_seen = 0.0;
  while (sim.state().time < 0.4) {
    const double travel_before = sim.state().remesh_travel;
    const mlpgr::StepReport rep = sim.step();
    ++steps;
    const auto now = fluid_positions();
    if (rep.remeshed == 0) {
      double largest = 0.0;
      for (const auto& [id, x] : now) {
        ASSERT_TRUE(before.count(id))
            << "step " << steps << ": particle " << id << " is new without a remeshing";
        largest = std::max(largest, spec.domain.delta(before.at(id), x).norm());
      }
      largest_seen = std::max(largest_seen, largest);
      EXPECT_NEAR(sim.state().remesh_travel, travel_before + largest, 1e-12 * limit) << "step " << steps;
      EXPECT_LT(sim.state().remesh_travel, limit) << "step " << steps;
    } else {
      EXPECT_EQ(rep.remeshed, 1) << rep.remesh_skipped;
      EXPECT_LT(travel_before, limit) << "step " << steps;
      EXPECT_GE(travel_before + 1.5 * largest_seen, limit) << "step " << steps << ": remeshed early";
      EXPECT_EQ(sim.state().remesh_travel, 0.0);
      ++remeshings;
    }
    before = now;
  }
  std::printf("remesh_travel 0.3 dx at dx = 1/40: %d remeshings in %d steps to t = %.3f\n", remeshings, steps,
              sim.state().time);
  std::printf("largest move of a step %.3f dx\n", largest_seen / spec.spacing);
  EXPECT_GE(remeshings, 3);
  EXPECT_LT(remeshings, steps / 2);
}

TEST(Progress, WithoutATerminalALineGoesToTheLogEveryInterval) {
  TempDir tmp("progress");
  mlpgr::runner::Log log(true);
  log.open(tmp / "log.txt");
  mlpgr::runner::Progress progress(log, false, 1.0, /*log_interval=*/0.0);
  progress.update(0.25, 10, 0.025, "capillary");
  progress.update(0.5, 20, 0.025, "capillary");
  const std::string text = read_file(tmp / "log.txt");
  EXPECT_TRUE(contains(text, "t = 0.5 / 1 (50.0 %)  step 20  dt 0.025 (capillary)  ")) << text;
  EXPECT_TRUE(contains(text, "steps/s  ETA ")) << text;
  EXPECT_GT(progress.steps_per_second(), 0.0);
  // 0.25 of simulated time took the measured wall time w; the 0.5 left take 2 w.
  EXPECT_GE(progress.eta_seconds(0.5), 0.0);
}

}  // namespace
