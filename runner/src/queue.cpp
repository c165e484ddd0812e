// The run queue (see queue.hpp).
#include "queue.hpp"

#include <fcntl.h>
#include <omp.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <initializer_list>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>
#include <vector>

#include "lock.hpp"
#include "manifest.hpp"
#include "mlpgr/errors.hpp"
#include "run.hpp"
#include "run_dir.hpp"
#include "signals.hpp"

namespace mlpgr::runner {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

struct Job {
  std::string name;
  std::int64_t seq = 0;
  std::string case_hash;
  fs::path dir;
  json state;  ///< state.json

  [[nodiscard]] std::string state_name() const { return state.value("state", std::string("pending")); }
  [[nodiscard]] fs::path run_dir() const { return dir / "run"; }
};

fs::path jobs_dir(const fs::path& q) { return q / "jobs"; }

json read_json(const fs::path& file) {
  const std::string text = read_text_file(file);
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(file.string() + ": not valid JSON (" + e.what() + ")");
  }
}

void write_json(const fs::path& file, const json& j) { write_file_atomic(file, j.dump(2) + "\n"); }

void set_state(Job& job, const std::string& state, const std::string& message, int exit_code = -1,
               long pid = 0) {
  job.state["state"] = state;
  job.state["message"] = message;
  job.state["exit_code"] = exit_code < 0 ? json(nullptr) : json(exit_code);
  job.state["pid"] = pid;
  job.state["updated"] = now_iso8601();
  write_json(job.dir / "state.json", job.state);
}

/// The jobs of a queue in the order they were added. Directories that do not hold a whole job
/// (an interrupted `queue add` never leaves one: jobs are renamed into place) are skipped.
std::vector<Job> load_jobs(const fs::path& q) {
  std::vector<Job> jobs;
  std::error_code ec;
  if (!fs::is_directory(jobs_dir(q), ec)) return jobs;
  for (const auto& e : fs::directory_iterator(jobs_dir(q))) {
    if (!e.is_directory() || e.path().filename().string().starts_with(".")) continue;
    if (!fs::exists(e.path() / "job.json", ec)) continue;
    Job job;
    job.dir = e.path();
    const json info = read_json(e.path() / "job.json");
    job.name = info.value("name", e.path().filename().string());
    job.seq = info.value("seq", std::int64_t{0});
    job.case_hash = info.value("case_hash", std::string());
    job.state = fs::exists(e.path() / "state.json", ec) ? read_json(e.path() / "state.json")
                                                        : json{{"state", "pending"}};
    jobs.push_back(std::move(job));
  }
  std::sort(jobs.begin(), jobs.end(),
            [](const Job& a, const Job& b) { return a.seq != b.seq ? a.seq < b.seq : a.name < b.name; });
  return jobs;
}

/// Why a job's run failed: the run's own status message, else the last lines its runner printed
/// (at most three, joined with " | ").
std::string failure_message(const Job& job) {
  try {
    if (const auto st = read_status(RunPaths{job.run_dir()});
        st && st->state == "failed" && !st->message.empty()) {
      return st->message;
    }
  } catch (const std::exception&) {
  }
  std::vector<std::string> lines;
  try {
    std::istringstream in(read_text_file(job.dir / "output.txt"));
    std::string line;
    while (std::getline(in, line)) {
      if (!line.empty() && line.back() == '\r') line.pop_back();
      if (!line.empty()) lines.push_back(line);
    }
  } catch (const std::exception&) {
  }
  if (lines.empty()) return "no message";
  std::string msg;
  for (std::size_t i = lines.size() > 3 ? lines.size() - 3 : 0; i < lines.size(); ++i) {
    msg += (msg.empty() ? "" : " | ") + lines[i];
  }
  return msg;
}

struct Child {
  pid_t pid = 0;
  std::size_t job = 0;
};

pid_t launch(const Job& job, int threads, pid_t parent) {
  const std::string out_file = (job.dir / "output.txt").string();
  const std::string case_file = (job.dir / "case.json").string();
  const std::string run_dir = job.run_dir().string();
  const std::string threads_text = std::to_string(threads);
  std::vector<std::string> args = {"mlpgr-runner", "run", case_file, "--out", run_dir, "--quiet"};
  if (threads > 0) {
    args.push_back("--threads");
    args.push_back(threads_text);
  }
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(std::string("fork failed: ") + std::strerror(errno));
  if (pid > 0) return pid;
  // Child: its own process group (a terminal's Ctrl-C reaches the queue runner, which stops the
  // jobs once), SIGTERM when the queue runner dies, output to the job's file.
  ::setpgid(0, 0);
  ::prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (::getppid() != parent) ::_exit(exit_interrupted);
  const int fd = ::open(out_file.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  const int null = ::open("/dev/null", O_RDONLY);
  if (fd >= 0) {
    ::dup2(fd, 1);
    ::dup2(fd, 2);
  }
  if (null >= 0) ::dup2(null, 0);
  struct sigaction sa {};
  sa.sa_handler = SIG_DFL;
  for (int sig : {SIGINT, SIGTERM, SIGUSR1}) sigaction(sig, &sa, nullptr);
  ::execv("/proc/self/exe", argv.data());
  const std::string msg =
      std::string("mlpgr-runner: cannot start /proc/self/exe: ") + std::strerror(errno) + "\n";
  (void)!::write(2, msg.data(), msg.size());
  ::_exit(1);
}

std::string describe_exit(int status) {
  if (WIFEXITED(status)) return "exit code " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return std::string("killed by ") + signal_name(WTERMSIG(status));
  return "unknown status";
}

}  // namespace

