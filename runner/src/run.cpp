// run, resume and status (see run.hpp for the contract).
#include "run.hpp"

#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <system_error>

#include "lock.hpp"
#include "manifest.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/simulation.hpp"
#include "mlpgr/time_step.hpp"
#include "mlpgr/version.hpp"
#include "profile.hpp"
#include "progress.hpp"
#include "run_dir.hpp"
#include "signals.hpp"
#include "slurm.hpp"
#include "store.hpp"

namespace mlpgr::runner {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

// The --max-wall budget counts from the start of the program.
const Clock::time_point g_process_start = Clock::now();

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

/// The runner's own counters, kept in each checkpoint (root attribute runner_state) so that a
/// resumed run takes the same decisions as an uninterrupted one.
struct RunnerState {
  /// Index k of the next snapshot time k * snapshot_interval; 0 while the t = 0 snapshot is still
  /// to be written.
  std::int64_t next_snapshot = 0;
  std::int64_t last_snapshot_step = -1;
  double t_end = 0.0;
  double wall_s = 0.0;  ///< wall seconds spent on the run up to the checkpoint, all sessions
  int threads = 0;

  [[nodiscard]] std::string to_text() const {
    json j;
    j["version"] = 1;
    j["next_snapshot"] = next_snapshot;
    j["last_snapshot_step"] = last_snapshot_step;
    j["t_end"] = t_end;
    j["wall_s"] = wall_s;
    j["threads"] = threads;
    return j.dump();
  }

  static RunnerState parse(const std::string& text, const fs::path& file) {
    try {
      const json j = json::parse(text);
      RunnerState s;
      s.next_snapshot = j.at("next_snapshot").get<std::int64_t>();
      s.last_snapshot_step = j.at("last_snapshot_step").get<std::int64_t>();
      s.t_end = j.at("t_end").get<double>();
      s.wall_s = j.at("wall_s").get<double>();
      s.threads = j.value("threads", 0);
      return s;
    } catch (const json::exception& e) {
      throw InputError(file.string() + ": runner_state is not what mlpgr-runner writes (" + e.what() + ")");
    }
  }
};

/// Slack for comparing simulated times: sums of time steps carry rounding, so a time within
/// 1e-9 of a step of a target counts as reaching it (and no sliver step is taken to close the gap).
double time_slack(double dt) { return 1e-9 * dt; }

double fluid_max_speed(const State& s) {
  double m = 0.0;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    if (s.particles.kind[i] == Kind::fluid) m = std::max(m, s.particles.velocity[i].norm());
  }
  return m;
}

/// The max_dt handed to Simulation::step: the time left, so the last step lands on t_end. When a
/// full adaptive step would leave a sliver of less than 1 % of a step before t_end, the time left
/// is split into two halves instead (a sliver step would give a meaningless pressure); a sliver
/// within the time slack (rounding of the summed steps) is not stepped at all. With a fixed dt the
/// user's step is kept. Depends on the state only, so a resumed run plans the same steps.
double plan_max_dt(const CaseSpec& spec, const State& s, double t_end) {
  const double remaining = t_end - s.time;
  if (spec.time.fixed_dt > 0.0) return remaining;
  const double nominal = time_step(spec, fluid_max_speed(s), std::numeric_limits<double>::infinity()).chosen;
  if (remaining > nominal + time_slack(nominal) && remaining < 1.01 * nominal) return 0.5 * remaining;
  return remaining;
}

std::string rel(const fs::path& p, const fs::path& root) { return fs::relative(p, root).generic_string(); }

std::string legacy_value(const std::string& path) {
  for (const LegacyKey& k : legacy_keys()) {
    if (k.path == path) return std::string(k.value);
  }
  return {};
}

// "case.json was written by a version without K (taken as V)", V as JSON ("first-order" in quotes),
// for the keys add_legacy_keys added.
std::string legacy_lacks(const std::vector<std::string>& added) {
  std::string msg = "case.json was written by a version without ";
  for (std::size_t i = 0; i < added.size(); ++i) {
    msg += (i == 0 ? "" : ", ") + added[i] + " (taken as " + legacy_value(added[i]) + ")";
  }
  return msg;
}

