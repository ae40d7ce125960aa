// The event-driven window solver (network.h, AdvanceWindow): the grid
// semantics of StepNetwork, computed from event to event.
#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#if defined(__x86_64__)
#include <immintrin.h>
#endif

#include "snn/network.h"

#include "snn/kernels.h"

// The lane types below (16 floats, 8 doubles: 64 bytes) are passed and
// returned only by inline functions of this file, never across an ABI.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace spikefly::snn {
namespace {

constexpr std::int32_t kNever = std::numeric_limits<std::int32_t>::max();

// Lanes searched together; a block stops as soon as each of its lanes has
// crossed or cannot cross.
constexpr int kBlock = 16;

// For each of the m silent neurons with traces (a[j], b[j]) at the layer's
// reference step, the first k in [k_lo, k_hi] with
// (a d0^k - b d1^k) / kappa > theta, or kNever. A neuron is searched only if
// the maximum of its potential over all k >= 0 can exceed theta: for a, b > 0
// and a < 4b that maximum is (3/4) a y* with y*^3 = a / (4b), i.e.
// 27 a^4 > 256 b c^3 with c = theta * kappa; otherwise it is at most
// max(a, 0) - b. The bound is loosened by the traces' rounding so that it
// never skips a neuron the search would find. Element-wise arithmetic only,
// so every target gives the same result.
SPIKEFLY_CLONES
void FirstCrossings(const Scalar* __restrict a, const Scalar* __restrict b, std::int32_t* __restrict found, int m,
                    const double* t0, const double* t1, int k_lo, int k_hi, Scalar inv_kappa, Scalar theta,
                    Scalar c) {
  // m is a multiple of kBlock (padded with neurons that cannot cross).
  for (int j0 = 0; j0 < m; j0 += kBlock) {
    constexpr int jn = kBlock;
    const Scalar* __restrict ab = a + j0;
    const Scalar* __restrict bb = b + j0;
    std::int32_t* __restrict fb = found + j0;
    int left = 0;
    for (int j = 0; j < jn; ++j) {
      const Scalar x = ab[j], y = bb[j];
      const Scalar slack = c - Scalar(1e-5) * (std::abs(x) + std::abs(y));
      const Scalar edge = (y <= 0 ? std::max(x, Scalar(0)) : x) - y;
      const Scalar x2 = x * x;
      const bool hump = x > 0 && y > 0 && x < 4 * y && 27 * x2 * x2 > 256 * y * slack * slack * slack;
      const bool may = edge > slack || hump;
      fb[j] = may ? kNever : kNever - 1;
      left += may;
    }
    for (int k = k_lo; k <= k_hi && left > 0; ++k) {
      const auto x0 = static_cast<Scalar>(t0[k]);
      const auto x1 = static_cast<Scalar>(t1[k]);
      int hits = 0;
      for (int j = 0; j < jn; ++j) {
        const Scalar v = (ab[j] * x0 - bb[j] * x1) * inv_kappa;
        const bool hit = v > theta && fb[j] == kNever;
        fb[j] = hit ? k : fb[j];
        hits += hit;
      }
      left -= hits;
    }
    for (int j = 0; j < jn; ++j) fb[j] = fb[j] == kNever - 1 ? kNever : fb[j];
  }
}

// V of neuron i k steps after the layer's reference step, in the arithmetic
// of the search.
inline Scalar PotentialAt(const LifModel& model, const LayerState& s, int i, int k, Scalar inv_kappa) {
  const auto x0 = static_cast<Scalar>(model.Decay0Pow(k));
  const auto x1 = static_cast<Scalar>(model.Decay1Pow(k));
  return (s.u0[i] * x0 - s.u1[i] * x1) * inv_kappa;
}

// The first crossings of the layer's silent neurons at steps from..horizon,
// sorted by step (then neuron, as stepping records them).
void FindCandidates(const LifModel& model, LayerState& s, int from, int horizon) {
  const auto n_out = static_cast<std::int32_t>(s.u0.size());
  int m = 0;
  for (std::int32_t i = 0; i < n_out; ++i) {
    if (s.first_step[static_cast<std::size_t>(i)] >= 0) continue;
    s.search_u0[m] = s.u0[i];
    s.search_u1[m] = s.u1[i];
    s.search_idx[static_cast<std::size_t>(m)] = i;
    ++m;
  }
  const int searched = m;
  for (; m % kBlock != 0; ++m) {
    s.search_u0[m] = 0;
    s.search_u1[m] = 0;
  }
  const LifParams& p = model.params();
  const int k_lo = from - s.ref_step, k_hi = horizon - s.ref_step;
  FirstCrossings(s.search_u0.data(), s.search_u1.data(), s.search_k.data(), m, model.decay0_pow(),
                 model.decay1_pow(), k_lo, k_hi, static_cast<Scalar>(1.0 / model.kappa()),
                 static_cast<Scalar>(p.theta), static_cast<Scalar>(p.theta * model.kappa()));
  // Counting sort by k, stable in the neuron index.
  const int span = k_hi - k_lo + 1;
  std::fill(s.bucket.begin(), s.bucket.begin() + span + 1, 0);
  int count = 0;
  m = searched;
  for (int j = 0; j < m; ++j) {
    const std::int32_t k = s.search_k[static_cast<std::size_t>(j)];
    if (k == kNever) continue;
    ++s.bucket[static_cast<std::size_t>(k - k_lo + 1)];
    ++count;
  }
  for (int b = 1; b <= span; ++b) s.bucket[static_cast<std::size_t>(b)] += s.bucket[static_cast<std::size_t>(b - 1)];
  for (int j = 0; j < m; ++j) {
    const std::int32_t k = s.search_k[static_cast<std::size_t>(j)];
    if (k == kNever) continue;
    const auto at = static_cast<std::size_t>(s.bucket[static_cast<std::size_t>(k - k_lo)]++);
    s.cand_neuron[at] = s.search_idx[static_cast<std::size_t>(j)];
    s.cand_step[at] = s.ref_step + k;
  }
  s.cand_count = count;
  s.cand_pos = 0;
  s.cand_valid = true;
  s.cand_horizon = horizon;
}

// Brings the traces and the tested potential from ref_step to step n.
void Materialize(const LifModel& model, LayerState& s, int n) {
  if (s.ref_step == n) return;
  const int k = n - s.ref_step;
  const auto x0 = static_cast<Scalar>(model.Decay0Pow(k));
  const auto x1 = static_cast<Scalar>(model.Decay1Pow(k));
  const auto inv_kappa = static_cast<Scalar>(1.0 / model.kappa());
  s.v = (s.u0 * x0 - s.u1 * x1) * inv_kappa;
  s.u0 *= x0;
  s.u1 *= x1;
  s.ref_step = n;
}

// Fires the layer's candidates that cross at step n.
void FireAt(const LifModel& model, LayerState& s, int n) {
  const auto inv_kappa = static_cast<Scalar>(1.0 / model.kappa());
  while (s.cand_pos < s.cand_count && s.cand_step[static_cast<std::size_t>(s.cand_pos)] == n) {
    const std::int32_t i = s.cand_neuron[static_cast<std::size_t>(s.cand_pos++)];
    const int k = n - s.ref_step;
    const auto v = static_cast<double>(PotentialAt(model, s, i, k, inv_kappa));
    const auto v_prev = static_cast<double>(k == 1 ? s.v[i] : PotentialAt(model, s, i, k - 1, inv_kappa));
    detail::RecordFirstSpike(model, s, i, n, v_prev, v);
  }
}

// 16 lanes of Scalar (one AVX-512 register of floats).
typedef Scalar Lanes16 __attribute__((vector_size(16 * sizeof(Scalar))));

inline Lanes16 LoadLanes16(const Scalar* p) {
  Lanes16 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// add[0, n) = the sum of the m columns cols[k], with the bits of
// SumDrivenColumns (groups of 16 columns, each summed by SumColumns: four
// at a time as (a + b) + (c + d) added to the group's sum, the rest one by
// one; every group after the first added to the first's), computed in
// registers 64 rows at a time over all columns (no pass over `add` per
// four columns). n is a multiple of 64.
SPIKEFLY_CLONES
void SumColumnsInRegisters(Scalar* __restrict add, const Scalar* const* cols, int m, int n) {
  constexpr int kRows = 128;
  constexpr int kV = kRows / 16;
  for (int r = 0; r < n; r += kRows) {
    Lanes16 total[kV] = {};
    for (int g = 0; g < m; g += 16) {
      const int end = std::min(m, g + 16);
      Lanes16 sum[kV] = {};
      int k = g;
      for (; k + 4 <= end; k += 4) {
        const Scalar* a = cols[k] + r;
        const Scalar* b = cols[k + 1] + r;
        const Scalar* c = cols[k + 2] + r;
        const Scalar* d = cols[k + 3] + r;
        for (int v = 0; v < kV; ++v) {
          const Lanes16 q = (LoadLanes16(a + 16 * v) + LoadLanes16(b + 16 * v)) +
                            (LoadLanes16(c + 16 * v) + LoadLanes16(d + 16 * v));
          sum[v] = k == g ? q : sum[v] + q;
        }
      }
      for (; k < end; ++k)
        for (int v = 0; v < kV; ++v) sum[v] += LoadLanes16(cols[k] + r + 16 * v);
      for (int v = 0; v < kV; ++v) total[v] = g == 0 ? sum[v] : total[v] + sum[v];
    }
    std::memcpy(add + r, total, sizeof total);
  }
}

// add[0, n) = the sum of the m columns column(k) (k < m) of w, with the
// bits of summing them sixteen at a time by SumColumns, every group after
// the first added to the first's (IntegrateInputs' and SumDrivenColumns'
// arithmetic, whichever way it is computed); tmp: scratch of n.
template <class ColumnOf>
void SumInputColumns(const Weights& w, std::size_t m, ColumnOf&& column, Scalar* __restrict add,
                     Scalar* __restrict tmp, int n) {
  std::size_t k = 0;
  if (m > 0 && n % 128 == 0) {
    const Scalar* cols[256];
    k = std::min<std::size_t>(m, 256);
    for (std::size_t j = 0; j < k; ++j) cols[j] = w.col(column(j)).data();
    SumColumnsInRegisters(add, cols, static_cast<int>(k), n);
  }
  const Scalar* cols[16];
  if (m == 0) std::fill(add, add + n, Scalar{0});
  for (bool first = k == 0; k < m; first = false) {
    int g = 0;
    for (; g < 16 && k < m; ++g, ++k) cols[g] = w.col(column(k)).data();
    if (first) {
      detail::SumColumns(add, cols, g, n);
    } else {
      detail::SumColumns(tmp, cols, g, n);
      for (int i = 0; i < n; ++i) add[i] += tmp[i];
    }
  }
}

// Adds the input spikes `pre` (all on the grid, at the layer's reference
// step) to the traces. The sum of their columns is kept: a synchronous
// population fires the same set again one interspike interval later.
void IntegrateInputs(const Weights& w, LayerState& s, std::span<const Spike> pre) {
  bool same = static_cast<std::size_t>(s.n_sum_cols) == pre.size();
  for (std::size_t k = 0; same && k < pre.size(); ++k) same = s.sum_cols[k] == pre[k].neuron;
  if (!same) {
    SumInputColumns(
        w, pre.size(), [&](std::size_t k) { return pre[k].neuron; }, s.add.data(), s.v_new.data(),
        static_cast<int>(s.add.size()));
    for (std::size_t k = 0; k < pre.size(); ++k) s.sum_cols[k] = pre[k].neuron;
    s.n_sum_cols = static_cast<std::int32_t>(pre.size());
  }
  s.u0 += s.add;
  s.u1 += s.add;
}

// Four lanes of Scalar: one column of a layer of at most 4 neurons (GCC
// vector extension; each lane is the scalar expression, so the same bits).
typedef Scalar Lanes4 __attribute__((vector_size(4 * sizeof(Scalar))));

inline Lanes4 LoadLanes4(const Scalar* p) {
  Lanes4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

// The presynaptic neuron of an entry of a spike list: a Spike, or (the
// synchronous start's sorted crossings) the neuron's index itself.
inline std::int32_t NeuronOf(const Spike& sp) { return sp.neuron; }
inline std::int32_t NeuronOf(std::int32_t j) { return j; }

// Calls add(k % 4, presynaptic neuron of pre[k]) for every k in order,
// four at a time, so that four partial sums do not wait on one another.
template <class Pre, class Add>
inline void ForEachInFourLanes(std::span<const Pre> pre, Add& add) {
  const std::size_t m = pre.size();
  std::size_t k = 0;
  for (; k + 4 <= m; k += 4) {
    add(0, NeuronOf(pre[k]));
    add(1, NeuronOf(pre[k + 1]));
    add(2, NeuronOf(pre[k + 2]));
    add(3, NeuronOf(pre[k + 3]));
  }
  if (k < m) add(0, NeuronOf(pre[k]));
  if (k + 1 < m) add(1, NeuronOf(pre[k + 1]));
  if (k + 2 < m) add(2, NeuronOf(pre[k + 2]));
}

// Adds first spikes of the layer below (interpolated, each already decayed
// by its age at the end of its step). N > 0: a layer of exactly N neurons
// (unrolled; the ball's output layer has 4, its actor-only window 3).
template <int N, class Pre>
void IntegrateSpikesN(const Weights& w, const LayerState& below, LayerState& s, std::span<const Pre> pre) {
  const double* r0s = below.decay0_at.data();
  const double* r1s = below.decay1_at.data();
  if constexpr (N > 0) {
    // The sums stay in registers, four partial sums each so that the
    // additions do not wait on one another. Spike k always goes to sum
    // k % 4, so that spikes appended after these (weights 0 for these
    // outputs: the other head of a block network) leave the sums as they are.
    if (w.rows() >= 4) {
      // A column holds at least 4 rows: one vector per column (lanes >= N
      // are the rows of neurons outside the state, never read back).
      Lanes4 a0[4] = {}, a1[4] = {};
      auto add = [&](int q, std::int32_t j) {
        const Lanes4 col = LoadLanes4(w.col(j).data());
        a0[q] += static_cast<Scalar>(r0s[j]) * col;
        a1[q] += static_cast<Scalar>(r1s[j]) * col;
      };
      ForEachInFourLanes(pre, add);
      const Lanes4 s0 = (a0[0] + a0[1]) + (a0[2] + a0[3]);
      const Lanes4 s1 = (a1[0] + a1[1]) + (a1[2] + a1[3]);
      for (int i = 0; i < N; ++i) {
        s.u0[i] += s0[i];
        s.u1[i] += s1[i];
      }
      return;
    }
    Scalar a0[4][N] = {}, a1[4][N] = {};
    auto add = [&](int q, std::int32_t j) {
      const Scalar* col = w.col(j).data();
      const auto r0 = static_cast<Scalar>(r0s[j]);
      const auto r1 = static_cast<Scalar>(r1s[j]);
      for (int i = 0; i < N; ++i) {
        a0[q][i] += r0 * col[i];
        a1[q][i] += r1 * col[i];
      }
    };
    ForEachInFourLanes(pre, add);
    for (int i = 0; i < N; ++i) {
      s.u0[i] += (a0[0][i] + a0[1][i]) + (a0[2][i] + a0[3][i]);
      s.u1[i] += (a1[0][i] + a1[1][i]) + (a1[2][i] + a1[3][i]);
    }
  } else {
    const auto n_out = static_cast<int>(s.u0.size());
    Scalar* u0 = s.u0.data();
    Scalar* u1 = s.u1.data();
    for (const Pre& sp : pre) {
      const std::int32_t j = NeuronOf(sp);
      const Scalar* col = w.col(j).data();
      const auto r0 = static_cast<Scalar>(r0s[j]);
      const auto r1 = static_cast<Scalar>(r1s[j]);
      for (int i = 0; i < n_out; ++i) {
        u0[i] += r0 * col[i];
        u1[i] += r1 * col[i];
      }
    }
  }
}

template <class Pre>
void IntegrateSpikes(const Weights& w, const LayerState& below, LayerState& s, std::span<const Pre> pre) {
  switch (s.u0.size()) {
    case 1: return IntegrateSpikesN<1>(w, below, s, pre);
    case 2: return IntegrateSpikesN<2>(w, below, s, pre);
    case 3: return IntegrateSpikesN<3>(w, below, s, pre);
    case 4: return IntegrateSpikesN<4>(w, below, s, pre);
    default: return IntegrateSpikesN<0>(w, below, s, pre);
  }
}

// Next spike step (> n) of active input i, from its state at step n.
std::int32_t NextInputSpike(const LifModel& model, const InputState& in, std::int32_t i, int n) {
  const auto u = static_cast<std::size_t>(i);
  if (n < 0) return 0;  // at rest under the stimulus: fires at step 0
  if (in.train_start[u] >= 0) return in.train_start[u] + model.isi_steps();
  const LifParams& p = model.params();
  double v = in.v[i];
  int step = n;
  do {
    ++step;
    v = p.i_dc + (v - p.i_dc) * model.dc_decay();
  } while (!(v > p.theta));
  return step;
}

// The DC state of the active inputs at step n, as stepping leaves it.
void MaterializeInputs(const LifModel& model, InputState& in, int n) {
  const LifParams& p = model.params();
  for (const std::int32_t i : in.active) {
    const auto u = static_cast<std::size_t>(i);
    if (in.since[u] >= n) continue;
    if (in.train_start[u] >= 0) {
      in.v[i] = model.DcAfterSpike(n - in.train_start[u]);
    } else {
      double v = in.v[i];
      for (int k = in.since[u]; k < n; ++k) v = p.i_dc + (v - p.i_dc) * model.dc_decay();
      in.v[i] = v;
    }
    in.since[u] = n;
  }
}

// The neurons of the first layer are sorted in four quarters, so that the
// counting sort's increments run four independent chains.
constexpr int kQuarters = 4;
inline int QuarterStart(int q, int m) { return q * m / kQuarters; }

// For each of the m summed weights w, the first step n in [1, n_hi] with
// w * r[n] > theta, or kNever: the first layer's crossings under one regular
// train (r = LifModel::train_response). With rmax its running maximum,
// w * rmax[n] (rounded as the products are) is non-decreasing in n and
// first exceeds theta exactly where w * r[n] first does, so the crossing is
// 1 + the number of steps with w * rmax[n] <= theta: counted for all
// neurons at once over a short range (vectorised, no branch), found by
// bisection over a long one.
SPIKEFLY_CLONES
void FirstTrainCrossings(const Scalar* __restrict w, std::int32_t* __restrict found, int m, const double* rmax,
                         int n_hi, Scalar theta) {
  if (n_hi <= 64) {
    for (int j = 0; j < m; ++j) found[j] = 1;
    for (int n = 1; n <= n_hi; ++n) {
      const auto x = static_cast<Scalar>(rmax[n]);
      for (int j = 0; j < m; ++j) found[j] += w[j] * x <= theta ? 1 : 0;
    }
  } else {
    for (int j = 0; j < m; ++j) {
      int lo = 1, len = n_hi;
      while (len > 0) {
        const int half = len / 2;
        if (w[j] * static_cast<Scalar>(rmax[lo + half]) <= theta) {
          lo += half + 1;
          len -= half + 1;
        } else {
          len = half;
        }
      }
      found[j] = lo;
    }
  }
  for (int j = 0; j < m; ++j) found[j] = found[j] > n_hi ? kNever : found[j];
}

#if !defined(SPIKEFLY_NO_TARGET_CLONES) && !defined(SPIKEFLY_SNN_DOUBLE) && defined(__x86_64__)
#define SPIKEFLY_TRAIN_SEARCH_AVX512 1
// Per lane the count of steps n in [1, 31] with w * x[n] <= theta, by a
// branch-free binary search over the 32-step table held in (t_lo, t_hi)
// (vpermt2ps; x non-decreasing, so the predicate is monotone in n).
[[gnu::target("avx512f")]] inline __m512i StepsBelowThreshold512(__m512 wv, __m512 t_lo, __m512 t_hi, __m512 th) {
  __m512i p = _mm512_setzero_si512();
  for (int step = 16; step >= 1; step /= 2) {
    const __m512i idx = _mm512_add_epi32(p, _mm512_set1_epi32(step));
    const __m512 xv = _mm512_permutex2var_ps(t_lo, idx, t_hi);
    const __mmask16 le = _mm512_cmp_ps_mask(_mm512_mul_ps(wv, xv), th, _CMP_LE_OQ);
    p = _mm512_mask_mov_epi32(p, le, idx);
  }
  return p;
}

// FirstTrainCrossings for n_hi <= 31 with AVX-512: per lane a branch-free
// binary search for the count of steps n in [1, 31] with w * x[n] <= theta
// (x: rmax in float, padded past n_hi with x[n_hi]; non-decreasing, so the
// predicate is monotone in n), the table of 32 steps held in two registers
// (vpermt2ps). The same products and comparisons as the count, hence the
// same crossings on every machine.
[[gnu::target("avx512f")]]
void FirstTrainCrossings512(const float* __restrict w, std::int32_t* __restrict found, int m, const float* x32,
                            int n_hi, float theta) {
  const __m512 t_lo = _mm512_loadu_ps(x32);
  const __m512 t_hi = _mm512_loadu_ps(x32 + 16);
  const __m512 th = _mm512_set1_ps(theta);
  const __m512i never = _mm512_set1_epi32(kNever);
  const __m512i limit = _mm512_set1_epi32(n_hi);
  const __m512i one = _mm512_set1_epi32(1);
  for (int j = 0; j < m; j += 16) {
    const int left = m - j;
    const __mmask16 lanes = left >= 16 ? __mmask16(0xffff) : static_cast<__mmask16>((1u << left) - 1u);
    const __m512 wv = _mm512_maskz_loadu_ps(lanes, w + j);
    const __m512i p = StepsBelowThreshold512(wv, t_lo, t_hi, th);
    // found = p + 1, kNever past n_hi.
    const __m512i f = _mm512_add_epi32(p, one);
    const __m512i out = _mm512_mask_mov_epi32(f, _mm512_cmpgt_epi32_mask(f, limit), never);
    _mm512_mask_storeu_epi32(found + j, lanes, out);
  }
}

bool HasAvx512() {
  static const bool has = __builtin_cpu_supports("avx512f");
  return has;
}
#endif

// FirstTrainCrossings, by the vectorised search when this CPU has it.
void TrainCrossings(const Scalar* w, std::int32_t* found, int m, const double* rmax, int n_hi, Scalar theta) {
#ifdef SPIKEFLY_TRAIN_SEARCH_AVX512
  if (n_hi <= 31 && HasAvx512()) {
    float x32[32];
    for (int n = 0; n < 32; ++n) x32[n] = static_cast<float>(rmax[std::min(n, n_hi)]);
    FirstTrainCrossings512(w, found, m, x32, n_hi, theta);
    return;
  }
#endif
  FirstTrainCrossings(w, found, m, rmax, n_hi, theta);
}

// The neurons that cross (found[i] <= last_step) in order of step, then
// index (stepping's order): a counting sort into order[0 .. n0), the others
// after them. On return pos[k] (k = 0 .. last_step) is the end of step k's
// neurons in `order` (pos[0] = 0: nothing crosses at step 0). pos holds
// 4 (last_step + 2) entries. Branch-free: the neurons that do not cross
// form a last group (step last_step + 1); the histogram and the scatter run
// over the four quarters of the neurons interleaved, so that their
// increments form four independent chains.
void SortCrossings(const std::int32_t* __restrict found, int n0, int last_step, std::int32_t* __restrict pos,
                   std::int32_t* __restrict order) {
  const int never = last_step + 1, stride = last_step + 2;
  std::int32_t* p0 = pos;
  std::int32_t* p1 = pos + stride;
  std::int32_t* p2 = pos + 2 * stride;
  std::int32_t* p3 = pos + 3 * stride;
  const int b1 = QuarterStart(1, n0), b2 = QuarterStart(2, n0), b3 = QuarterStart(3, n0);
  const int len = b1;  // the shortest quarter (q * n0 / 4 rounds down)
  auto step_of = [&](int i) { return std::min(found[i], never); };
  std::fill(pos, pos + kQuarters * stride, 0);
  for (int t = 0; t < len; ++t) {
    ++p0[step_of(t)];
    ++p1[step_of(b1 + t)];
    ++p2[step_of(b2 + t)];
    ++p3[step_of(b3 + t)];
  }
  if (b1 + len < b2) ++p1[step_of(b1 + len)];
  if (b2 + len < b3) ++p2[step_of(b2 + len)];
  if (b3 + len < n0) ++p3[step_of(b3 + len)];
  // Starts: step k's neurons of quarter q follow every neuron of an earlier
  // step and those of quarters q' < q of step k.
  for (int k = 1, acc = 0; k <= never; ++k) {
    for (int q = 0; q < kQuarters; ++q) {
      const std::int32_t c = pos[q * stride + k];
      pos[q * stride + k] = acc;
      acc += c;
    }
  }
  for (int t = 0; t < len; ++t) {
    order[p0[step_of(t)]++] = t;
    order[p1[step_of(b1 + t)]++] = b1 + t;
    order[p2[step_of(b2 + t)]++] = b2 + t;
    order[p3[step_of(b3 + t)]++] = b3 + t;
  }
  if (b1 + len < b2) order[p1[step_of(b1 + len)]++] = b1 + len;
  if (b2 + len < b3) order[p2[step_of(b2 + len)]++] = b2 + len;
  if (b3 + len < n0) order[p3[step_of(b3 + len)]++] = b3 + len;
  // End of step k = the end of its last quarter's neurons.
  pos[0] = 0;
  for (int k = 1; k <= last_step; ++k) pos[k] = p3[k];
}

// The records of first-layer neurons crossing at steps found[i] (kNever: not
// in range) under V_i(n) = w_i r[n]: interpolated time, potentials around
// the crossing, trace factors at the end of the step (SubstepDecay0's
// polynomial, valid when dt / tau0 < 0.02). Written for every neuron (a
// silent neuron's entries are never read), so the arithmetic is one fused,
// vectorised pass (element-wise: every target gives the same bits).
SPIKEFLY_CLONES
void TrainCrossingRecordsLoop(const Scalar* __restrict w, const std::int32_t* __restrict found,
                              const double* __restrict r, double theta, double dt, double tau0, int n,
                              double* __restrict first_ms, double* __restrict v_before, double* __restrict v_at,
                              double* __restrict decay0_at, double* __restrict decay1_at,
                              Scalar* __restrict decay0_s, Scalar* __restrict decay1_s, int k_max) {
  constexpr double kInv[] = {0.0, 1.0, 1.0 / 2, 1.0 / 3, 1.0 / 4, 1.0 / 5, 1.0 / 6, 1.0 / 7};
  for (int i = 0; i < n; ++i) {
    // found[i] >= 1; kNever (no crossing) becomes k_max, a valid index (a min, not a select: vectorises).
    const int f = found[i];
    const int k = f < k_max ? f : k_max;
    const auto wi = static_cast<double>(w[i]);
    const double vb = wi * r[k - 1], va = wi * r[k];
    const double step = k;
    const double t = ((step - 1.0) + (theta - vb) / (va - vb)) * dt;
    const double x = (step * dt - t) / tau0;
    // 1 - x/1 (1 - x/2 (... (1 - x/7))), unrolled so that the loop vectorises.
    double e = 1.0 - x * kInv[7];
    e = 1.0 - x * kInv[6] * e;
    e = 1.0 - x * kInv[5] * e;
    e = 1.0 - x * kInv[4] * e;
    e = 1.0 - x * kInv[3] * e;
    e = 1.0 - x * kInv[2] * e;
    e = 1.0 - x * kInv[1] * e;
    v_before[i] = vb;
    v_at[i] = va;
    first_ms[i] = t;
    const double e4 = (e * e) * (e * e);
    decay0_at[i] = e;
    decay1_at[i] = e4;
    decay0_s[i] = static_cast<Scalar>(e);
    decay1_s[i] = static_cast<Scalar>(e4);
  }
}

void TrainCrossingRecords(const Vector& w, const std::int32_t* found, const double* r, const LifParams& p,
                          int last_step, LayerState& s) {
  TrainCrossingRecordsLoop(w.data(), found, r, p.theta, p.dt_ms, p.tau0_ms, static_cast<int>(w.size()),
                           s.first_ms.data(), s.v_before.data(), s.v_at.data(), s.decay0_at.data(),
                           s.decay1_at.data(), s.search_u0.data(), s.search_u1.data(), std::max(last_step, 1));
}

// Sums the columns of the driven inputs into the first layer's `add` (in
// IntegrateInputs' order and arithmetic) and keeps them as its cached set.
void SumDrivenColumns(const Weights& w, LayerState& s, std::span<const std::int32_t> driven) {
  SumInputColumns(
      w, driven.size(), [&](std::size_t k) { return driven[k]; }, s.add.data(), s.v_new.data(),
      static_cast<int>(s.add.size()));
  std::copy(driven.begin(), driven.end(), s.sum_cols.begin());
  s.n_sum_cols = static_cast<std::int32_t>(driven.size());
}

// Step n of a layer above the first as StepLayer computes it (decay, test,
// first spikes), then the presynaptic first spikes `pre` of step n enter its
// traces with their trace factors.
template <class Pre>
void StepAbove(const LifModel& model, const Weights& w, const LayerState& below, LayerState& s, int n,
               std::span<const Pre> pre) {
  const auto n_out = static_cast<std::int32_t>(s.u0.size());
  if (s.n_fired == n_out) return;
  const LifParams& p = model.params();
  const auto d0 = static_cast<Scalar>(model.decay0());
  const auto d1 = static_cast<Scalar>(model.decay1());
  const auto inv_kappa = static_cast<Scalar>(1.0 / model.kappa());
  const auto theta = static_cast<Scalar>(p.theta);
  for (std::int32_t i = 0; i < n_out; ++i) {
    s.u0[i] *= d0;
    s.u1[i] *= d1;
    const Scalar v_new = (s.u0[i] - s.u1[i]) * inv_kappa;
    if (s.silent[i] != Scalar{0} && v_new > theta) {
      detail::RecordFirstSpike(model, s, i, n, static_cast<double>(s.v[i]), static_cast<double>(v_new));
    }
    s.v[i] = v_new;
  }
  IntegrateSpikes(w, below, s, pre);
}

// The synchronous start's steps 0, 1, ... of a second and last layer of at
// most 4 neurons whose weights have at least 4 rows (the ball's output
// layer): StepAbove on the first layer's crossings of each step
// (order[pos[n - 1] .. pos[n])), with the traces held in registers (the
// same arithmetic lane by lane, so the same bits). Returns the step it
// stopped after (last_step or the first at which `stop` holds).
int StepSmallLayerOnCrossings(const LifModel& model, const Weights& w, const LayerState& l0, NetworkState& s,
                              const std::int32_t* order, const std::int32_t* pos, int last_step,
                              const WindowStop& stop) {
  LayerState& l1 = s.layers[1];
  const auto n1 = static_cast<std::int32_t>(l1.u0.size());
  const LifParams& p = model.params();
  const auto d0 = static_cast<Scalar>(model.decay0());
  const auto d1 = static_cast<Scalar>(model.decay1());
  const auto inv_kappa = static_cast<Scalar>(1.0 / model.kappa());
  const auto theta = static_cast<Scalar>(p.theta);
  // The trace factors in Scalar (the synchronous start's records keep them
  // in search_u0/u1: the same values IntegrateSpikesN converts).
  const Scalar* r0s = l0.search_u0.data();
  const Scalar* r1s = l0.search_u1.data();
  Lanes4 u0 = {}, u1 = {}, v = {};
  for (std::int32_t i = 0; i < n1; ++i) {
    u0[i] = l1.u0[i];
    u1[i] = l1.u1[i];
    v[i] = l1.v[i];
  }
  bool frozen = l1.n_fired == n1;
  int n = 0;
  for (;; ++n) {
    bool fired = false;
    if (!frozen) {
      u0 *= d0;
      u1 *= d1;
      const Lanes4 v_new = (u0 - u1) * inv_kappa;
      for (std::int32_t i = 0; i < n1; ++i) {
        if (l1.silent[i] != Scalar{0} && v_new[i] > theta) {
          detail::RecordFirstSpike(model, l1, i, n, static_cast<double>(v[i]), static_cast<double>(v_new[i]));
          fired = true;
        }
      }
      v = v_new;
      // IntegrateSpikesN's sums: crossing k of the step goes to sum k % 4.
      Lanes4 a0[4] = {}, a1[4] = {};
      auto add = [&](int q, std::int32_t j) {
        const Lanes4 col = LoadLanes4(w.col(j).data());
        a0[q] += r0s[j] * col;
        a1[q] += r1s[j] * col;
      };
      const std::int32_t* k = order + (n > 0 ? pos[n - 1] : 0);
      const std::int32_t* end = order + pos[n];
      for (; k + 4 <= end; k += 4) {
        add(0, k[0]);
        add(1, k[1]);
        add(2, k[2]);
        add(3, k[3]);
      }
      if (k < end) add(0, k[0]);
      if (k + 1 < end) add(1, k[1]);
      if (k + 2 < end) add(2, k[2]);
      u0 += (a0[0] + a0[1]) + (a0[2] + a0[3]);
      u1 += (a1[0] + a1[1]) + (a1[2] + a1[3]);
      frozen = l1.n_fired == n1;
    }
    if (n == last_step || (fired && StopHolds(s, stop))) break;
  }
  for (std::int32_t i = 0; i < n1; ++i) {
    l1.u0[i] = u0[i];
    l1.u1[i] = u1[i];
    l1.v[i] = v[i];
  }
  return n;
}

// The synchronous start's steps 0, 1, ... of the layers above the first:
// StepAbove on the first layer's crossings of each step
// (order[pos[n - 1] .. pos[n])), then on the spikes of the layer below.
// Returns the step it stopped after (last_step or the first at which
// `stop` holds).
int StepAboveOnCrossings(const LifModel& model, const Network& net, NetworkState& s, const std::int32_t* order,
                         const std::int32_t* pos, int last_step, const WindowStop& stop) {
  const std::size_t n_layers = net.layers.size();
  const LayerState& l0 = s.layers[0];
  LayerState& l1 = s.layers[1];
  for (int n = 0;; ++n) {
    const std::int32_t* from = order + (n > 0 ? pos[n - 1] : 0);
    const std::size_t mark1 = l1.spikes.size();
    StepAbove(model, net.layers[1], l0, l1, n,
              std::span<const std::int32_t>(from, static_cast<std::size_t>(order + pos[n] - from)));
    std::span<const Spike> pre(l1.spikes.data() + mark1, l1.spikes.size() - mark1);
    for (std::size_t l = 2; l < n_layers; ++l) {
      LayerState& layer = s.layers[l];
      const std::size_t mark = layer.spikes.size();
      StepAbove(model, net.layers[l], s.layers[l - 1], layer, n, pre);
      pre = std::span<const Spike>(layer.spikes.data() + mark, layer.spikes.size() - mark);
    }
    if (n == last_step || StopHolds(s, stop)) return n;
  }
}

// A fresh window whose driven inputs all fire one regular train from step 0
// (nothing switched since): neuron i of the first layer then sees
// V_i(n) = W_i R(n), W_i the sum of its weights from the driven inputs and R
// the response to one train (LifModel::TrainResponse), so its first crossing
// and interpolated time need no stepping. The layers above are stepped on
// those first spikes (cheap: they are small). Same grid semantics and the
// same state afterwards (records, traces, inputs) as stepping.
int RunSynchronousStart(const LifModel& model, const Network& net, NetworkState& s, int last_step,
                        const WindowStop& stop) {
  const LifParams& p = model.params();
  InputState& in = s.input;
  LayerState& l0 = s.layers[0];
  const auto n0 = static_cast<int>(l0.u0.size());
  SumDrivenColumns(net.layers[0], l0, in.active);

  // Every neuron's crossing up to last_step, then the records of those that cross.
  const double* r = model.train_response();
  const double dt = p.dt_ms;
  std::int32_t* found = l0.search_k.data();
  std::int32_t* pos = l0.bucket.data();
  TrainCrossings(l0.add.data(), found, n0, model.train_response_max(), last_step, static_cast<Scalar>(p.theta));
  if (dt / p.tau0_ms < 0.02) {
    TrainCrossingRecords(l0.add, found, r, p, last_step, l0);
  } else {
    for (int i = 0; i < n0; ++i) {
      const std::int32_t k = found[i];
      if (k == kNever) continue;
      const auto wi = static_cast<double>(l0.add[i]);
      const double v_prev = wi * r[k - 1], v = wi * r[k];
      const double t_ms = (k - 1 + (p.theta - v_prev) / (v - v_prev)) * dt;
      l0.first_ms[i] = t_ms;
      l0.v_before[i] = v_prev;
      l0.v_at[i] = v;
      l0.decay0_at[i] = model.SubstepDecay0(k * dt - t_ms);
      l0.decay1_at[i] = LifModel::SubstepDecay1From0(l0.decay0_at[i]);
      l0.search_u0[i] = static_cast<Scalar>(l0.decay0_at[i]);
      l0.search_u1[i] = static_cast<Scalar>(l0.decay1_at[i]);
    }
  }
  std::int32_t* order = l0.cand_neuron.data();
  SortCrossings(found, n0, last_step, pos, order);

  // Step by step: the layers above are stepped on the first layer's
  // crossings of step n (order[pos[n - 1] .. pos[n])); the first layer's
  // spikes are recorded up to the stop step afterwards (one layer: each
  // step, for the stop rule).
  const std::size_t n_layers = net.layers.size();
  std::int32_t* first_step = l0.first_step.data();
  Scalar* silent = l0.silent.data();
  const double* first_ms = l0.first_ms.data();
  std::vector<Spike>& out = l0.spikes;
  assert(out.empty() && out.capacity() >= static_cast<std::size_t>(n0));
  int n = 0;
  if (n_layers == 1) {
    for (;; ++n) {
      for (std::int32_t q = n > 0 ? pos[n - 1] : 0; q < pos[n]; ++q) {
        const std::int32_t i = order[q];
        first_step[i] = n;
        silent[i] = 0;
        out.push_back({i, n, first_ms[i]});
      }
      l0.n_fired = static_cast<std::int32_t>(out.size());
      if (n == last_step || StopHolds(s, stop)) break;
    }
  } else {
    if (n_layers == 2 && s.layers[1].u0.size() <= 4 && net.layers[1].rows() >= 4) {
      n = StepSmallLayerOnCrossings(model, net.layers[1], l0, s, order, pos, last_step, stop);
    } else {
      n = StepAboveOnCrossings(model, net, s, order, pos, last_step, stop);
    }
    // The first layer's spikes up to step n: flags of every neuron in one
    // vectorised pass, the list in crossing order.
    for (int i = 0; i < n0; ++i) {
      const bool fired = found[i] <= n;  // kNever > n
      first_step[i] = fired ? found[i] : -1;
      silent[i] = fired ? Scalar{0} : Scalar{1};
    }
    const auto count = static_cast<std::size_t>(pos[n]);
    out.resize(count);
    Spike* sp = out.data();
    for (std::size_t q = 0; q < count; ++q) {
      const std::int32_t i = order[q];
      sp[q] = {i, found[i], first_ms[i]};
    }
    l0.n_fired = static_cast<std::int32_t>(count);
  }

  // The state after step n, as stepping leaves it. A layer whose neurons
  // have all fired stopped at the step of its last spike.
  const int end0 = l0.n_fired == n0 ? l0.spikes.back().step : n;
  l0.u0 = l0.add * static_cast<Scalar>(model.TrainTrace0(end0));
  l0.u1 = l0.add * static_cast<Scalar>(model.TrainTrace1(end0));
  l0.v = l0.add * static_cast<Scalar>(model.TrainResponse(end0));
  const int isi = model.isi_steps();
  for (int k = 0; k <= n; k += isi)
    for (const std::int32_t j : in.active) in.spikes.push_back({j, k, k * dt});
  const int last_fire = (n / isi) * isi;
  for (const std::int32_t j : in.active) {
    const auto u = static_cast<std::size_t>(j);
    in.v[j] = model.DcAfterSpike(n - last_fire);
    in.since[u] = n;
    in.train_start[u] = last_fire;
  }
  s.step = n;
  return n + 1;
}

// Layers above the first are stepped every step (StepAbove, as the
// synchronous start steps them) when they and every layer above them have
// at most this many neurons: a few neurons cost less to step than to search,
// and their traces then decay the same way whatever the other layers' events
// (a block network's head simulated alone gives the same bits).
constexpr std::size_t kSteppedLayerMax = 64;

std::size_t SteppedFrom(const NetworkState& s) {
  std::size_t from = s.layers.size();
  while (from > 1 && static_cast<std::size_t>(s.layers[from - 1].u0.size()) <= kSteppedLayerMax) --from;
  return from;
}

int RunEventDriven(const LifModel& model, const Network& net, NetworkState& s, int last_step,
                   const WindowStop& stop) {
  if (s.step == -1 && s.input.synchronous) return RunSynchronousStart(model, net, s, last_step, stop);
  const LifParams& p = model.params();
  const int start = s.step;
  InputState& in = s.input;
  std::int32_t next_in = kNever;
  for (const std::int32_t i : in.active) {
    const std::int32_t f = NextInputSpike(model, in, i, start);
    in.next_fire[static_cast<std::size_t>(i)] = f;
    next_in = std::min(next_in, f);
  }
  for (LayerState& l : s.layers) {
    l.ref_step = start;
    l.cand_valid = false;
    l.frozen = l.n_fired == static_cast<std::int32_t>(l.u0.size());
  }
  const std::size_t n_layers = net.layers.size();
  const std::size_t stepped_from = SteppedFrom(s);
  int n = start;
  while (n < last_step) {
    // The next step at which something happens: an input spike, a crossing;
    // every step while a stepped layer is still silent somewhere.
    int m = std::min(next_in, last_step);
    bool stepping = false;
    for (std::size_t l = 0; l < n_layers; ++l) {
      LayerState& layer = s.layers[l];
      if (layer.frozen) continue;
      if (l >= stepped_from) {
        stepping = true;
        continue;
      }
      if (!layer.cand_valid || layer.cand_horizon < m) FindCandidates(model, layer, n + 1, m);
      if (layer.cand_pos < layer.cand_count) m = std::min(m, layer.cand_step[static_cast<std::size_t>(layer.cand_pos)]);
    }
    n = stepping ? n + 1 : m;

    // Step n: inputs fire, then each layer tests (fires) and integrates the
    // spikes of the layer below emitted at this step.
    std::size_t mark = in.spikes.size();
    if (next_in == n) {
      next_in = kNever;
      for (const std::int32_t i : in.active) {
        const auto u = static_cast<std::size_t>(i);
        if (in.next_fire[u] == n) {
          in.spikes.push_back({i, n, n * p.dt_ms});
          in.train_start[u] = n;
          in.since[u] = n;
          in.v[i] = p.v_reset;
          in.next_fire[u] = n + model.isi_steps();
        }
        next_in = std::min(next_in, in.next_fire[u]);
      }
    }
    std::span<const Spike> pre(in.spikes.data() + mark, in.spikes.size() - mark);
    for (std::size_t l = 0; l < n_layers; ++l) {
      LayerState& layer = s.layers[l];
      if (layer.frozen) {
        pre = {};
        continue;
      }
      mark = layer.spikes.size();
      if (l >= stepped_from) {
        StepAbove(model, net.layers[l], s.layers[l - 1], layer, n, pre);
        layer.ref_step = n;
        layer.frozen = layer.n_fired == static_cast<std::int32_t>(layer.u0.size());
        pre = std::span<const Spike>(layer.spikes.data() + mark, layer.spikes.size() - mark);
        continue;
      }
      FireAt(model, layer, n);
      const bool done = layer.n_fired == static_cast<std::int32_t>(layer.u0.size());
      if (!pre.empty() || done) {
        Materialize(model, layer, n);
        if (l == 0) {
          if (!pre.empty()) IntegrateInputs(net.layers[0], layer, pre);
        } else {
          IntegrateSpikes(net.layers[l], s.layers[l - 1], layer, pre);
        }
        layer.cand_valid = false;
        layer.frozen = done;
      }
      pre = std::span<const Spike>(layer.spikes.data() + mark, layer.spikes.size() - mark);
    }
    if (StopHolds(s, stop)) break;
  }
  for (LayerState& l : s.layers)
    if (!l.frozen) Materialize(model, l, n);
  MaterializeInputs(model, in, n);
  s.step = n;
  return n - start;
}

// FirstOutputSpikeSynchronous (network.h): the greedy decision of a
// synchronous start, without the state of the window.

// Output layers of at most this many neurons (one 4-lane column each).
constexpr int kDecisionLanes = 4;
// Interleaved copies of the per-step sums, so that consecutive crossings of
// one step do not wait on one another's store.
constexpr int kDecisionCopies = 4;

// Eight lanes of Scalar: an output layer's u0 (lanes 0-3) and u1 (4-7).
typedef Scalar Lanes8 __attribute__((vector_size(8 * sizeof(Scalar))));

// Entries of the scratch that take the neurons that do not cross: never
// read (so never cleared), spread so that their additions form no chain.
constexpr int kDumpEntries = 64;

// The trace factor exp(-(k dt - t) / tau0) and its fourth power of a
// first-layer neuron with summed weight w crossing at step k, given
// rb = r[k - 1] and ra = r[k] (V(n) = w r[n]), in Scalar: x = (1 - f) dt /
// tau0 with f the crossing fraction, exp(-x) by its Taylor polynomial
// (x < 0.02: to x^4 in float, below its rounding; to x^7 in double, as
// SubstepDecay0). T is Scalar or a vector of Scalar: the same operations,
// so the same bits (contracted alike).
template <class T>
inline void TraceFactors(T w, T rb, T ra, Scalar theta, Scalar x_scale, T& e0, T& e1) {
  constexpr int kTerms = sizeof(Scalar) == sizeof(float) ? 4 : 7;
  constexpr Scalar kInv[] = {0, 1, Scalar(1) / 2, Scalar(1) / 3, Scalar(1) / 4,
                             Scalar(1) / 5, Scalar(1) / 6, Scalar(1) / 7};
  const T vb = w * rb, va = w * ra;
  const T x = (Scalar(1) - (theta - vb) / (va - vb)) * x_scale;
  T e = Scalar(1) - x * kInv[kTerms];
  for (int j = kTerms - 1; j >= 1; --j) e = Scalar(1) - x * kInv[j] * e;
  e0 = e;
  e1 = (e * e) * (e * e);
}

// Each neuron's entry of the per-step sums (AccumulateCrossings): copy
// i % 4, row f if f < rows, else one of the dump entries after the rows.
inline std::int32_t SumEntry(std::int32_t i, std::int32_t f, int rows) {
  return f < rows ? (i & (kDecisionCopies - 1)) * rows + f
                  : kDecisionCopies * rows + (i & (kDumpEntries - 1));
}

// TraceFactors and SumEntry of the first layer's neurons crossing at steps
// found[i] (kNever: not by k_max; their factors are never read). Written
// for every neuron, so the loop vectorises.
SPIKEFLY_CLONES
void CrossingFactors(const Scalar* __restrict w, const std::int32_t* __restrict found, const Scalar* __restrict r,
                     int n, int k_max, Scalar theta, Scalar x_scale, Scalar* __restrict e0s, Scalar* __restrict e1s,
                     std::int32_t* __restrict entry, int rows) {
  for (int i = 0; i < n; ++i) {
    const int f = found[i];
    const int k = f < k_max ? f : k_max;
    TraceFactors(w[i], r[k - 1], r[k], theta, x_scale, e0s[i], e1s[i]);
    entry[i] = SumEntry(i, f, rows);
  }
}

#ifdef SPIKEFLY_TRAIN_SEARCH_AVX512
typedef float Float16 __attribute__((vector_size(64)));

// FirstTrainCrossings512 and CrossingFactors in one pass (n_hi <= 31): the
// crossing search in registers, r[k - 1] and r[k] read from the 32-entry
// table r32 (r padded with its last entry) in two registers, the factors
// by TraceFactors on 16 lanes. The same crossings, factors and entries
// (bit for bit) as TrainCrossings and CrossingFactors.
[[gnu::target("avx512f")]]
void CrossingsAndFactors512(const float* __restrict w, std::int32_t* __restrict found, float* __restrict e0s,
                            float* __restrict e1s, std::int32_t* __restrict entry, int m, const float* x32,
                            const float* r32, int n_hi, int k_max, float theta, float x_scale, int rows) {
  const __m512 t_lo = _mm512_loadu_ps(x32);
  const __m512 t_hi = _mm512_loadu_ps(x32 + 16);
  const __m512 r_lo = _mm512_loadu_ps(r32);
  const __m512 r_hi = _mm512_loadu_ps(r32 + 16);
  const __m512 th = _mm512_set1_ps(theta);
  const __m512i never = _mm512_set1_epi32(kNever);
  const __m512i limit = _mm512_set1_epi32(n_hi);
  const __m512i kmax = _mm512_set1_epi32(k_max);
  const __m512i one = _mm512_set1_epi32(1);
  const __m512i rows_v = _mm512_set1_epi32(rows);
  const __m512i copy_mask = _mm512_set1_epi32(kDecisionCopies - 1);
  const __m512i dump_mask = _mm512_set1_epi32(kDumpEntries - 1);
  const __m512i dump = _mm512_set1_epi32(kDecisionCopies * rows);
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  for (int j = 0; j < m; j += 16) {
    const int left = m - j;
    const __mmask16 lanes = left >= 16 ? __mmask16(0xffff) : static_cast<__mmask16>((1u << left) - 1u);
    const __m512 wv = _mm512_maskz_loadu_ps(lanes, w + j);
    const __m512i p = StepsBelowThreshold512(wv, t_lo, t_hi, th);
    const __m512i f = _mm512_add_epi32(p, one);  // <= 32
    const __mmask16 crossed = _mm512_cmple_epi32_mask(f, limit);
    _mm512_mask_storeu_epi32(found + j, lanes, _mm512_mask_mov_epi32(never, crossed, f));
    // k = found < k_max ? found : k_max (found = kNever past n_hi).
    const __m512i k = _mm512_mask_mov_epi32(kmax, crossed & _mm512_cmplt_epi32_mask(f, kmax), f);
    const __m512 rb = _mm512_permutex2var_ps(r_lo, _mm512_sub_epi32(k, one), r_hi);
    const __m512 ra = _mm512_permutex2var_ps(r_lo, k, r_hi);
    Float16 e0, e1;
    TraceFactors(reinterpret_cast<Float16>(wv), reinterpret_cast<Float16>(rb), reinterpret_cast<Float16>(ra), theta,
                 x_scale, e0, e1);
    _mm512_mask_storeu_ps(e0s + j, lanes, reinterpret_cast<__m512>(e0));
    _mm512_mask_storeu_ps(e1s + j, lanes, reinterpret_cast<__m512>(e1));
    // SumEntry: found < rows (rows = n_hi + 1: exactly the crossed lanes).
    const __m512i i = _mm512_add_epi32(_mm512_set1_epi32(j), lane);
    const __m512i in_row = _mm512_add_epi32(_mm512_mullo_epi32(_mm512_and_si512(i, copy_mask), rows_v), f);
    const __m512i in_dump = _mm512_add_epi32(dump, _mm512_and_si512(i, dump_mask));
    _mm512_mask_storeu_epi32(entry + j, lanes, _mm512_mask_mov_epi32(in_dump, crossed, in_row));
  }
}
#endif

}  // namespace

namespace detail {

void DecisionCrossings(const Scalar* w, std::int32_t* found, Scalar* e0s, Scalar* e1s, std::int32_t* entry, int m,
                       const double* rmax, const double* r, int n_hi, Scalar theta, Scalar x_scale, bool vectorised,
                       DecisionScratch& tables) {
  const int k_max = std::max(n_hi, 1);
#ifdef SPIKEFLY_TRAIN_SEARCH_AVX512
  if (vectorised && n_hi <= 31 && HasAvx512()) {
    if (tables.tables_rmax != rmax || tables.tables_n_hi != n_hi) {
      for (int n = 0; n < 32; ++n) {
        tables.tables_x32[n] = static_cast<float>(rmax[std::min(n, n_hi)]);
        tables.tables_r32[n] = static_cast<float>(r[std::min(n, k_max)]);
      }
      tables.tables_rmax = rmax;
      tables.tables_n_hi = n_hi;
    }
    CrossingsAndFactors512(w, found, e0s, e1s, entry, m, tables.tables_x32, tables.tables_r32, n_hi, k_max, theta,
                           x_scale, n_hi + 1);
    return;
  }
#endif
  (void)vectorised;
  TrainCrossings(w, found, m, rmax, n_hi, theta);
  Scalar* r_scalar = tables.response.data();
  assert(tables.response.size() > static_cast<std::size_t>(k_max));
  for (int k = 0; k <= k_max; ++k) r_scalar[k] = static_cast<Scalar>(r[k]);
  CrossingFactors(w, found, r_scalar, m, k_max, theta, x_scale, e0s, e1s, entry, n_hi + 1);
}

}  // namespace detail

namespace {

#if defined(__AVX__) && !defined(SPIKEFLY_SNN_DOUBLE)
// (e0 x4, e1 x4) and column j in both halves: three broadcasts from memory.
inline Lanes8 FactorLanes(const float* e0, const float* e1) {
  return reinterpret_cast<Lanes8>(_mm256_set_m128(_mm_broadcast_ss(e1), _mm_broadcast_ss(e0)));
}
inline Lanes8 ColumnLanes(const float* c) {
  return reinterpret_cast<Lanes8>(_mm256_broadcast_ps(reinterpret_cast<const __m128*>(c)));
}
#else
inline Lanes8 FactorLanes(const Scalar* e0, const Scalar* e1) {
  return Lanes8{*e0, *e0, *e0, *e0, *e1, *e1, *e1, *e1};
}
inline Lanes8 ColumnLanes(const Scalar* c) { return Lanes8{c[0], c[1], c[2], c[3], c[0], c[1], c[2], c[3]}; }
#endif

// acc[entry[i]] += (e0_i x4, e1_i x4) * (column i of the output weights in
// both halves; lanes of rows past n1 are never read).
template <bool kWide>
void AccumulateCrossings(const Weights& w1, int n1, const std::int32_t* __restrict entry,
                         const Scalar* __restrict e0s, const Scalar* __restrict e1s, int n0, Lanes8* __restrict acc) {
  auto add = [&](std::int32_t i) {
    const Scalar* c = w1.col(i).data();
    Lanes8 col;
    if constexpr (kWide) {
      col = ColumnLanes(c);
    } else {
      Scalar lanes[kDecisionLanes] = {};
      for (int q = 0; q < n1; ++q) lanes[q] = c[q];
      col = ColumnLanes(lanes);
    }
    acc[entry[i]] += FactorLanes(e0s + i, e1s + i) * col;
  };
  std::int32_t i = 0;
  for (; i + 4 <= n0; i += 4) {
    add(i);
    add(i + 1);
    add(i + 2);
    add(i + 3);
  }
  for (; i < n0; ++i) add(i);
}

}  // namespace

DecisionScratch MakeDecisionScratch(int n0, int max_steps) {
  assert(n0 > 0 && max_steps > 0);
  DecisionScratch s;
  s.add = Vector::Zero(n0);
  s.tmp = Vector::Zero(n0);
  s.decay0 = Vector::Zero(n0);
  s.decay1 = Vector::Zero(n0);
  s.found.assign(static_cast<std::size_t>((n0 + kBlock - 1) / kBlock * kBlock), 0);
  s.response.assign(static_cast<std::size_t>(std::max(max_steps, 2)), 0);  // steps 0 .. max(last_step, 1)
  s.entry.assign(static_cast<std::size_t>(n0), 0);
  // Rows 0 .. max_steps - 1 of each copy, then the dump entries, 64-byte aligned.
  s.acc_store.assign(static_cast<std::size_t>((kDecisionCopies * max_steps + kDumpEntries) * 8) + 64 / sizeof(Scalar),
                     0);
  s.max_steps = max_steps;
  return s;
}

int FirstOutputSpikeSynchronous(const LifModel& model, const Network& net, int n0,
                                std::span<const std::int32_t> driven, int last_step, DecisionScratch& scratch,
                                LayerState& out, std::int32_t* hidden_fired) {
  const LifParams& p = model.params();
  const Weights& w0 = net.layers[0];
  const Weights& w1 = net.layers[1];
  const auto n1 = static_cast<int>(out.u0.size());
  assert(net.layers.size() == 2 && n1 <= kDecisionLanes && n0 <= w0.rows() && n0 <= w1.cols());
  assert(last_step >= 0 && last_step < scratch.max_steps && p.dt_ms / p.tau0_ms < 0.02);

  // The first layer's summed weights, in SumDrivenColumns' order (its bits).
  Scalar* add = scratch.add.data();
  SumInputColumns(
      w0, driven.size(), [&](std::size_t k) { return driven[k]; }, add, scratch.tmp.data(), n0);

  // Their crossings (the synchronous start's), trace factors and entries
  // of the per-step sums.
  std::int32_t* found = scratch.found.data();
  std::int32_t* entry = scratch.entry.data();
  detail::DecisionCrossings(add, found, scratch.decay0.data(), scratch.decay1.data(), entry, n0,
                            model.train_response_max(), model.train_response(), last_step,
                            static_cast<Scalar>(p.theta), static_cast<Scalar>(p.dt_ms / p.tau0_ms), true, scratch);
  const int rows = last_step + 1;  // steps 0 .. last_step

  // Per-step sums of the crossings' columns, scaled by their factors.
  auto* acc = reinterpret_cast<Lanes8*>(
      (reinterpret_cast<std::uintptr_t>(scratch.acc_store.data()) + 63) & ~std::uintptr_t{63});
  std::fill(acc, acc + kDecisionCopies * rows, Lanes8{});
  if (w1.rows() >= kDecisionLanes) {
    AccumulateCrossings<true>(w1, n1, entry, scratch.decay0.data(), scratch.decay1.data(), n0, acc);
  } else {
    AccumulateCrossings<false>(w1, n1, entry, scratch.decay0.data(), scratch.decay1.data(), n0, acc);
  }

  // The second layer stepped on them: decay, test, integrate.
  const auto d0 = static_cast<Scalar>(model.decay0());
  const auto d1 = static_cast<Scalar>(model.decay1());
  const auto inv_kappa = static_cast<Scalar>(1.0 / model.kappa());
  const auto theta = static_cast<Scalar>(p.theta);
  const Lanes8 decay = {d0, d0, d0, d0, d1, d1, d1, d1};
  Lanes8 u = {};
  Scalar v_prev[kDecisionLanes] = {};
  for (int n = 0; n <= last_step; ++n) {
    u *= decay;
    Scalar v[kDecisionLanes];
    bool fired = false;
    for (int i = 0; i < kDecisionLanes; ++i) {
      v[i] = (u[i] - u[i + 4]) * inv_kappa;
      fired |= i < n1 && v[i] > theta;
    }
    static_assert(kDecisionCopies == 4);
    u += (acc[n] + acc[rows + n]) + (acc[2 * rows + n] + acc[3 * rows + n]);
    if (fired) {
      ResetLayer(out);
      for (std::int32_t i = 0; i < n1; ++i) {
        if (v[i] > theta)
          detail::RecordFirstSpike(model, out, i, n, static_cast<double>(v_prev[i]), static_cast<double>(v[i]));
        out.u0[i] = u[i];
        out.u1[i] = u[i + 4];
        out.v[i] = v[i];
      }
      out.ref_step = n;
      std::int32_t count = 0;
      for (int i = 0; i < n0; ++i) count += found[i] <= n ? 1 : 0;
      *hidden_fired = count;
      return n;
    }
    for (int i = 0; i < kDecisionLanes; ++i) v_prev[i] = v[i];
  }
  return -1;
}

bool StopHolds(const NetworkState& s, const WindowStop& stop) {
  const LayerState& out = s.layers.back();
  if (stop.all_outputs && out.n_fired == static_cast<std::int32_t>(out.first_step.size())) return true;
  for (int o = 0; o < stop.any_of_first; ++o)
    if (out.first_step[static_cast<std::size_t>(o)] >= 0) return true;
  return false;
}

int AdvanceWindow(const LifModel& model, const Network& net, NetworkState& s, int last_step,
                  const WindowStop& stop, WindowSolver solver) {
  last_step = std::min(last_step, model.window_steps() - 1);
  if (s.step >= last_step || StopHolds(s, stop)) return 0;
  if (solver == WindowSolver::kEventDriven) return RunEventDriven(model, net, s, last_step, stop);
  int steps = 0;
  while (s.step < last_step) {
    StepNetwork(model, net, s);
    ++steps;
    if (StopHolds(s, stop)) break;
  }
  return steps;
}

int RunWindowEventDriven(const LifModel& model, const Network& net, NetworkState& s, bool stop_early) {
  WindowStop stop;
  stop.all_outputs = stop_early;
  return AdvanceWindow(model, net, s, model.window_steps() - 1, stop, WindowSolver::kEventDriven);
}

}  // namespace spikefly::snn
