// sbatch job arrays with checkpoint-on-signal and self-requeue (see slurm.hpp).
#include "slurm.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <system_error>

#include "manifest.hpp"
#include "mlpgr/errors.hpp"
#include "mlpgr/version.hpp"
#include "run_dir.hpp"

namespace mlpgr::runner {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

/// `text` as one bash word: single-quoted, with each ' written as '\''.
std::string shell_quote(const std::string& text) {
  std::string q = "'";
  for (char c : text) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

/// Replaces every {{KEY}} of `text` by its value, in one pass (a value is never scanned again).
std::string fill(std::string_view text, const std::map<std::string, std::string>& values) {
  std::string out;
  for (std::size_t at = 0;;) {
    const std::size_t open = text.find("{{", at);
    if (open == std::string_view::npos) return out.append(text.substr(at));
    const std::size_t close = text.find("}}", open);
    out.append(text.substr(at, open - at));
    out += values.at(std::string(text.substr(open + 2, close - open - 2)));
    at = close + 2;
  }
}

// The job script. {{...}} are filled in by slurm_script_text; everything else is bash, read by
// users, so it explains itself.
constexpr const char* script_template = R"script(#!/bin/bash
# mlpgr job array: case {{CASE}}, {{NTASKS}}, one per job of the manifest's sweep.
# Written by mlpgr-runner slurm (mlpgr {{VERSION}}) from {{SOURCE}}.
#
#   submit:    sbatch {{SCRIPT}}
#   progress:  mlpgr-runner status {{BASE}}/runs/*
#   output:    {{BASE}}/logs/<array job id>_<task id>.out
#
# How it works. Each array task runs mlpgr-runner on its own run directory, runs/<job>/: `run` the
# first time, `resume` after that. Slurm sends SIGUSR1 to this script {{LEAD}} s before the time
# limit (--signal=B:USR1@{{LEAD}} below; slurmctld checks only every 30 s or so, so it may come up
# to that much earlier). The script passes it on to the runner, which finishes its step, writes a checkpoint
# and exits with code 75. The script then requeues its own task (scontrol requeue), and the task's
# next start resumes from that checkpoint: the results are the same bytes as a run never stopped.
# This repeats until the run is done or the task has been requeued MAX_RESTARTS times.
# SIGTERM (scancel, or the time limit itself) also makes the runner checkpoint, but then the task
# is not requeued; `sbatch --array=<task> {{SCRIPT}}` continues it later.
# Each task keeps its state in runs/<job>/slurm.json, which `mlpgr-runner status` reads.
#
# You may edit this file: the #SBATCH lines (keep --requeue and --signal) and the settings below.
#SBATCH --job-name={{CASE}}
#SBATCH --array=0-{{LAST}}
#SBATCH --ntasks=1
#SBATCH --cpus-per-task={{CPUS}}
#SBATCH --time={{TIME}}
{{PARTITION}}{{ACCOUNT}}#SBATCH --signal=B:USR1@{{LEAD}}
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output={{BASE}}/logs/%A_%a.out

set -u

# Settings.
RUNNER=${MLPGR_RUNNER:-{{RUNNER}}}  # the mlpgr-runner to use (MLPGR_RUNNER overrides it)
BASE={{BASE_WORD}}
SCRIPT={{SCRIPT_WORD}}
MAX_RESTARTS={{MAX_RESTARTS}}  # requeues per task at most
THREADS=${SLURM_CPUS_PER_TASK:-{{CPUS}}}  # the runner's OpenMP threads: the task's CPUs

# The tasks, by array index: cases/<job>.json is the job's resolved manifest, runs/<job>/ its run.
TASKS=(
{{TASKS}})

TASK=${SLURM_ARRAY_TASK_ID:-0}
NAME=${TASKS[$TASK]:-}
if [ -z "$NAME" ]; then
  echo "mlpgr-slurm: no task $TASK in this array (0..$((${#TASKS[@]} - 1)))" >&2
  exit 2
fi
CASE=$BASE/cases/$NAME.json
RUN=$BASE/runs/$NAME
RESTARTS=${SLURM_RESTART_COUNT:-0}                     # requeues of this task so far
JOB=${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-local}}_$TASK  # the task's name for scontrol

say() { echo "mlpgr-slurm $(date '+%Y-%m-%d %H:%M:%S') task $JOB: $*"; }

# runs/<job>/slurm.json: the task's state for `mlpgr-runner status` (docs/formats.md), written to a
# temporary name and renamed like every file of a run directory.
record() {  # STATE RESTARTS EXIT_CODE MESSAGE
  mkdir -p "$RUN" &&
    printf '{"format": "mlpgr-slurm-1", "job": "%s", "state": "%s", "restarts": %s, "max_restarts": %s, "exit_code": %s, "host": "%s", "updated": "%s", "message": "%s"}\n' \
      "$JOB" "$1" "$2" "$MAX_RESTARTS" "$3" "$(hostname)" "$(date +%Y-%m-%dT%H:%M:%S%z)" "$4" >"$RUN/slurm.json.tmp" &&
    mv -f "$RUN/slurm.json.tmp" "$RUN/slurm.json"
}

# Signals. Bash runs a trap only between commands, so the runner runs in the background while the
# script waits for it. The signal is passed on once (a second SIGUSR1 would kill the runner).
PID=
FORWARDED=0
WOKEN=0
WARNED=0      # SIGUSR1 came (Slurm's warning): requeue once the runner has checkpointed
TERMINATED=0  # SIGTERM came (scancel, or the time limit itself): checkpoint, no requeue
forward() {
  WOKEN=1
  say "$1 received: asking mlpgr-runner${PID:+ (pid $PID)} to write a checkpoint and stop"
  if [ -n "$PID" ] && [ "$FORWARDED" = 0 ]; then
    FORWARDED=1
    kill -USR1 "$PID" 2>/dev/null
  fi
}
trap 'WARNED=1; forward SIGUSR1' USR1
trap 'TERMINATED=1; forward SIGTERM' TERM

if [ -f "$RUN/case.json" ]; then
  say "restart $RESTARTS: resuming $RUN"
  record running "$RESTARTS" null "resuming"
  "$RUNNER" resume "$RUN" --threads "$THREADS" &
else
  say "starting $NAME in $RUN"
  record running "$RESTARTS" null "starting"
  "$RUNNER" run "$CASE" --out "$RUN" --threads "$THREADS" &
fi
PID=$!
if [ "$WOKEN" = 1 ] && [ "$FORWARDED" = 0 ]; then  # a signal came before the runner started
  FORWARDED=1
  kill -USR1 "$PID" 2>/dev/null
fi

# Wait for the runner; a trap cuts a wait short, then wait again. (A second wait for a runner that
# was already collected gives 127 in older bash: the status is kept then.)
CODE=
while :; do
  WOKEN=0
  wait "$PID"
  STATUS=$?
  if [ "$STATUS" = 127 ] && [ -n "$CODE" ]; then break; fi
  CODE=$STATUS
  [ "$WOKEN" = 1 ] || break
done

# 75: stopped with a checkpoint. 138 (killed by SIGUSR1): the signal came before the runner could
# catch it; its run directory is as consistent as after any kill, so it resumes the same way.
if [ "$CODE" = 0 ]; then
  record done "$RESTARTS" 0 "done"
  say "done"
  exit 0
elif [ "$CODE" = 75 ] || { [ "$CODE" = 138 ] && [ "$FORWARDED" = 1 ]; }; then
  if [ "$TERMINATED" = 1 ]; then
    record interrupted "$RESTARTS" "$CODE" "stopped by SIGTERM (scancel or the time limit): not requeued"
    say "stopped by SIGTERM: not requeued; sbatch --array=$TASK $SCRIPT continues it"
    exit 75
  fi
  if [ "$RESTARTS" -ge "$MAX_RESTARTS" ]; then
    record interrupted "$RESTARTS" "$CODE" "checkpoint written; not requeued: MAX_RESTARTS reached"
    say "checkpoint written; not requeued: $RESTARTS of at most $MAX_RESTARTS requeues made; sbatch --array=$TASK $SCRIPT continues it"
    exit 75
  fi
  record requeued "$((RESTARTS + 1))" "$CODE" "checkpoint written; requeued"
  say "checkpoint written; requeueing (restart $((RESTARTS + 1)) of at most $MAX_RESTARTS)"
  if scontrol requeue "$JOB"; then
    exit 0
  fi
  record interrupted "$RESTARTS" "$CODE" "checkpoint written; scontrol requeue failed"
  say "scontrol requeue $JOB failed; sbatch --array=$TASK $SCRIPT continues it"
  exit 75
else
  record failed "$RESTARTS" "$CODE" "mlpgr-runner exited with code $CODE"
  say "mlpgr-runner failed with exit code $CODE (see $RUN/log.txt): not requeued"
  exit "$CODE"
fi
)script";

