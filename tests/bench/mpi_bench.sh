#!/usr/bin/env bash
# Throughput of data-parallel ball training: 1 rank x 1 thread vs
# 2 ranks x 1 thread (mpirun), the same seed and batches (the weights are
# the same bit for bit: the digests are printed), and the reduce's bytes
# and time per batch; beside them the cheap baseline on the same work, one
# process with 2 threads. Not a test: it prints numbers.
#   tests/bench/mpi_bench.sh build/server/spikefly [EPISODES] [BATCH] [AGENT] [REDUCE]
# REDUCE: the ranks' reduce, gather (default) or owner (--mpi-reduce).
set -euo pipefail
spikefly=$1
episodes=${2:-256}
batch=${3:-16}
agent=${4:-snn}
reduce=${5:-gather}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Training only: no validation or learning-curve evaluation inside the timing.
config='{"training": {"validate_every": 0, "eval_episodes": 16}}'
args=(train ball --seed 1 --agent "$agent" --episodes "$episodes" --batch "$batch" --config "$config" --threads 1)
field() { sed -n "s/.*\"$1\":\([0-9.e+-]*\).*/\1/p" <<<"$2"; }
str() { sed -n "s/.*\"$1\":\"\([^\"]*\)\".*/\1/p" <<<"$2"; }
echo "load before: $(uptime)"
one=$("$spikefly" "${args[@]}" 2>/dev/null)
two=$(mpirun -np 2 --oversubscribe --bind-to none "$spikefly" "${args[@]}" --mpi-reduce "$reduce" 2>/dev/null)
threads=$("$spikefly" "${args[@]:0:${#args[@]}-1}" 2 2>/dev/null)
echo "load after:  $(uptime)"
w1=$(field wall_s "$one"); w2=$(field wall_s "$two"); wt=$(field wall_s "$threads")
awk -v w1="$w1" -v w2="$w2" -v n="$episodes" -v b="$batch" -v reduce="$reduce" -v bytes="$(field bytes_per_reduce "$two")" -v sent="$(field bytes_sent_per_reduce "$two")" \
    -v ms="$(field ms_per_reduce "$two")" -v wait="$(field wait_ms_per_reduce "$two")" -v xch="$(field exchange_ms_per_reduce "$two")" -v sum="$(field sum_ms_per_reduce "$two")" -v d1="$(str weights_digest "$one")" -v d2="$(str weights_digest "$two")" \
    -v wt="$wt" -v dt="$(str weights_digest "$threads")" 'BEGIN {
  printf "ball %s episodes, batch %d, reduce %s: 1 rank x 1 thread %.2f s (%.1f episodes/s); 2 ranks x 1 thread %.2f s (%.1f episodes/s): %.2fx\n",
         n, b, reduce, w1, n / w1, w2, n / w2, w1 / w2
  printf "reduce per batch (2 ranks): %.0f bytes received and %.0f sent per rank, %.1f ms: %.1f ms waiting for the slower rank, %.1f ms encoding, %.1f ms exchanging, %.1f ms summing\n",
         bytes, sent, ms, wait, ms - wait - xch - sum, xch, sum
  printf "baseline, 1 process x 2 threads: %.2f s (%.1f episodes/s): %.2fx 1 rank x 1 thread\n", wt, n / wt, w1 / wt
  printf "weights digest: 1 rank %s, 2 ranks %s, 2 threads %s (%s)\n", d1, d2, dt, d1 == d2 && d1 == dt ? "identical" : "DIFFERENT"
}'