std::string legacy_message(const std::vector<std::string>& added) {
  return legacy_lacks(added) + ": the run goes on as it began; a new run gets the present defaults";
}

bool only_end_time_differs(json a, json b) {
  for (json* j : {&a, &b}) {
    if (j->contains("time") && (*j)["time"].is_object()) (*j)["time"].erase("end");
  }
  return a == b;
}

/// Whether an existing directory may become a new run directory: empty, or holding only what a
/// runner killed right after creating it leaves (its lock and log).
bool usable_as_new_run_dir(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    // slurm.json: a Slurm job script records its task before the runner starts (slurm.hpp).
    if (n != "lock" && n != "log.txt" && n != slurm_record_file) return false;
  }
  return true;
}

class Session {
 public:
  Session(const RunOptions& options, Log& log) : opt_(options), log_(log), paths_{options.run_dir} {}

  int execute();

 private:
  void prepare_case();
  void take_directory();
  void choose_start();
  int loop();
  void write_snapshot();
  void write_checkpoint();
  void record_status(const std::string& state, const std::string& message);
  HistoryRow history_row(const StepReport* rep) const;
  void log_profile();
  [[nodiscard]] double wall_total() const { return wall_at_start_ + seconds_since(g_process_start); }
  [[nodiscard]] bool max_wall_reached() const;

  const RunOptions& opt_;
  Log& log_;
  RunPaths paths_;
  /// The stored case.json of a resume, with the legacy keys it lacks (legacy_note_ says which).
  ResolvedCase load_stored_case();

  ResolvedCase resolved_;
  std::string legacy_note_;  ///< logged once the log is open: a run begun by an earlier version
  bool fresh_ = false;
  FileLock lock_;
  std::optional<RunStatus> previous_status_;
  State start_state_;
  RunnerState rs_;
  double wall_at_start_ = 0.0;
  std::unique_ptr<Simulation> sim_;
  std::unique_ptr<History> history_;
  std::unique_ptr<Progress> progress_;
  bool viscous_hint_ = false;    ///< the note that the viscous limit sets dt was logged this session
  std::string last_checkpoint_;  ///< relative path
  std::int64_t last_checkpoint_step_ = -1;
  Clock::time_point last_checkpoint_wall_ = Clock::now();
  double checkpoint_seconds_ = -1.0;  ///< how long the last checkpoint write took
  double snapshot_seconds_ = -1.0;
  std::deque<double> step_seconds_;
  std::int64_t remesh_skips_ = 0;  ///< two-phase remeshings skipped in a row (logged at 1, 2, 4, ...)
  int threads_ = 0;
  Profile profile_;
  const Clock::time_point session_start_ = Clock::now();
};

ResolvedCase Session::load_stored_case() {
  const std::string text = read_text_file(paths_.case_json());
  const std::string label = paths_.case_json().string();
  json stored = json::parse(text, nullptr, false);
  if (stored.is_discarded() || !stored.is_object()) return load_case_text(text, label);  // its own message
  const std::vector<std::string> added = add_legacy_keys(stored);
  if (added.empty()) return load_case_text(text, label);
  legacy_note_ = legacy_message(added);
  return load_case_text(stored.dump(2) + "\n", label);
}