int queue_add(const fs::path& q, std::span<const std::string> manifests, std::ostream& out) {
  struct Pending {
    std::string source;
    SweepJob job;
  };
  std::vector<Pending> pending;
  for (const std::string& file : manifests) {  // validate everything before adding anything
    for (SweepJob& job : expand_sweep(file)) pending.push_back({file, std::move(job)});
  }
  fs::create_directories(jobs_dir(q));
  std::vector<Job> existing = load_jobs(q);
  std::int64_t seq = 0;
  for (const Job& j : existing) seq = std::max(seq, j.seq);
  for (const Pending& p : pending) {
    const auto same = std::find_if(existing.begin(), existing.end(),
                                   [&](const Job& j) { return j.case_hash == p.job.resolved.hash; });
    if (same != existing.end()) {
      out << "already queued: " << same->name << " (hash " << p.job.resolved.hash << "), skipped\n";
      continue;
    }
    const std::string base = safe_file_name(p.job.resolved.spec.name);
    // The job is assembled under a hidden name and renamed into place, so no reader sees half a job.
    const fs::path staging = jobs_dir(q) / ("." + base + ".adding." + std::to_string(::getpid()));
    fs::remove_all(staging);
    fs::create_directories(staging);
    Job job;
    job.seq = ++seq;
    write_file_atomic(staging / "case.json", p.job.resolved.json);
    json state = {{"state", "pending"},
                  {"message", ""},
                  {"exit_code", nullptr},
                  {"pid", 0},
                  {"updated", now_iso8601()}};
    write_json(staging / "state.json", state);
    for (int n = 1;; ++n) {
      job.name = n == 1 ? base : base + "-" + std::to_string(n);
      const json info = {{"name", job.name},
                         {"seq", job.seq},
                         {"source", fs::absolute(p.source).string()},
                         {"case_hash", p.job.resolved.hash},
                         {"added", now_iso8601()}};
      write_json(staging / "job.json", info);
      std::error_code ec;
      if (fs::exists(jobs_dir(q) / job.name, ec)) continue;
      fs::rename(staging, jobs_dir(q) / job.name, ec);
      if (!ec) break;
      if (n > 1000)
        throw std::runtime_error("cannot add job " + base + " to " + q.string() + ": " + ec.message());
    }
    job.case_hash = p.job.resolved.hash;
    job.dir = jobs_dir(q) / job.name;
    existing.push_back(job);
    out << "added " << job.name << " (hash " << job.case_hash << ")\n";
  }
  out.flush();
  return 0;
}

int queue_list(const fs::path& q, std::ostream& out) {
  std::error_code ec;
  if (!fs::is_directory(q, ec)) throw InputError(q.string() + ": no such queue directory");
  const auto lock = inspect_lock(q / "lock");
  const bool runner_alive = lock && lock->alive;
  for (const Job& job : load_jobs(q)) {
    std::string state = job.state_name();
    if (state == "running" && !runner_alive) state = "interrupted";
    std::string line = job.name + "  " + state;
    try {
      if (const auto st = read_status(RunPaths{job.run_dir()})) {
        char buf[128];
        std::snprintf(buf, sizeof buf, "  t = %.6g / %.6g  step %lld", st->time, st->t_end,
                      static_cast<long long>(st->step));
        line += buf;
      }
    } catch (const std::exception&) {
      line += "  (unreadable status)";
    }
    const std::string msg = job.state.value("message", std::string());
    if (!msg.empty() && state == "failed") line += "  " + msg;
    if (!msg.empty() && state == "interrupted") line += "  (" + msg.substr(0, msg.find(" at step")) + ")";
    out << line << "\n";
  }
  out.flush();
  return 0;
}