/// Slurm reads #SBATCH lines itself and expands % in --output, so what goes there is kept plain.
void check_sbatch_word(const std::string& what, const std::string& value, bool path) {
  for (char c : value) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.' ||
                    (path ? c == '/' || c == '+' || c == ',' : c == ',');
    if (!ok) {
      throw InputError(what + " \"" + value + "\": the character '" + std::string(1, c) +
                       "' cannot go into an #SBATCH line" + (path ? " (choose another --out)" : "") +
                       "; nothing was written");
    }
  }
}

struct Planned {
  SlurmScript script;
  fs::path file;                       ///< DIR/<case>.sbatch
  std::vector<std::string> manifests;  ///< each task's resolved manifest text
};

}  // namespace

long parse_slurm_time(std::string_view text) {
  const std::string formats =
      "expected minutes, minutes:seconds, hours:minutes:seconds, days-hours, days-hours:minutes or "
      "days-hours:minutes:seconds";
  auto bad = [&](const std::string& why) {
    return InputError("--time \"" + std::string(text) + "\": " + why + " (" + formats + ")");
  };
  auto number = [&](std::string_view part) {
    long v = -1;
    const auto r = std::from_chars(part.data(), part.data() + part.size(), v);
    if (part.empty() || r.ec != std::errc() || r.ptr != part.data() + part.size() || v < 0)
      throw bad("\"" + std::string(part) + "\" is not a whole number");
    return v;
  };
  std::vector<long> fields;
  long days = -1;
  std::string_view rest = text;
  if (const auto dash = rest.find('-'); dash != std::string_view::npos) {
    days = number(rest.substr(0, dash));
    rest = rest.substr(dash + 1);
  }
  for (std::size_t start = 0;;) {
    const auto colon = rest.find(':', start);
    fields.push_back(number(rest.substr(start, colon == std::string_view::npos ? colon : colon - start)));
    if (colon == std::string_view::npos) break;
    start = colon + 1;
  }
  if (fields.size() > 3) throw bad("too many fields");
  long seconds = 0;
  if (days >= 0) {  // days-hours[:minutes[:seconds]]
    seconds = days * 86400 + fields[0] * 3600;
    if (fields.size() > 1) seconds += fields[1] * 60;
    if (fields.size() > 2) seconds += fields[2];
  } else if (fields.size() == 1) {  // minutes
    seconds = fields[0] * 60;
  } else if (fields.size() == 2) {  // minutes:seconds
    seconds = fields[0] * 60 + fields[1];
  } else {  // hours:minutes:seconds
    seconds = fields[0] * 3600 + fields[1] * 60 + fields[2];
  }
  if (seconds <= 0) throw bad("the time limit must be positive");
  return seconds;
}