void Session::prepare_case() {
  const fs::path& dir = paths_.root;
  std::error_code ec;
  if (opt_.resume) {
    if (!fs::is_directory(dir, ec)) throw InputError(dir.string() + ": no such run directory");
    if (!fs::exists(paths_.case_json(), ec)) {
      throw InputError(dir.string() + ": not a run directory (no case.json)");
    }
    resolved_ = load_stored_case();
    fresh_ = false;
    return;
  }
  std::vector<std::string> sets = opt_.sets;
  if (opt_.end_time) sets.push_back("time.end=" + format_double(*opt_.end_time));
  resolved_ = load_case(opt_.manifest, sets);  // a bad manifest stops here: nothing was created
  if (!fs::exists(dir, ec)) {
    fresh_ = true;
    return;
  }
  if (!fs::is_directory(dir, ec))
    throw InputError(dir.string() + ": exists and is not a directory; nothing was touched");
  if (!fs::exists(paths_.case_json(), ec)) {
    if (!usable_as_new_run_dir(dir)) {
      throw InputError(dir.string() +
                       ": exists, is not empty and is not a run directory (no case.json); nothing "
                       "was touched. Choose another --out directory");
    }
    fresh_ = true;
    return;
  }
  const std::string stored_text = read_text_file(paths_.case_json());
  json stored;
  try {
    stored = json::parse(stored_text);
  } catch (const json::exception& e) {
    throw InputError(paths_.case_json().string() + ": damaged (" + e.what() + "); nothing was touched");
  }
  const std::string stored_hash = case_hash(stored);
  if (stored_hash != resolved_.hash) {
    // A run begun by an earlier version: its case.json lacks the keys added since. When the
    // manifest does not set them either, the run goes on with their legacy values.
    json completed = stored;
    const std::vector<std::string> added = add_legacy_keys(completed);
    std::vector<std::string> legacy_sets;
    if (!added.empty()) {
      const json raw = json::parse(read_text_file(opt_.manifest), nullptr, false);
      for (const std::string& path : added) {
        const bool set_by_user =
            std::any_of(sets.begin(), sets.end(), [&](const std::string& a) { return a.rfind(path + "=", 0) == 0; }) ||
            (!raw.is_discarded() && has_dotted_path(raw, path));
        if (!set_by_user) legacy_sets.push_back(path + "=" + legacy_value(path));
      }
    }
    json compared = json::parse(resolved_.json);
    if (!legacy_sets.empty()) {
      std::vector<std::string> all = sets;
      all.insert(all.end(), legacy_sets.begin(), legacy_sets.end());
      ResolvedCase legacy = load_case(opt_.manifest, all);
      if (legacy.hash == stored_hash) {
        resolved_ = std::move(legacy);
        legacy_note_ = legacy_message(added);
        fresh_ = false;
        return;
      }
      compared = json::parse(legacy.json);
    }
    std::string msg = dir.string() + ": holds a run of a different case (case.json: " +
                      stored.value("name", std::string("?")) + ", hash " + stored_hash + "; " +
                      opt_.manifest.string() + " resolves to hash " + resolved_.hash +
                      "). Nothing was touched";
    if (!added.empty()) msg += ". " + legacy_lacks(added);
    if (only_end_time_differs(completed, compared)) {
      msg += ". Only time.end differs: to change the end of that run, use `mlpgr-runner resume " +
             dir.string() + " --end-time T`";
    } else {
      msg += ". Use another --out directory";
    }
    throw InputError(msg);
  }
  fresh_ = false;
}

void Session::take_directory() {
  const fs::path& dir = paths_.root;
  if (fresh_) fs::create_directories(dir);
  lock_ = FileLock::acquire(paths_.lock(), dir.string(),
                            std::string("mlpgr-runner ") + (opt_.resume ? "resume" : "run"));
  std::error_code ec;
  if (fresh_ && fs::exists(paths_.case_json(), ec)) {
    // Another runner created the run between our check and our lock: judge it again.
    lock_.release();
    prepare_case();
    if (fresh_) throw InputError(dir.string() + ": changed while starting; try again");
    lock_ = FileLock::acquire(paths_.lock(), dir.string(), "mlpgr-runner run");
  }
  log_.open(paths_.log_txt());
  log_.file_only("");
  log_.info(std::string("mlpgr-runner ") + mlpgr::version + " (git " + mlpgr::git_commit + "), pid " +
            std::to_string(::getpid()) + " on " + host_name() + ", " + now_iso8601() + ": " +
            (fresh_ ? "new run" : "resuming") + " in " + dir.string());
  if (!lock_.takeover_message().empty()) log_.warning(lock_.takeover_message());
  if (!legacy_note_.empty()) log_.warning(legacy_note_);
  if (fresh_) {
    write_file_atomic(paths_.case_json(), resolved_.json);
    fs::create_directories(paths_.snapshots());
    fs::create_directories(paths_.checkpoints());
  } else {
    fs::create_directories(paths_.snapshots());
    fs::create_directories(paths_.checkpoints());
    previous_status_ = read_status(paths_);
    if (previous_status_ && previous_status_->case_hash != resolved_.hash) {
      log_.warning(paths_.status_json().string() + " names case hash " + previous_status_->case_hash +
                   ", case.json has " + resolved_.hash + "; case.json wins");
    }
  }
}