int queue_run(const fs::path& q, int jobs, int threads, bool quiet) {
  if (jobs < 1) throw InputError("--jobs must be >= 1, got " + std::to_string(jobs));
  std::error_code ec;
  if (!fs::is_directory(jobs_dir(q), ec))
    throw InputError(q.string() + ": no such queue (use `queue add` first)");
  FileLock lock = FileLock::acquire(q / "lock", "queue " + q.string(), "mlpgr-runner queue run");
  Log log(quiet);
  log.open(q / "log.txt");
  log.file_only("");
  log.info("queue run in " + q.string() + ", pid " + std::to_string(::getpid()) + ", " + now_iso8601());
  if (!lock.takeover_message().empty()) log.warning(lock.takeover_message());
  if (threads <= 0) threads = std::max(1, omp_get_num_procs() / jobs);
  install_stop_handlers();
  const pid_t self = ::getpid();

  std::vector<Job> all = load_jobs(q);
  std::set<std::string> started;  // each job runs at most once per queue run
  std::map<pid_t, std::string> children;
  bool stopping = false;
  int done = 0, failed = 0, interrupted = 0;
  std::string waiting_note;
  bool rescan = true;
  auto last_scan = std::chrono::steady_clock::now();

  auto find_job = [&](const std::string& name) -> Job& {
    for (Job& j : all) {
      if (j.name == name) return j;
    }
    throw std::logic_error("job " + name + " vanished");
  };

  for (;;) {
    if (!stopping && stop_signal() != 0) {
      stopping = true;
      log.info(std::string("queue: ") + signal_name(stop_signal()) +
               ": stopping the running jobs (each writes a checkpoint)");
      for (const auto& [pid, name] : children) ::kill(pid, SIGTERM);
    }
    if (!stopping && static_cast<int>(children.size()) < jobs &&
        (rescan || std::chrono::steady_clock::now() - last_scan > std::chrono::seconds(2))) {
      // Re-read the queue: jobs may have been added meanwhile.
      rescan = false;
      last_scan = std::chrono::steady_clock::now();
      std::vector<Job> fresh = load_jobs(q);
      for (Job& f : fresh) {
        if (children.end() != std::find_if(children.begin(), children.end(),
                                           [&](const auto& c) { return c.second == f.name; })) {
          f = find_job(f.name);
        }
      }
      all = std::move(fresh);
      std::string waiting;
      for (Job& job : all) {
        if (static_cast<int>(children.size()) >= jobs) break;
        const std::string st = job.state_name();
        // We hold the queue lock, so a job still marked running lost its queue runner.
        const bool runnable = st == "pending" || st == "interrupted" || st == "running";
        if (!runnable || started.count(job.name)) continue;
        if (const auto holder = inspect_lock(job.run_dir() / "lock"); holder && holder->alive) {
          waiting = job.name + " (its run directory is in use by " + holder->holder.describe() + ")";
          continue;  // e.g. the orphan of a killed queue runner writing its last checkpoint
        }
        const pid_t pid = launch(job, threads, self);
        children[pid] = job.name;
        started.insert(job.name);
        job.state["attempts"] = job.state.value("attempts", 0) + 1;
        set_state(job, "running", "", -1, pid);
        log.info("queue: started " + job.name + " (pid " + std::to_string(pid) + ", " +
                 std::to_string(threads) + " thread" + (threads == 1 ? "" : "s") +
                 (st == "pending" ? "" : ", resuming") + ")");
      }
      if (!waiting.empty() && waiting != waiting_note) log.info("queue: waiting for " + waiting);
      waiting_note = waiting;
      if (children.empty() && waiting.empty()) break;
      if (!waiting.empty()) rescan = true;  // poll the busy run directory again soon
    }
    if (stopping && children.empty()) break;

    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid <= 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    const auto it = children.find(pid);
    if (it == children.end()) continue;
    Job& job = find_job(it->second);
    children.erase(it);
    rescan = true;
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    const int sig = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
    if (code == 0) {
      set_state(job, "done", "", 0);
      ++done;
      log.info("queue: " + job.name + " done");
    } else if (code == exit_interrupted || sig == SIGKILL || sig == SIGTERM || sig == SIGINT ||
               sig == SIGHUP) {
      std::string msg = code == exit_interrupted ? "interrupted" : describe_exit(status);
      if (const auto st = read_status(RunPaths{job.run_dir()}); st && code == exit_interrupted)
        msg = st->message;
      set_state(job, "interrupted", msg, code);
      ++interrupted;
      log.info("queue: " + job.name + " interrupted: " + msg);
    } else {
      const std::string msg = (sig ? describe_exit(status) + ": " : std::string()) + failure_message(job);
      set_state(job, "failed", msg, code);
      ++failed;
      log.info("queue: " + job.name + " failed (" + describe_exit(status) + "): " + msg);
    }
  }
  int pending = 0;
  for (const Job& job : load_jobs(q)) {
    const std::string st = job.state_name();
    if (st == "pending" || st == "interrupted" || st == "running") ++pending;
  }
  log.info("queue: this run: " + std::to_string(done) + " done, " + std::to_string(failed) + " failed, " +
           std::to_string(interrupted) + " interrupted; " + std::to_string(pending) + " left to run");
  return stopping ? exit_interrupted : 0;
}

}  // namespace mlpgr::runner
