#!/bin/bash
# The Slurm test of issue 9, on a real single-node Slurm (../shared/notes/deps-and-slurm.md §3).
#
# It installs slurm-wlm and munge if they are missing, starts munged (unless one runs), slurmctld
# and slurmd on localhost with a throw-away config in a temporary directory, and submits
# `mlpgr-runner slurm` job arrays: cases/two-layer-hydrostatic.json, coarse, with its two-value sweep,
# i.e. a 2-task array, with a time limit of 1 minute and --signal-lead 50. Each task must be signalled
# by Slurm (SIGUSR1), checkpoint (runner exit 75), requeue itself, resume and finish; its snapshots
# must be byte-identical (cmp) to the same case run straight through without Slurm. The daemons it
# started are stopped by their pids whatever happens.
#
# Usage: tests/slurm/run.sh BUILD_DIR [SOURCE_DIR]   (ctest passes both)
# Exit 77 (ctest's SKIP_RETURN_CODE) when not root or MLPGR_SKIP_SLURM=1. MLPGR_KEEP_SLURM_TEST=1
# keeps the temporary directory.
#
# Timing. Slurm's shortest limit is 1 minute, and slurmctld checks the warning signals only every
# 30 s (its PERIODIC_TIMEOUT), counted from its start: with --time 1 --signal-lead 50 a task gets
# SIGUSR1 at the first such check after it starts. So the test submits the array half a straight
# run's time before such a check: the first segment of each task stops halfway, the requeued one
# runs to the end (the case is scaled to about 10 s of one core, step 3). A requeued task waits cred_expire (10 s)
# before it is eligible again, and then for the scheduler's next pass, which can coincide with the
# next signal check (the task is then signalled again at once, seen four times in a row). So once
# 12 s have passed since the requeue the test moves its start to now (scontrol update
# StartTime=now), as an operator could. Doing that at once raced with the revoked credential of
# the first segment, and slurmd killed the task ("Job credential revoked").
set -uo pipefail

if [ "${MLPGR_SKIP_SLURM:-0}" = 1 ]; then
  echo "SKIPPED: the Slurm test (MLPGR_SKIP_SLURM=1)"
  exit 77
fi
if [ "$(id -u)" != 0 ]; then
  echo "SKIPPED: the Slurm test needs root (it installs slurm-wlm and munge and starts their daemons)"
  exit 77
fi

BUILD=$(cd "${1:?usage: run.sh BUILD_DIR [SOURCE_DIR]}" && pwd)
SRC=$(cd "${2:-$(dirname "$0")/../..}" && pwd)
RUNNER=$BUILD/bin/mlpgr-runner
CASE=$SRC/cases/two-layer-hydrostatic.json
# Coarse (20 x 20 lattice): 600 steps at the viscous limit per unit of SCALE (below). The run's
# length is scaled to the machine (step 3) so that a straight run takes about 10 s: a fixed length
# took 8-20 s on one machine and 1 s on a faster one, too short for Slurm's signal to arrive.
coarse_sets() {
  SETS=(--set particles.spacing=0.05 --set "time.end=$(awk -v k="$1" 'BEGIN{print 18.75 * k}')"
    --set "output.snapshot_interval=$(awk -v k="$1" 'BEGIN{print 2.5 * k}')")
}
coarse_sets 1
T_START=$(date +%s)

log() { echo "slurm-test $(date '+%H:%M:%S'): $*"; }
fail() {
  log "FAIL: $*"
  FAILED=1
  exit 1
}

D=$(mktemp -d /tmp/mlpgr-slurm-test-XXXXXX)
FAILED=0
CTLD_PID=
SLURMD_PID=
MUNGED_PID=

cleanup() {
  local code=$?
  if [ -n "$CTLD_PID" ]; then
    # Jobs still there (a failed test) are cancelled first, so no slurmstepd outlives the daemons.
    scancel --full --user=root >/dev/null 2>&1
    for _ in $(seq 1 20); do
      [ -z "$(squeue -h 2>/dev/null)" ] && break
      sleep 0.5
    done
  fi
  for pid in $SLURMD_PID $CTLD_PID $MUNGED_PID; do
    kill -TERM "$pid" 2>/dev/null
  done
  for pid in $SLURMD_PID $CTLD_PID $MUNGED_PID; do
    for _ in $(seq 1 50); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -KILL "$pid" 2>/dev/null
  done
  [ -n "$SLURMD_PID$CTLD_PID$MUNGED_PID" ] && log "stopped the daemons (pids $SLURMD_PID $CTLD_PID $MUNGED_PID)"
  if [ "$code" != 0 ] || [ "${MLPGR_KEEP_SLURM_TEST:-0}" = 1 ]; then
    log "kept $D (slurm logs in $D/log, job output in $D/out/*/logs)"
  else
    rm -rf "$D"
  fi
}
trap cleanup EXIT
trap 'exit 130' INT TERM

