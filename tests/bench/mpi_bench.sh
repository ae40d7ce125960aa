#!/usr/bin/env bash
# Throughput of data-parallel ball training: 1 rank x 1 thread vs
# 2 ranks x 1 thread (mpirun), the same seed and batches (the weights are
# the same bit for bit: the digests are checked), and the reduce's bytes
# and time per batch; beside them the cheap baseline on the same work, one
# process with 2 threads. Not a test: it prints numbers.
#   tests/bench/mpi_bench.sh build/server/spikefly [EPISODES] [BATCH] [AGENT] [REDUCE] [ROUNDS] [SCHEDULE]
# REDUCE: the ranks' reduce, gather (default) or owner (--mpi-reduce).
# SCHEDULE: how the ranks split a batch, auto (default), cost or dynamic (--mpi-schedule).
# ROUNDS (default 1): the three runs are repeated that many times, one
# after the other (1 rank, 2 ranks, 2 threads, 1 rank, ...); each round's
# ratios are printed, then their medians: on a shared machine a single
# round's 1-rank run can swing the ratio by +-0.04.
set -euo pipefail
spikefly=$1
episodes=${2:-256}
batch=${3:-16}
agent=${4:-snn}
reduce=${5:-gather}
rounds=${6:-1}
schedule=${7:-auto}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Training only: no validation or learning-curve evaluation inside the timing.
config='{"training": {"validate_every": 0, "eval_episodes": 16}}'
args=(train ball --seed 1 --agent "$agent" --episodes "$episodes" --batch "$batch" --config "$config" --threads 1)
field() { sed -n "s/.*\"$1\":\([0-9.e+-]*\).*/\1/p" <<<"$2"; }
str() { sed -n "s/.*\"$1\":\"\([^\"]*\)\".*/\1/p" <<<"$2"; }
median() { sort -g | awk '{v[NR] = $1} END {print NR % 2 ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
echo "load before: $(uptime)"
ratios=() thread_ratios=() digests=ok
for ((k = 1; k <= rounds; ++k)); do
  one=$("$spikefly" "${args[@]}" 2>/dev/null)
  two=$(mpirun -np 2 --oversubscribe --bind-to none "$spikefly" "${args[@]}" --mpi-reduce "$reduce" --mpi-schedule "$schedule" 2>/dev/null)
  threads=$("$spikefly" "${args[@]:0:${#args[@]}-1}" 2 2>/dev/null)
  w1=$(field wall_s "$one"); w2=$(field wall_s "$two"); wt=$(field wall_s "$threads")
  d1=$(str weights_digest "$one"); d2=$(str weights_digest "$two"); dt=$(str weights_digest "$threads")
  [[ "$d1" == "$d2" && "$d1" == "$dt" ]] || digests="DIFFERENT in round $k"
  ratios+=("$(awk -v a="$w1" -v b="$w2" 'BEGIN {printf "%.3f", a / b}')")
  thread_ratios+=("$(awk -v a="$w1" -v b="$wt" 'BEGIN {printf "%.3f", a / b}')")
  awk -v k="$k" -v w1="$w1" -v w2="$w2" -v wt="$wt" -v n="$episodes" 'BEGIN {
    printf "round %d: 1 rank x 1 thread %.2f s, 2 ranks x 1 thread %.2f s (%.2fx), 1 process x 2 threads %.2f s (%.2fx)\n",
           k, w1, w2, w1 / w2, wt, w1 / wt }'
done
echo "load after:  $(uptime)"
awk -v w1="$w1" -v w2="$w2" -v n="$episodes" -v b="$batch" -v reduce="$reduce $schedule" -v rounds="$rounds" \
    -v med="$(printf '%s\n' "${ratios[@]}" | median)" -v medt="$(printf '%s\n' "${thread_ratios[@]}" | median)" \
    -v bytes="$(field bytes_per_reduce "$two")" -v sent="$(field bytes_sent_per_reduce "$two")" \
    -v ms="$(field ms_per_reduce "$two")" -v wait="$(field wait_ms_per_reduce "$two")" -v xch="$(field exchange_ms_per_reduce "$two")" -v sum="$(field sum_ms_per_reduce "$two")" \
    -v d1="$(str weights_digest "$one")" -v d2="$(str weights_digest "$two")" -v dt="$(str weights_digest "$threads")" -v same="$digests" 'BEGIN {
  printf "ball %s episodes, batch %d, reduce %s, last round: 1 rank x 1 thread %.2f s (%.1f episodes/s); 2 ranks x 1 thread %.2f s (%.1f episodes/s): %.2fx\n",
         n, b, reduce, w1, n / w1, w2, n / w2, w1 / w2
  printf "median over %d round(s): 2 ranks %.2fx, 2 threads %.2fx (1 rank x 1 thread = 1)\n", rounds, med, medt
  printf "reduce per batch (2 ranks, last round): %.0f bytes received and %.0f sent per rank, %.1f ms: %.1f ms waiting for the slower rank, %.1f ms encoding, %.1f ms exchanging, %.1f ms summing\n",
         bytes, sent, ms, wait, ms - wait - xch - sum, xch, sum
  printf "weights digest: 1 rank %s, 2 ranks %s, 2 threads %s (%s)\n", d1, d2, dt, same == "ok" ? "identical in every round" : same
}'