void Session::choose_start() {
  const CaseSpec& spec = resolved_.spec;
  std::optional<store::FoundCheckpoint> found;
  if (!fresh_) {
    const bool had_any = !store::list_checkpoints(paths_.checkpoints()).empty();
    std::vector<std::pair<fs::path, std::string>> skipped;
    found = store::latest_valid_checkpoint(
        paths_.checkpoints(),
        [&](const fs::path& p, const std::string& why) { skipped.emplace_back(p, why); });
    for (const auto& [p, why] : skipped) {
      const fs::path aside = p.string() + ".damaged";
      std::error_code ec;
      fs::rename(p, aside, ec);
      log_.warning("damaged checkpoint skipped: " + why + (ec ? "" : "; kept as " + rel(aside, paths_.root)) +
                   "; falling back to the previous checkpoint");
    }
    if (found && found->checkpoint.header.case_hash != resolved_.hash) {
      throw InputError(found->path.string() + ": belongs to case hash " + found->checkpoint.header.case_hash +
                       ", not to this run's case (hash " + resolved_.hash + ")");
    }
    if (!found) {
      log_.info(had_any ? "no valid checkpoint is left: starting again from t = 0"
                        : "no checkpoint yet: starting from t = 0");
    }
  }
  if (found) {
    start_state_ = std::move(found->checkpoint.state);
    rs_ = RunnerState::parse(found->checkpoint.runner_state, found->path);
    last_checkpoint_ = rel(found->path, paths_.root);
    last_checkpoint_step_ = start_state_.step;
    log_.info("resuming from " + last_checkpoint_ + ": step " + std::to_string(start_state_.step) +
              ", t = " + format_double(start_state_.time));
  } else {
    start_state_ = Simulation::initial_state(spec);
    rs_ = RunnerState{};
    rs_.t_end = spec.time.end;
    // A restart from t = 0 keeps the wall time already spent, as far as status.json knows it.
    rs_.wall_s = previous_status_ ? previous_status_->wall_time : 0.0;
  }
  if (opt_.resume && opt_.end_time) {
    if (!(*opt_.end_time > 0.0))
      throw InputError("--end-time must be > 0, got " + format_double(*opt_.end_time));
    if (*opt_.end_time != rs_.t_end) {
      log_.info("end time changed from " + format_double(rs_.t_end) + " to " + format_double(*opt_.end_time));
    }
    rs_.t_end = *opt_.end_time;
  }
  wall_at_start_ = rs_.wall_s;
}

HistoryRow Session::history_row(const StepReport* rep) const {
  const State& s = sim_->state();
  const Diagnostics d = sim_->diagnostics();
  HistoryRow row;
  row.step = s.step;
  row.time = s.time;
  row.dt = rep ? rep->dt.chosen : 0.0;
  row.max_speed = d.max_speed;
  row.kinetic_energy = d.kinetic_energy;
  row.area = d.area_per_fluid;
  row.wall_s = wall_total();
  if (rep) {
    row.solver_iterations = rep->solve.iterations;
    row.solver_residual = rep->solve.residual;
    row.t_neighbours = rep->timings.neighbours;
    row.t_viscous = rep->timings.viscous;
    row.t_assembly = rep->timings.assembly;
    row.t_mls = rep->timings.mls;
    row.t_solve = rep->timings.solve;
    row.t_correction = rep->timings.correction;
    row.t_interface = rep->timings.interface;
  }
  return row;
}