[ -x "$RUNNER" ] || fail "$RUNNER not built"

# 1. Slurm and munge, from the Debian archive.
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
  log "installing slurm-wlm and munge"
  export DEBIAN_FRONTEND=noninteractive
  apt_install() { apt-get -o DPkg::Lock::Timeout=600 install -y --no-install-recommends slurm-wlm munge >"$D/apt.log" 2>&1; }
  apt_install || { apt-get -o DPkg::Lock::Timeout=600 update >>"$D/apt.log" 2>&1 && apt_install; } ||
    { tail -n 20 "$D/apt.log"; fail "apt-get install slurm-wlm munge failed"; }
fi

# 2. The daemons, on loopback ports of our own, state and logs in $D.
mkdir -p "$D"/{state,spool,log,run}
PORT=$((20000 + RANDOM % 20000))
cat >"$D/slurm.conf" <<EOF
ClusterName=mlpgrtest
SlurmctldHost=localhost
SlurmUser=root
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=cred_expire=10
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/run/slurmctld.pid
SlurmdPidFile=$D/run/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$D/log/jobcomp.txt
SwitchType=switch/none
MpiDefault=none
MailProg=/bin/true
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmdTimeout=300
InactiveLimit=0
KillWait=30
MinJobAge=300
NodeName=localhost NodeAddr=127.0.0.1 CPUs=2 RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$D/slurm.conf
[ -s /etc/munge/munge.key ] || { mungekey --create --force && chown munge:munge /etc/munge/munge.key; }
install -d -o munge -g munge -m 0755 /run/munge
if ! pgrep -u munge -x munged >/dev/null; then
  runuser -u munge -- /usr/sbin/munged || fail "munged did not start"
  MUNGED_PID=$(cat /run/munge/munged.pid)
fi
CTLD_START=$(date +%s)
setsid slurmctld -D -f "$SLURM_CONF" >"$D/log/slurmctld.stdout" 2>&1 </dev/null &
CTLD_PID=$!
setsid slurmd -D -N localhost -f "$SLURM_CONF" >"$D/log/slurmd.stdout" 2>&1 </dev/null &
SLURMD_PID=$!
for _ in $(seq 1 100); do
  sinfo -h -o %T 2>/dev/null | grep -qx idle && break
  sleep 0.2