std::string slurm_script_text(const SlurmOptions& o, const SlurmScript& s) {
  std::string tasks;
  for (std::size_t i = 0; i < s.tasks.size(); ++i) {
    tasks += "  " + s.tasks[i].name + "  # " + std::to_string(i) + ": case hash " + s.tasks[i].hash + "\n";
  }
  const fs::path script_file = s.base.parent_path() / (s.base.filename().string() + ".sbatch");
  return fill(script_template,
              {{"CASE", s.case_name},
               {"NTASKS", std::to_string(s.tasks.size()) + (s.tasks.size() == 1 ? " task" : " tasks")},
               {"VERSION", std::string(version) + ", git " + git_commit},
               {"SOURCE", s.source.string()},
               {"SCRIPT", script_file.string()},
               {"SCRIPT_WORD", shell_quote(script_file.string())},
               {"BASE", s.base.string()},
               {"BASE_WORD", shell_quote(s.base.string())},
               {"RUNNER", shell_quote(o.runner.string())},
               {"LEAD", std::to_string(o.signal_lead)},
               {"LAST", std::to_string(s.tasks.size() - 1)},
               {"CPUS", std::to_string(o.cpus_per_task)},
               {"TIME", o.time},
               {"PARTITION", o.partition.empty() ? "" : "#SBATCH --partition=" + o.partition + "\n"},
               {"ACCOUNT", o.account.empty() ? "" : "#SBATCH --account=" + o.account + "\n"},
               {"MAX_RESTARTS", std::to_string(o.max_restarts)},
               {"TASKS", tasks}});
}

