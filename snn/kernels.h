// Inner loops shared by the stepped and the event-driven window code
// (internal to snn/).
#ifndef SPIKEFLY_SNN_KERNELS_H_
#define SPIKEFLY_SNN_KERNELS_H_

#include "snn/network.h"

// The inner loops are compiled for AVX-512, AVX2 and the baseline and picked
// at load time; element-wise arithmetic only (no reductions), so every
// variant gives bit-identical results. GCC contracts a * b + c into an FMA
// (-ffp-contract=fast is its default for C++, ISO mode included) wherever
// the instruction set has one, and every variant has the same: FMA comes
// from -march (SPIKEFLY_ARCH, x86-64-v3 by default), not from the clones
// (target "avx512f" and "avx2" add none of their own), so each element is
// contracted alike in all variants of one binary. Binaries built for
// different SPIKEFLY_ARCH levels (with FMA or without) may differ in the
// last bits, as Eigen's own vectorisation differs between them anyway.
// SPIKEFLY_NO_TARGET_CLONES (CMake SPIKEFLY_TARGET_CLONES=OFF, as for
// ThreadSanitizer and the fuzz build): one variant only.
#if defined(SPIKEFLY_NO_TARGET_CLONES)
#define SPIKEFLY_CLONES
#else
#define SPIKEFLY_CLONES [[gnu::target_clones("avx512f", "avx2", "default")]]
#endif

namespace spikefly::snn::detail {

// Records neuron i's first spike, crossing theta between V(n-1) = v_prev and
// V(n) = v: the interpolated time, the potentials around the crossing, the
// two trace factors at the end of step n, the spike. The one record of every
// solver (stepped, event-driven, synchronous).
// RecordFirstSpike without the two trace factors (left as they are): for the
// last layer of a one-layer window (RunWindow's synchronous shortcut), whose
// factors nothing reads (they serve a layer above and the backward pass of
// the layer above).
inline void RecordFirstSpikeTime(const LifModel& model, LayerState& s, std::int32_t i, int n, double v_prev,
                                 double v) {
  const LifParams& p = model.params();
  const double t_ms = (n - 1 + (p.theta - v_prev) / (v - v_prev)) * p.dt_ms;
  s.first_step[static_cast<std::size_t>(i)] = n;
  s.first_ms[i] = t_ms;
  s.v_before[i] = v_prev;
  s.v_at[i] = v;
  s.silent[i] = 0;
  s.spikes.push_back({i, n, t_ms});
  ++s.n_fired;
}

inline void RecordFirstSpike(const LifModel& model, LayerState& s, std::int32_t i, int n, double v_prev, double v) {
  RecordFirstSpikeTime(model, s, i, n, v_prev, v);
  const double t_ms = s.first_ms[i];
  s.decay0_at[i] = model.SubstepDecay0(n * model.params().dt_ms - t_ms);
  s.decay1_at[i] = LifModel::SubstepDecay1From0(s.decay0_at[i]);
}

// add = sum of the m columns cols[0..m) of length n (m >= 0; add = 0 if m = 0).
void SumColumns(Scalar* __restrict add, const Scalar* const* cols, int m, int n);

// The first layer's part of FirstOutputSpikeSynchronous (network.h) for
// the m summed weights w under one regular train (rmax, r: LifModel's
// train_response_max and train_response): found[i], the first step in
// [1, n_hi] with w[i] * rmax > theta or kNever (the synchronous start's
// crossings); the trace factors e0s[i], e1s[i] of those that cross; entry[i],
// the neuron's entry of the output layer's per-step sums (copy i % 4, row
// found[i], or a dump entry for those that do not cross). `tables`: the
// scratch's response tables (its `response` holds n_hi + 1 entries, at least
// 2; the float tables are cached for rmax and n_hi). With `vectorised` and
// n_hi <= 31 on a
// CPU with AVX-512 (float build), one fused pass in registers; otherwise the
// crossing search and a vectorised loop: the same bits either way (tested).
void DecisionCrossings(const Scalar* w, std::int32_t* found, Scalar* e0s, Scalar* e1s, std::int32_t* entry, int m,
                       const double* rmax, const double* r, int n_hi, Scalar theta, Scalar x_scale, bool vectorised,
                       DecisionScratch& tables);

}  // namespace spikefly::snn::detail

#endif  // SPIKEFLY_SNN_KERNELS_H_