done
sinfo -h -o %T 2>/dev/null | grep -qx idle || { tail -n 20 "$D"/log/*; fail "the Slurm node did not become idle"; }
log "slurmctld (pid $CTLD_PID) and slurmd (pid $SLURMD_PID) up; node idle"

# 3. The run's length: one task at SCALE 1, timed, gives the SCALE of a 10 s run (1 to 20).
"$RUNNER" slurm "$CASE" --out "$D/probe" --time 1 --signal-lead 50 "${SETS[@]}" >/dev/null || fail "mlpgr-runner slurm (probe) failed"
probe_case=$(ls "$D"/probe/two-layer-hydrostatic/cases/*.json | head -n 1)
t0=$(date +%s%N)
"$RUNNER" run "$probe_case" --out "$D/probe/run" --threads 1 --quiet || fail "the probe run failed"
probe_ms=$((($(date +%s%N) - t0) / 1000000))
SCALE=$(((10000 + probe_ms / 2) / (probe_ms > 0 ? probe_ms : 1)))
[ "$SCALE" -ge 1 ] || SCALE=1
[ "$SCALE" -le 20 ] || SCALE=20
coarse_sets "$SCALE"
log "probe run ${probe_ms} ms: the case runs $SCALE x its coarse length (${SETS[*]})"

# The job script, and the same cases run straight through without Slurm (both at once).
OUT=$D/out
SLURM_ARGS=("$CASE" --out "$OUT" --time 1 --signal-lead 50 --cpus-per-task 1 --max-restarts 5 "${SETS[@]}")
"$RUNNER" slurm "${SLURM_ARGS[@]}" || fail "mlpgr-runner slurm failed"
BASE=$OUT/two-layer-hydrostatic
TASKS=()
for f in "$BASE"/cases/*.json; do TASKS+=("$(basename "$f" .json)"); done
[ "${#TASKS[@]}" = 2 ] || fail "expected 2 array tasks, got ${#TASKS[@]}: ${TASKS[*]}"
bash -n "$OUT/two-layer-hydrostatic.sbatch" || fail "the job script has a syntax error"
T_REF=$(date +%s)
REF_PIDS=()
for t in "${TASKS[@]}"; do
  "$RUNNER" run "$BASE/cases/$t.json" --out "$D/ref/$t" --threads 1 --quiet &
  REF_PIDS+=($!)
done
for pid in "${REF_PIDS[@]}"; do wait "$pid" || fail "the straight run (pid $pid) failed"; done
T_RUN=$(($(date +%s) - T_REF))
log "straight runs done in $T_RUN s"

# 4. Submit half a run (plus a second to start the tasks) before one of slurmctld's signal checks
# (see Timing above).
lead=$(((T_RUN + 1) / 2 + 1))
[ "$lead" -ge 3 ] || lead=3
[ "$lead" -le 25 ] || lead=25
now=$(date +%s)
release=$((CTLD_START + 31 - lead))
while [ "$release" -lt $((now + 1)) ]; do release=$((release + 30)); done
log "submitting at +$((release - CTLD_START)) s from slurmctld's start (its checks: +31, +61, ... s)"
sleep $((release - now))
SUBMIT=$("$RUNNER" slurm "${SLURM_ARGS[@]}" --submit) || fail "mlpgr-runner slurm --submit failed"
echo "$SUBMIT"
JOB=$(echo "$SUBMIT" | sed -n 's/^submitted .*: job \([0-9]*\)$/\1/p')
[ -n "$JOB" ] || fail "no job id in: $SUBMIT"

# 5. Wait for both tasks; a requeued task is started 12 s after its requeue (cred_expire + 2 s).
all_done() {
  for t in "${TASKS[@]}"; do
    grep -q '"state": "done"' "$BASE/runs/$t/slurm.json" 2>/dev/null || return 1
  done
}
declare -A PENDING_SINCE=()
deadline=$(($(date +%s) + 120))
until all_done; do
  [ "$(date +%s)" -lt "$deadline" ] || { squeue; fail "the tasks did not finish within 120 s"; }
  for id in $(squeue -h -t PD -j "$JOB" -o '%i %r' 2>/dev/null | awk '$2 == "BeginTime" {print $1}'); do
    key=${id//[^0-9]/_}
    [ -n "${PENDING_SINCE[$key]:-}" ] || PENDING_SINCE[$key]=$(date +%s)
    if [ $(($(date +%s) - PENDING_SINCE[$key])) -ge 12 ]; then
      scontrol update JobId="$id" StartTime=now 2>/dev/null && log "started requeued task $id now"
      unset "PENDING_SINCE[$key]"
    fi
  done
  sleep 0.5
done
for _ in $(seq 1 40); do  # the task's batch script ends right after it records done
  [ -z "$(squeue -h -j "$JOB" 2>/dev/null)" ] && break
  sleep 0.25
done

# 6. Each task: signalled, checkpointed, requeued, finished, and the same bytes as the straight run.
SUMMARY=()
for i in "${!TASKS[@]}"; do
  t=${TASKS[$i]}
  run=$BASE/runs/$t
  out=$BASE/logs/${JOB}_$i.out
  [ -f "$out" ] || fail "task $i: no Slurm output $out"
  grep -q "SIGUSR1 received" "$out" || { cat "$out"; fail "task $i ($t) was never signalled"; }
  grep -q "interrupted by SIGUSR1 at step .*; checkpoint checkpoints/" "$run/log.txt" ||
    { cat "$out"; fail "task $i ($t): no checkpoint on SIGUSR1 in log.txt"; }
  grep -q "checkpoint written; requeueing" "$out" || { cat "$out"; fail "task $i ($t) did not requeue itself"; }
  grep -q "resuming from checkpoints/" "$run/log.txt" || { cat "$out"; fail "task $i ($t) did not resume"; }
  grep -q '"state": "done"' "$run/status.json" || fail "task $i ($t): status.json is not done"
  restarts=$(sed -n 's/.*"restarts": \([0-9]*\).*/\1/p' "$run/slurm.json")
  [ "${restarts:-0}" -ge 1 ] || fail "task $i ($t): slurm.json counts no restart"
  line=$("$RUNNER" status "$run") || fail "status $run failed"
  echo "$line"
  echo "$line" | grep -q "  done  .*restart" || fail "task $i: status does not say done with restarts: $line"
  ref_list=$(cd "$D/ref/$t/snapshots" && ls)
  run_list=$(cd "$run/snapshots" && ls)
  [ "$ref_list" = "$run_list" ] || fail "task $i ($t): snapshots differ: [$ref_list] vs [$run_list]"
  final=$(echo "$run_list" | tail -n 1)
  for s in $run_list; do
    cmp "$D/ref/$t/snapshots/$s" "$run/snapshots/$s" || fail "task $i ($t): snapshot $s differs from the straight run"
  done
  SUMMARY+=("task $i ($t): signalled $(grep -c 'SIGUSR1 received' "$out")x, requeued $restarts x, done; $(echo "$run_list" | wc -l) snapshots identical to the straight run (final $final: cmp equal)")
done
log "PASS in $(($(date +%s) - T_START)) s"
for s in "${SUMMARY[@]}"; do log "$s"; done