int slurm_command(const SlurmOptions& options, std::ostream& out) {
  SlurmOptions o = options;
  // Everything is checked before anything is written.
  const long limit = parse_slurm_time(o.time);
  if (o.cpus_per_task < 1)
    throw InputError("--cpus-per-task must be >= 1, got " + std::to_string(o.cpus_per_task));
  if (o.max_restarts < 0)
    throw InputError("--max-restarts must be >= 0, got " + std::to_string(o.max_restarts));
  // Slurm takes a signal time of at most 65535 s (0xffff).
  if (o.signal_lead < 1 || o.signal_lead > 65535)
    throw InputError("--signal-lead must be between 1 and 65535 seconds, got " +
                     std::to_string(o.signal_lead));
  if (o.signal_lead >= limit) {
    throw InputError("--signal-lead " + std::to_string(o.signal_lead) + " s is not shorter than --time " +
                     o.time + " (" + std::to_string(limit) +
                     " s): the signal would come at the start of every task; nothing was written");
  }
  check_sbatch_word("--partition", o.partition, false);
  check_sbatch_word("--account", o.account, false);
  if (o.out.empty()) throw InputError("--out is empty");
  const fs::path out_dir = fs::absolute(o.out).lexically_normal();
  check_sbatch_word("--out", out_dir.string(), true);
  std::error_code ec;
  if (fs::exists(out_dir, ec) && !fs::is_directory(out_dir, ec))
    throw InputError(out_dir.string() + ": exists and is not a directory; nothing was written");
  if (o.runner.empty()) o.runner = fs::canonical("/proc/self/exe");

  std::vector<Planned> plans;
  std::set<std::string> script_names;
  for (const std::string& manifest : o.manifests) {
    ResolvedCase base_case;
    const std::vector<SweepJob> jobs = expand_sweep(manifest, o.sets, &base_case);
    Planned p;
    p.script.case_name = safe_file_name(base_case.spec.name);
    if (!script_names.insert(p.script.case_name).second) {
      throw InputError(manifest + ": another manifest given is also named \"" + base_case.spec.name +
                       "\"; each gets DIR/<name>.sbatch, so give them different names; nothing was written");
    }
    p.script.source = fs::absolute(manifest).lexically_normal();
    p.script.base = out_dir / p.script.case_name;
    p.file = out_dir / (p.script.case_name + ".sbatch");
    std::set<std::string> names;
    for (const SweepJob& job : jobs) {
      std::string name = safe_file_name(job.resolved.spec.name);
      for (int n = 2; !names.insert(name).second; ++n)
        name = safe_file_name(job.resolved.spec.name) + "-" + std::to_string(n);
      // A task directory that holds another case would make the run refuse it later: say it now.
      const fs::path case_file = p.script.base / "cases" / (name + ".json");
      if (fs::exists(case_file, ec) && read_text_file(case_file) != job.resolved.json) {
        throw InputError(case_file.string() + ": holds a different case for task " + name +
                         " (written by an earlier `slurm` with other values); choose another --out; "
                         "nothing was written");
      }
      p.script.tasks.push_back({name, job.resolved.hash});
      p.manifests.push_back(job.resolved.json);
    }
    plans.push_back(std::move(p));
  }

  for (const Planned& p : plans) {
    for (const char* sub : {"cases", "runs", "logs"}) fs::create_directories(p.script.base / sub);
    for (std::size_t i = 0; i < p.script.tasks.size(); ++i) {
      write_file_atomic(p.script.base / "cases" / (p.script.tasks[i].name + ".json"), p.manifests[i]);
    }
    write_file_atomic(p.file, slurm_script_text(o, p.script));
    fs::permissions(p.file, fs::perms::owner_exec | fs::perms::group_exec | fs::perms::others_exec,
                    fs::perm_options::add);
    out << "wrote " << p.file.string() << ": " << p.script.tasks.size() << " array task"
        << (p.script.tasks.size() == 1 ? "" : "s") << " (" << p.script.base.string() << "/runs/<job>)\n";
    if (p.script.tasks.size() > 1001)
      out << "note: " << p.script.tasks.size() << " tasks; Slurm's default MaxArraySize allows 1001\n";
  }
  out.flush();
  if (!o.submit) return 0;

  int code = 0;
  for (const Planned& p : plans) {
    const std::string command = "sbatch --parsable " + shell_quote(p.file.string()) + " 2>&1";
    std::FILE* pipe = ::popen(command.c_str(), "r");
    if (pipe == nullptr) throw std::runtime_error("cannot start sbatch");
    std::string reply;
    char buf[256];
    while (std::fgets(buf, sizeof buf, pipe) != nullptr) reply += buf;
    const int status = ::pclose(pipe);
    while (!reply.empty() && (reply.back() == '\n' || reply.back() == '\r')) reply.pop_back();
    if (status != 0) {
      std::cerr << "mlpgr-runner: sbatch " << p.file.string()
                << " failed: " << (reply.empty() ? "no message" : reply) << "\n";
      code = 1;
      continue;
    }
    // --parsable prints "jobid" or "jobid;cluster".
    out << "submitted " << p.file.string() << ": job " << reply.substr(0, reply.find(';')) << "\n";
  }
  out.flush();
  return code;
}

std::optional<SlurmRecord> read_slurm_record(const fs::path& run_dir) {
  const fs::path file = run_dir / slurm_record_file;
  std::error_code ec;
  if (!fs::exists(file, ec)) return std::nullopt;
  try {
    const json j = json::parse(read_text_file(file));
    SlurmRecord r;
    r.job = j.at("job").get<std::string>();
    r.state = j.at("state").get<std::string>();
    r.restarts = j.at("restarts").get<int>();
    r.max_restarts = j.value("max_restarts", 0);
    if (j.contains("exit_code") && !j.at("exit_code").is_null()) r.exit_code = j.at("exit_code").get<int>();
    r.message = j.value("message", std::string());
    r.updated = j.value("updated", std::string());
    return r;
  } catch (const json::exception& e) {
    throw InputError(file.string() + ": not what an mlpgr Slurm script writes (" + e.what() + ")");
  }
}

}  // namespace mlpgr::runner