void Session::log_profile() {
  if (profile_.steps() == 0) return;
  for (const std::string& line : profile_.table(seconds_since(session_start_))) log_.info(line);
}

void Session::write_snapshot() {
  const auto t0 = Clock::now();
  const State& s = sim_->state();
  store::SnapshotInfo info;
  info.case_hash = resolved_.hash;
  if (resolved_.spec.fluids.size() > 1) {
    info.extra.push_back(store::ExtraField::scalar("pressure_other", s.particles.pressure_other));
  }
  store::write_snapshot(paths_.snapshots() / store::step_file_name(s.step), s, info);
  rs_.last_snapshot_step = s.step;
  snapshot_seconds_ = seconds_since(t0);
}

void Session::write_checkpoint() {
  const auto t0 = Clock::now();
  const State& s = sim_->state();
  rs_.wall_s = wall_total();
  rs_.threads = threads_;
  const fs::path file = paths_.checkpoints() / store::step_file_name(s.step);
  store::write_checkpoint(file, s, {resolved_.hash, rs_.to_text()});
  for (const fs::path& gone :
       store::rotate_checkpoints(paths_.checkpoints(), resolved_.output.keep_checkpoints)) {
    log_.file_only("removed old checkpoint " + rel(gone, paths_.root));
  }
  last_checkpoint_ = rel(file, paths_.root);
  last_checkpoint_step_ = s.step;
  last_checkpoint_wall_ = Clock::now();
  checkpoint_seconds_ = seconds_since(t0);
  log_.file_only("checkpoint " + last_checkpoint_ + " (t = " + format_double(s.time) + ")");
}

void Session::record_status(const std::string& state, const std::string& message) {
  RunStatus st;
  st.case_name = resolved_.spec.name;
  st.case_hash = resolved_.hash;
  st.state = state;
  const State& s = sim_ ? sim_->state() : start_state_;
  st.time = s.time;
  st.t_end = rs_.t_end;
  st.step = s.step;
  st.last_checkpoint = last_checkpoint_;
  st.wall_time = wall_total();
  st.message = message;
  st.threads = threads_;
  st.pid = static_cast<long>(::getpid());
  st.host = host_name();
  if (progress_ && state == "running") {
    st.steps_per_second = progress_->steps_per_second();
    st.eta_s = progress_->eta_seconds(s.time);
  }
  write_status(paths_, st);
}

bool Session::max_wall_reached() const {
  if (opt_.max_wall <= 0.0 || step_seconds_.empty()) return false;
  // The next step may take as long as the slowest recent one, with a margin; then a checkpoint.
  const double next_step = 1.25 * *std::max_element(step_seconds_.begin(), step_seconds_.end());
  const double checkpoint = checkpoint_seconds_ >= 0.0
                                ? 1.25 * checkpoint_seconds_
                                : (snapshot_seconds_ >= 0.0 ? 2.0 * snapshot_seconds_ : 0.1);
  return seconds_since(g_process_start) + next_step + checkpoint >= opt_.max_wall;
}

