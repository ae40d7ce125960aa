#!/usr/bin/env bash
# Data-parallel training under `mpirun -np 2 --oversubscribe`, run as a user
# runs it: the final weights are bit for bit those of one process with 1 and
# with 2 threads (ball snn, ball ann, gridworld sweep mode); killing one rank
# mid-run fails the job with a message, and `--resume` finishes it with the
# uninterrupted run's weights.
#   mpi_cli_test.sh SPIKEFLY WORKDIR
set -euo pipefail
spikefly=$1
work=$2/mpi_cli
rm -rf "$work"
mkdir -p "$work"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# In an ASan build (make sanitize), Open MPI's own start-up allocations are
# not leaks of ours (tests/lsan_mpi.supp): the ranks get the suppressions and
# the slow unwinder they need (the one-process runs keep the fast one); no
# effect on other builds.
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
mpirun=(env "ASAN_OPTIONS=${ASAN_OPTIONS:+$ASAN_OPTIONS:}fast_unwind_on_malloc=0"
        "LSAN_OPTIONS=${LSAN_OPTIONS:+$LSAN_OPTIONS:}suppressions=$here/../lsan_mpi.supp"
        mpirun -np 2 --oversubscribe --bind-to none)

fail() { echo "FAIL: $*" >&2; exit 1; }
digest() { sed -n 's/.*"weights_digest":"\([0-9a-f]*\)".*/\1/p' <<<"$1" | tail -1; }

# Small ball runs: 6 batches of 4 episodes, validation (early stopping) on 8
# throws; no reference levels (oracle, blind-best: metrics only, and most of
# a small run's time).
ball_config='{"training": {"validate_every": 3, "validation_episodes": 8, "eval_episodes": 8, "reference_levels": 0}}'
ball=(train ball --seed 4 --episodes 24 --batch 4 --config "$ball_config")

for agent in snn ann; do
  one=$("$spikefly" "${ball[@]}" --agent "$agent" --threads 1)
  two=$("$spikefly" "${ball[@]}" --agent "$agent" --threads 2)
  mpi=$("${mpirun[@]}" "$spikefly" "${ball[@]}" --agent "$agent" --threads 1 --out "$work/ball_$agent")
  d1=$(digest "$one"); d2=$(digest "$two"); dm=$(digest "$mpi")
  [ -n "$d1" ] || fail "ball $agent: no weights_digest in: $one"
  [ "$d1" = "$d2" ] || fail "ball $agent: --threads 1 ($d1) != --threads 2 ($d2)"
  [ "$d1" = "$dm" ] || fail "ball $agent: mpirun -np 2 ($dm) != one process ($d1)"
  [ "$(grep -c . <<<"$mpi")" = 1 ] || fail "ball $agent: under mpirun only rank 0 prints: $mpi"
  # The column-owner reduce gives the same bits; so do fixed shares by
  # cost (the default on one machine draws the episodes from a counter).
  owner=$("${mpirun[@]}" "$spikefly" "${ball[@]}" --agent "$agent" --threads 1 --mpi-reduce owner --mpi-schedule cost)
  [ "$(digest "$owner")" = "$d1" ] || fail "ball $agent: mpirun -np 2 --mpi-reduce owner --mpi-schedule cost ($(digest "$owner")) != one process ($d1)"
  # Two threads per rank drawing episodes from the ranks' shared counter.
  if [ "$agent" = snn ]; then
    drawn=$("${mpirun[@]}" "$spikefly" "${ball[@]}" --agent "$agent" --threads 2)
    [ "$(digest "$drawn")" = "$d1" ] || fail "ball $agent: mpirun -np 2 --threads 2 ($(digest "$drawn")) != one process ($d1)"
  fi
  # The reference levels of the summary (oracle, blind-best), flown split over the ranks.
  for field in oracle_return blind_best_return score; do
    v1=$(sed -n "s/.*\"$field\":\([^,}]*\).*/\1/p" <<<"$one"); vm=$(sed -n "s/.*\"$field\":\([^,}]*\).*/\1/p" <<<"$mpi")
    [ -n "$v1" ] && [ "$v1" = "$vm" ] || fail "ball $agent: $field: one process '$v1', mpirun -np 2 '$vm'"
  done
  for f in run.json status.json metrics.jsonl checkpoint.bin weights.json final.json batches.csv; do
    [ -s "$work/ball_$agent/$f" ] || fail "ball $agent: rank 0 did not write $f"
  done
  [ "$(wc -l <"$work/ball_$agent/metrics.jsonl")" = 6 ] || fail "ball $agent: metrics.jsonl should have 6 rows"
  grep -q '"status":"succeeded"' "$work/ball_$agent/status.json" || fail "ball $agent: status not succeeded"
  echo "ball $agent: $d1 (1 thread = 2 threads = 2 ranks, gather or owner reduce)"