int Session::loop() {
  const CaseSpec& spec = resolved_.spec;
  const OutputOptions& out = resolved_.output;
  const double interval = out.snapshot_interval;
  std::string stop_reason;
  bool done = false;
  for (;;) {
    const State& s = sim_->state();
    if (const int sig = stop_signal()) {
      stop_reason = std::string("interrupted by ") + signal_name(sig);
      break;
    }
    if (rs_.t_end - s.time <= time_slack(s.dt)) {
      done = true;
      break;
    }
    if (max_wall_reached()) {
      stop_reason = "stopped before the --max-wall budget of " + format_double(opt_.max_wall) + " s";
      break;
    }
    const auto t0 = Clock::now();
    StepReport rep;
    try {
      rep = sim_->step(plan_max_dt(spec, s, rs_.t_end));
    } catch (const NumericalError& e) {
      const std::string msg = std::string("numerical failure: ") + e.what();
      log_.end_live();
      log_.file_only(msg);
      log_.file_only(last_checkpoint_.empty() ? "no checkpoint was written before the failure"
                                              : "the last good checkpoint stays: " + last_checkpoint_);
      log_profile();
      record_status("failed", msg);
      throw;
    }
    if (const State& now = sim_->state();
        now.time != rs_.t_end && std::abs(rs_.t_end - now.time) <= time_slack(now.dt)) {
      // The summed steps missed t_end by rounding only (the engine does not stretch a step to reach
      // max_dt): the last step lands on t_end exactly, as a resumed run's will.
      State landed = now;
      landed.time = rs_.t_end;
      sim_ = std::make_unique<Simulation>(spec, std::move(landed));
    }
    if (rep.solve.fell_back) log_.file_only("step " + std::to_string(sim_->state().step) + ": " + rep.solve.message);
    if (rep.solve.hierarchy_rebuilt) {
      log_.file_only("step " + std::to_string(sim_->state().step) +
                     ": the kept multigrid hierarchy did not converge within its budget; one built from this "
                     "step's matrix finished the solve (" + std::to_string(rep.solve.iterations) + " iterations)");
    }
    if (rep.remeshed < 0) {
      ++remesh_skips_;
      if ((remesh_skips_ & (remesh_skips_ - 1)) == 0) {
        log_.file_only("step " + std::to_string(sim_->state().step) + ": remeshing skipped" +
                       (remesh_skips_ > 1 ? " (" + std::to_string(remesh_skips_) + " times in a row)" : "") + ": " +
                       rep.remesh_skipped);
      }
    } else if (rep.remeshed > 0) {
      if (remesh_skips_ > 0) {
        log_.file_only("step " + std::to_string(sim_->state().step) + ": remeshing again after " +
                       std::to_string(remesh_skips_) + " skipped");
      }
      remesh_skips_ = 0;
    }
    HistoryRow row = history_row(&rep);
    // The step's snapshot and checkpoint come before its history row, so that the row can say what
    // they cost; the end of the run writes both here too, as part of its last step.
    const auto io_start = Clock::now();
    const State& now = sim_->state();
    const double slack = time_slack(now.dt);
    const bool at_end = rs_.t_end - now.time <= slack;
    if ((interval > 0.0 && now.time >= static_cast<double>(rs_.next_snapshot) * interval - slack) ||
        (at_end && rs_.last_snapshot_step != now.step)) {
      write_snapshot();
      while (interval > 0.0 && static_cast<double>(rs_.next_snapshot) * interval <= now.time + slack) {
        ++rs_.next_snapshot;
      }
    }
    const bool by_steps = out.checkpoint_interval_steps > 0 && now.step % out.checkpoint_interval_steps == 0;
    const bool by_wall = out.checkpoint_interval_wall > 0.0 &&
                         seconds_since(last_checkpoint_wall_) >= out.checkpoint_interval_wall;
    if (at_end || by_steps || by_wall) write_checkpoint();
    row.t_io = seconds_since(io_start);
    row.t_step = seconds_since(t0);
    row.t_other = row.t_step - (row.t_neighbours + row.t_interface + row.t_viscous + row.t_mls + row.t_assembly +
                                row.t_solve + row.t_correction + row.t_io);
    row.wall_s = wall_total();
    history_->append(row);
    profile_.add_step(row);
    step_seconds_.push_back(seconds_since(t0));
    if (step_seconds_.size() > 5) step_seconds_.pop_front();
    if (!viscous_hint_ && rep.dt.binding == "viscous") {
      // Once per session: the explicit viscous term's stability limit is what a user can lift.
      viscous_hint_ = true;
      const auto g3 = [](double v) {
        char b[32];
        std::snprintf(b, sizeof b, "%.3g", v);
        return std::string(b);
      };
      std::string next;
      for (const auto& [value, name] :
           {std::pair{rep.dt.advective, "advective"}, std::pair{rep.dt.gravity, "gravity"},
            std::pair{rep.dt.capillary, "capillary"}}) {
        if (std::isfinite(value)) next += std::string(next.empty() ? "" : ", ") + name + " " + g3(value);
      }
      log_.info("step " + std::to_string(now.step) +
                ": the explicit viscous term's limit sets the time step (dt " + g3(rep.dt.viscous) +
                (next.empty() ? "" : "; " + next) +
                "); method.viscous_term = \"implicit\" has no such limit (docs/method.md section 1)");
    }
    if (progress_->update(now.time, now.step, now.dt, rep.dt.binding)) record_status("running", "");
  }
  log_.end_live();
  const State& s = sim_->state();
  const auto io_start = Clock::now();
  if (done) {
    if (rs_.last_snapshot_step != s.step) write_snapshot();
    if (last_checkpoint_step_ != s.step) write_checkpoint();
    profile_.add_io(seconds_since(io_start));
    const std::string msg = "done: t = " + format_double(s.time) + ", step " + std::to_string(s.step) + ", " +
                            format_duration(wall_total()) + " of wall time";
    record_status("done", msg);
    log_profile();
    log_.info(msg);
    return 0;
  }
  if (last_checkpoint_step_ != s.step) write_checkpoint();
  profile_.add_io(seconds_since(io_start));
  const std::string msg = stop_reason + " at step " + std::to_string(s.step) +
                          ", t = " + format_double(s.time) + "; checkpoint " + last_checkpoint_ +
                          "; `mlpgr-runner resume " + paths_.root.string() + "` continues";
  record_status("interrupted", msg);
  log_profile();
  log_.info(msg);
  return exit_interrupted;
}