done

grid=(train gridworld --seed 3 --iterations 40)
one=$("$spikefly" "${grid[@]}")
mpi=$("${mpirun[@]}" "$spikefly" "${grid[@]}")
[ -n "$(digest "$one")" ] && [ "$(digest "$one")" = "$(digest "$mpi")" ] ||
  fail "gridworld: mpirun -np 2 ($(digest "$mpi")) != one process ($(digest "$one"))"
echo "gridworld: $(digest "$one") (1 process = 2 ranks)"

# Faults: kill rank 1 after the third checkpoint of a 12-batch run.
long=(train ball --seed 5 --episodes 48 --batch 4 --agent snn --config "$ball_config")
ref=$(digest "$("$spikefly" "${long[@]}" --threads 2)")
run="$work/fault"
"${mpirun[@]}" "$spikefly" "${long[@]}" --threads 1 --out "$run" --checkpoint-every 1 >"$work/fault.out" 2>"$work/fault.err" &
job=$!
for _ in $(seq 1 6000); do
  [ -f "$run/metrics.jsonl" ] && [ "$(wc -l <"$run/metrics.jsonl")" -ge 3 ] && break
  sleep 0.05
done
victim=""
for child in $(pgrep -P "$job" || true); do
  for pid in "$child" $(pgrep -P "$child" || true); do
    if tr '\0' '\n' <"/proc/$pid/environ" 2>/dev/null | grep -qx 'OMPI_COMM_WORLD_RANK=1'; then victim=$pid; fi
  done
done
[ -n "$victim" ] || { kill "$job" 2>/dev/null || true; fail "fault: rank 1 not found under mpirun ($job)"; }
kill -9 "$victim"
rc=0
wait "$job" || rc=$?
[ "$rc" != 0 ] || fail "fault: the job succeeded although rank 1 was killed"
grep -q '"succeeded"' "$run/status.json" && fail "fault: the run finished before rank 1 was killed"
grep -qi "rank 1" "$work/fault.err" || fail "fault: no message naming the dead rank: $(cat "$work/fault.err")"
echo "fault: exit $rc, $(grep -i -m1 'rank 1' "$work/fault.err")"
[ -f "$run/checkpoint.bin" ] || fail "fault: no checkpoint to resume from"
resumed=$("${mpirun[@]}" "$spikefly" train ball --resume "$run" --threads 1)
[ "$(digest "$resumed")" = "$ref" ] || fail "fault: resumed ($(digest "$resumed")) != uninterrupted ($ref)"
[ "$(wc -l <"$run/metrics.jsonl")" = 12 ] || fail "fault: metrics.jsonl should have 12 rows after the resume"
echo "resume: $ref (= uninterrupted)"

# A sweep, 2 values x 2 seeds on ball, spread over 2 ranks: a data directory.
data="$work/sweep"
out=$("${mpirun[@]}" "$spikefly" sweep --scenario ball --seeds 1-2 --set snn.alpha=0.02,0.05 \
  --budget '{"episodes": 8}' --config "$ball_config" --out "$data")
csv=$(sed -n 's/.*"sweep_csv":"\([^"]*\)".*/\1/p' <<<"$out")
[ -f "$csv" ] || fail "sweep: no sweep.csv in: $out"
[ "$(wc -l <"$csv")" = 5 ] || fail "sweep: sweep.csv should have a header and 4 rows: $(cat "$csv")"
head -1 "$csv" | grep -q '^snn.alpha,seed,run,' || fail "sweep: sweep.csv header: $(head -1 "$csv")"
[ "$(ls "$data"/*/run.json | wc -l)" = 4 ] || fail "sweep: expected 4 run folders in $data"
grep -l '"status":"succeeded"' "$data"/*/status.json | wc -l | grep -qx 4 || fail "sweep: not every run finished"
# A bad value is rejected before anything is created, naming the field.
rc=0
err=$("$spikefly" sweep --scenario ball --set snn.alpha=0.02,-1 --out "$work/bad" 2>&1 >/dev/null) || rc=$?
[ "$rc" = 2 ] && grep -q "grid.snn.alpha" <<<"$err" && [ ! -e "$work/bad" ] || fail "sweep: bad value: rc $rc: $err"
echo "sweep: $(tail -n +2 "$csv" | wc -l) runs in $csv"