int Session::execute() {
  prepare_case();
  take_directory();
  try {
    install_stop_handlers();
    if (opt_.threads > 0) omp_set_num_threads(opt_.threads);
    threads_ = omp_get_max_threads();
    choose_start();
    CaseSpec spec = resolved_.spec;
    spec.time.end = rs_.t_end;
    resolved_.spec.time.end = rs_.t_end;
    if (rs_.threads != 0 && rs_.threads != threads_) {
      log_.info("note: the checkpoint was written with " + std::to_string(rs_.threads) +
                " threads, this session uses " + std::to_string(threads_) +
                "; bit-exact results are promised for equal thread counts");
    }
    const std::int64_t start_step = start_state_.step;
    sim_ = std::make_unique<Simulation>(spec, std::move(start_state_));
    const State& s = sim_->state();
    // Drop what lies beyond the starting point: the replay writes it again, byte for byte.
    std::vector<std::string> warnings;
    history_ = std::make_unique<History>(
        paths_.history_csv(),
        [&] {
          std::vector<std::string> names;
          for (const Fluid& f : spec.fluids) names.push_back(f.name);
          return names;
        }(),
        start_step == 0 ? -1 : start_step, warnings);
    for (const auto& w : warnings) log_.warning(w);
    for (const store::StepFile& f : store::list_snapshots(paths_.snapshots())) {
      if (f.step > start_step || (rs_.next_snapshot == 0 && f.step >= start_step)) {
        fs::remove(f.path);
        log_.file_only("removed snapshot " + rel(f.path, paths_.root) + " beyond the starting point");
      }
    }
    double initial_io = 0.0;
    if (rs_.next_snapshot == 0) {
      const auto io_start = Clock::now();
      write_snapshot();
      rs_.next_snapshot = 1;
      initial_io = seconds_since(io_start);
    }
    profile_.add_io(initial_io);
    if (start_step == 0) {
      HistoryRow row0 = history_row(nullptr);
      row0.t_io = row0.t_step = initial_io;
      history_->append(row0);
    }
    log_.info("case " + spec.name + " (hash " + resolved_.hash + "), t_end = " + format_double(rs_.t_end) +
              ", " + std::to_string(threads_) + " thread" + (threads_ == 1 ? "" : "s"));
    for (const std::string& line : case_summary(spec, s.particles)) log_.info(line);
    if (rs_.t_end - s.time <= time_slack(s.dt)) {
      if (previous_status_ && previous_status_->state == "done" && rs_.last_snapshot_step == s.step) {
        log_.info("the run is already done at t = " + format_double(s.time) + "; nothing to do");
        return 0;
      }
    }
    progress_ = std::make_unique<Progress>(log_, ::isatty(2) == 1, rs_.t_end);
    record_status("running", "");
    return loop();
  } catch (const NumericalError&) {
    throw;  // recorded by loop()
  } catch (const InputError& e) {
    // Bad input found in an existing run directory (a checkpoint of another case, ...) is said in
    // log.txt, and status.json is left as it was; a new run says it failed (e.g. a case the engine
    // refuses).
    log_.end_live();
    log_.file_only(std::string("error: ") + e.what());
    if (fresh_) {
      try {
        record_status("failed", e.what());
      } catch (const std::exception&) {
      }
    }
    throw;
  } catch (const std::exception& e) {
    log_.end_live();
    log_.file_only(std::string("error: ") + e.what());
    try {
      record_status("failed", e.what());
    } catch (const std::exception&) {
      // The original error matters more than a status file that cannot be written.
    }
    throw;
  }
}

}  // namespace

int run_command(const RunOptions& options) {
  Log log(options.quiet);
  Session session(options, log);
  return session.execute();
}

std::string status_line(const fs::path& run_dir) {
  const RunPaths paths{run_dir};
  const auto st = read_status(paths);
  const auto slurm = read_slurm_record(run_dir);
  // A run of a Slurm job array (slurm.hpp): the job script's record says what the scheduler does.
  std::string slurm_note;
  if (slurm) {
    slurm_note = "  slurm " + slurm->job + ", " + std::to_string(slurm->restarts) +
                 (slurm->restarts == 1 ? " restart" : " restarts");
  }
  if (!st) {
    std::error_code ec;
    if (slurm && slurm->state == "failed") {
      return run_dir.string() + ": failed before the run started" + slurm_note + "  (" + slurm->message + ")";
    }
    if (fs::exists(paths.case_json(), ec) || slurm) {
      return run_dir.string() + ": starting (no status yet)" + slurm_note;
    }
    throw InputError(run_dir.string() + ": not a run directory (no status.json)");
  }
  std::string state = st->state;
  std::string eta;
  if (state == "running") {
    const auto lock = inspect_lock(paths.lock());
    if (!lock || !lock->alive) {
      state = "interrupted";
      eta = "  (its runner is gone: `resume` continues)";
    } else if (st->eta_s >= 0.0) {
      eta = "  ETA " + format_duration(st->eta_s);
    }
  }
  std::string why = state == "failed" ? st->message : std::string();
  if (slurm && state != "done" && state != "failed" && state != "running") {
    // The runner stopped with a checkpoint; what happens next is the job script's decision.
    if (slurm->state == "requeued") {
      state = "requeued";
    } else if (slurm->state == "failed") {
      state = "failed";
      why = slurm->message;
    } else if (slurm->state == "interrupted") {
      why = slurm->message;
    }
  }
  char buf[160];
  std::snprintf(buf, sizeof buf, "  t = %.6g / %.6g  step %lld", st->time, st->t_end,
                static_cast<long long>(st->step));
  const std::string checkpoint = st->last_checkpoint.empty() ? std::string("none") : st->last_checkpoint;
  std::string line = run_dir.string() + ": " + st->case_name + "  " + state + buf + "  checkpoint " +
                     checkpoint + eta + slurm_note;
  if (state == "failed" && !why.empty()) line += "  (" + why + ")";
  if (state == "interrupted" && eta.empty()) {
    if (!why.empty()) {
      line += "  (" + why + ")";
    } else if (!st->message.empty()) {
      line += "  (" + st->message.substr(0, st->message.find(" at step")) + ")";  // the reason only
    }
  }
  return line;
}

int status_command(std::span<const fs::path> run_dirs, std::ostream& out) {
  int code = 0;
  for (const fs::path& dir : run_dirs) {
    try {
      out << status_line(dir) << "\n";
    } catch (const InputError& e) {
      std::cerr << "mlpgr-runner: " << e.what() << "\n";
      code = 2;
    }
  }
  out.flush();
  return code;
}

}  // namespace mlpgr::runner
