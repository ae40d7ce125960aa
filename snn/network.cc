#include "snn/network.h"

#include "snn/kernels.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace spikefly::snn {
namespace {

// Steps a neuron driven from V = 0 needs to fire: the shortest interval
// between two spikes of an input (after a reset V <= 0), hence the bound on
// how many spikes one input can emit in a window.
int ShortestInterval(const LifModel& model) {
  const LifParams& p = model.params();
  double v = 0.0;
  for (int k = 1; k < model.isi_steps(); ++k) {
    v = p.i_dc + (v - p.i_dc) * model.dc_decay();
    if (v > p.theta) return k;
  }
  return model.isi_steps();
}

}  // namespace

InputState MakeInputState(const LifModel& model, int n_in) {
  assert(n_in > 0);
  InputState s;
  const auto n = static_cast<std::size_t>(n_in);
  s.v = Eigen::VectorXd::Zero(n_in);
  s.driven.assign(n, 0);
  s.since.assign(n, 0);
  s.train_start.assign(n, -1);
  s.next_fire.assign(n, 0);
  s.back_mark.assign(n, -1);
  s.is_dirty.assign(n, 0);
  s.dirty.reserve(n);
  s.active.reserve(n);
  const std::size_t per_input =
      static_cast<std::size_t>(model.window_steps() / ShortestInterval(model) + 2);
  s.spikes.reserve(n * per_input);
  return s;
}

namespace {

void MarkDirty(InputState& s, std::int32_t i) {
  const auto u = static_cast<std::size_t>(i);
  if (s.is_dirty[u]) return;
  s.is_dirty[u] = 1;
  s.dirty.push_back(i);
}

void ClearInputs(InputState& s) {
  s.synchronous = true;
  s.active.clear();
  s.spikes.clear();
  for (const std::int32_t i : s.dirty) {
    const auto u = static_cast<std::size_t>(i);
    s.since[u] = 0;
    s.train_start[u] = -1;
    s.v[i] = 0.0;
    s.is_dirty[u] = 0;
  }
  s.dirty.clear();
}

}  // namespace

void ResetInputs(InputState& s) {
  ClearInputs(s);
  for (std::size_t i = 0; i < s.driven.size(); ++i)
    if (s.driven[i]) s.active.push_back(static_cast<std::int32_t>(i));
  for (const std::int32_t i : s.active) MarkDirty(s, i);
}

void ResetInputs(InputState& s, std::span<const std::int32_t> driven) {
  ClearInputs(s);
  // No neuron is dirty after ClearInputs and `driven` is ascending without
  // repeats: every one of them becomes active and dirty, in that order.
  s.active.assign(driven.begin(), driven.end());
  s.dirty.assign(driven.begin(), driven.end());
  for (const std::int32_t i : driven) {
    assert(s.driven[static_cast<std::size_t>(i)]);
    s.is_dirty[static_cast<std::size_t>(i)] = 1;
  }
  assert(std::is_sorted(driven.begin(), driven.end()) &&
         std::adjacent_find(driven.begin(), driven.end()) == driven.end());
}

void SetDriven(const LifModel& model, InputState& s, int i, bool driven, int step) {
  const auto u = static_cast<std::size_t>(i);
  assert(u < s.driven.size());
  if (static_cast<bool>(s.driven[u]) == driven) return;
  s.driven[u] = driven ? 1 : 0;
  if (step > 0) s.synchronous = false;
  auto pos = std::lower_bound(s.active.begin(), s.active.end(), i);
  if (driven) {
    // An undriven neuron relaxed towards 0 since it was last updated.
    if (step > s.since[u] + 1) {
      s.v[i] *= std::pow(model.dc_decay(), step - 1 - s.since[u]);
      s.since[u] = step - 1;
    }
    s.train_start[u] = -1;
    MarkDirty(s, i);
    s.active.insert(pos, i);
  } else {
    s.active.erase(pos);
  }
}

void SetUndriven(InputState& s, std::span<const std::int32_t> inputs, int step) {
  if (inputs.empty()) return;
  if (step > 0) s.synchronous = false;
  for (const std::int32_t i : inputs) {
    assert(s.driven[static_cast<std::size_t>(i)]);
    s.driven[static_cast<std::size_t>(i)] = 0;
  }
  // Both lists ascending: keep the active neurons not in `inputs`.
  std::size_t out = 0, k = 0;
  for (const std::int32_t a : s.active) {
    while (k < inputs.size() && inputs[k] < a) ++k;
    if (k < inputs.size() && inputs[k] == a) continue;
    s.active[out++] = a;
  }
  s.active.resize(out);
}

void StepInputs(const LifModel& model, InputState& s, int step) {
  const LifParams& p = model.params();
  const double decay = model.dc_decay();
  const double t_ms = step * p.dt_ms;
  for (const std::int32_t i : s.active) {
    const auto u = static_cast<std::size_t>(i);
    double v = s.v[i];
    if (step == 0) {
      v = p.i_dc;  // at rest under the stimulus since ever
    } else if (s.since[u] < step) {
      v = p.i_dc + (v - p.i_dc) * decay;
    }
    s.since[u] = step;
    if (v > p.theta) {
      s.spikes.push_back({i, step, t_ms});
      s.train_start[u] = step;
      v = p.v_reset;
    }
    s.v[i] = v;
  }
}

LayerState MakeLayerState(int n_out, int n_pre, int window_steps) {
  assert(n_out > 0);
  LayerState s;
  const auto n = static_cast<std::size_t>(n_out);
  s.decay0_at = Eigen::VectorXd::Ones(n_out);
  s.decay1_at = Eigen::VectorXd::Ones(n_out);
  if (window_steps > 0) {
    s.cand_neuron.assign(n, 0);
    s.cand_step.assign(n, 0);
    // Room for the solver's padding to a whole block of lanes.
    const int padded = n_out + 16;
    s.search_u0 = Vector::Zero(padded);
    s.search_u1 = Vector::Zero(padded);
    s.search_idx.assign(static_cast<std::size_t>(padded), 0);
    s.search_k.assign(static_cast<std::size_t>(padded), 0);
    s.bucket.assign(4 * (static_cast<std::size_t>(window_steps) + 2), 0);
    s.sum_cols.assign(static_cast<std::size_t>(std::max(n_pre, 0)), 0);
  }
  s.u0 = Vector::Zero(n_out);
  s.u1 = Vector::Zero(n_out);
  s.v = Vector::Zero(n_out);
  s.silent = Vector::Ones(n_out);
  s.add = Vector::Zero(n_out);
  s.v_new = Vector::Zero(n_out);
  s.first_step.assign(static_cast<std::size_t>(n_out), -1);
  s.first_ms = Eigen::VectorXd::Zero(n_out);
  s.v_before = Eigen::VectorXd::Zero(n_out);
  s.v_at = Eigen::VectorXd::Zero(n_out);
  s.adjoint = Eigen::VectorXd::Zero(n_out);
  s.back_col = Vector::Zero(n_out);
  s.back_f = Eigen::VectorXd::Zero(n_out);
  s.back_scale = Eigen::VectorXd::Zero(n_out);
  s.back_terms.assign(8 * n, 0.0);
  s.back_push = Vector::Zero(n_out);
  s.spikes.reserve(static_cast<std::size_t>(n_out));
  return s;
}

void ResetLayer(LayerState& s) {
  s.u0.setZero();
  s.u1.setZero();
  s.v.setZero();
  s.silent.setOnes();
  std::fill(s.first_step.begin(), s.first_step.end(), -1);
  s.n_fired = 0;
  s.spikes.clear();
  s.ref_step = -1;
  s.frozen = false;
  s.cand_valid = false;
  s.n_sum_cols = -1;
}

namespace {

// The two inner loops of a layer step (kernels.h: SPIKEFLY_CLONES).

// Decays the traces, writes v = (u0 - u1) / kappa; returns whether some
// still-silent neuron crossed theta.
SPIKEFLY_CLONES
bool DecayAndTest(Scalar* __restrict u0, Scalar* __restrict u1, Scalar* __restrict v,
                  const Scalar* __restrict silent, int n, Scalar d0, Scalar d1, Scalar inv_kappa,
                  Scalar theta) {
  int crossed = 0;
  for (int i = 0; i < n; ++i) {
    u0[i] *= d0;
    u1[i] *= d1;
    v[i] = (u0[i] - u1[i]) * inv_kappa;
    crossed |= (v[i] * silent[i] > theta);
  }
  return crossed != 0;
}

}  // namespace

namespace detail {

// add = sum of the m columns cols[0..m), summed four at a time to save
// loads and stores of `add` (the bottleneck when many inputs spike).
SPIKEFLY_CLONES
void SumColumns(Scalar* __restrict add, const Scalar* const* cols, int m, int n) {
  int k = 0;
  for (; k + 4 <= m; k += 4) {
    const Scalar* __restrict a = cols[k];
    const Scalar* __restrict b = cols[k + 1];
    const Scalar* __restrict c = cols[k + 2];
    const Scalar* __restrict d = cols[k + 3];
    if (k == 0) {
      for (int i = 0; i < n; ++i) add[i] = (a[i] + b[i]) + (c[i] + d[i]);
    } else {
      for (int i = 0; i < n; ++i) add[i] += (a[i] + b[i]) + (c[i] + d[i]);
    }
  }
  if (k == 0) {
    for (int i = 0; i < n; ++i) add[i] = 0;
  }
  for (; k < m; ++k) {
    const Scalar* __restrict a = cols[k];
    for (int i = 0; i < n; ++i) add[i] += a[i];
  }
}

}  // namespace detail

using detail::SumColumns;

void StepLayer(const LifModel& model, const Weights& w, LayerState& s, int step,
               std::span<const Spike> pre) {
  const auto n_out = static_cast<std::int32_t>(s.u0.size());
  // A layer whose neurons have all fired has nothing left to say.
  if (s.n_fired == n_out) return;
  const LifParams& p = model.params();
  const auto theta = static_cast<Scalar>(p.theta);

  // Fired neurons are masked to 0 < theta, so one pass finds the crossings.
  if (DecayAndTest(s.u0.data(), s.u1.data(), s.v_new.data(), s.silent.data(), n_out,
                   static_cast<Scalar>(model.decay0()), static_cast<Scalar>(model.decay1()),
                   static_cast<Scalar>(1.0 / model.kappa()), theta)) {
    for (std::int32_t i = 0; i < n_out; ++i) {
      if (s.silent[i] == Scalar{0} || !(s.v_new[i] > theta)) continue;
      detail::RecordFirstSpike(model, s, i, step, static_cast<double>(s.v[i]), static_cast<double>(s.v_new[i]));
    }
  }
  s.v.swap(s.v_new);

  // Spikes of this step act from the next step on. On-grid spikes add their
  // column to both traces; an interpolated spike at t < step*dt enters each
  // trace already decayed by the time since it was emitted.
  const double now_ms = step * p.dt_ms;
  const Scalar* cols[16];
  int n_cols = 0;
  bool any_on_grid = false;
  auto flush = [&] {
    if (n_cols == 0) return;
    s.n_sum_cols = -1;  // `add` no longer holds the event solver's cached sum
    if (any_on_grid) {
      s.v_new.noalias() = s.add;  // v_new is free scratch until the next step
      SumColumns(s.add.data(), cols, n_cols, n_out);
      s.add += s.v_new;
    } else {
      SumColumns(s.add.data(), cols, n_cols, n_out);
    }
    any_on_grid = true;
    n_cols = 0;
  };
  for (const Spike& sp : pre) {
    const double age_ms = now_ms - sp.time_ms;
    if (age_ms <= 0.0) {
      cols[n_cols++] = w.col(sp.neuron).data();
      if (n_cols == 16) flush();
    } else {
      const auto col = w.col(sp.neuron);
      s.u0.noalias() += static_cast<Scalar>(std::exp(-age_ms / p.tau0_ms)) * col;
      s.u1.noalias() += static_cast<Scalar>(std::exp(-age_ms / model.tau1_ms())) * col;
    }
  }
  flush();
  if (any_on_grid) {
    s.u0 += s.add;
    s.u1 += s.add;
  }
}

void Validate(const Network& net) {
  if (net.layers.empty()) throw std::invalid_argument("layers: a network needs at least one layer");
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    const Weights& w = net.layers[l];
    std::ostringstream msg;
    if (w.rows() == 0 || w.cols() == 0) {
      msg << "layers: layer " << l << " is empty (" << w.rows() << " x " << w.cols() << ")";
      throw std::invalid_argument(msg.str());
    }
    if (l > 0 && w.cols() != net.layers[l - 1].rows()) {
      msg << "layers: layer " << l << " takes " << w.cols() << " inputs but layer " << l - 1
          << " has " << net.layers[l - 1].rows() << " neurons";
      throw std::invalid_argument(msg.str());
    }
    if (!w.allFinite()) {
      msg << "layers: layer " << l << " has a weight that is not finite";
      throw std::invalid_argument(msg.str());
    }
  }
}

NetworkState MakeNetworkState(const LifModel& model, const Network& net) {
  Validate(net);
  NetworkState s;
  s.input = MakeInputState(model, net.n_inputs());
  for (const Weights& w : net.layers)
    s.layers.push_back(MakeLayerState(static_cast<int>(w.rows()), static_cast<int>(w.cols()), model.window_steps()));
  return s;
}

void ResetWindow(NetworkState& s) {
  ResetInputs(s.input);
  for (LayerState& l : s.layers) ResetLayer(l);
  s.step = -1;
}

void ResetWindow(NetworkState& s, std::span<const std::int32_t> driven) {
  ResetInputs(s.input, driven);
  for (LayerState& l : s.layers) ResetLayer(l);
  s.step = -1;
}

bool StepNetwork(const LifModel& model, const Network& net, NetworkState& s) {
  const int step = ++s.step;
  std::size_t mark = s.input.spikes.size();
  StepInputs(model, s.input, step);
  std::span<const Spike> pre(s.input.spikes.data() + mark, s.input.spikes.size() - mark);
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    LayerState& layer = s.layers[l];
    mark = layer.spikes.size();
    StepLayer(model, net.layers[l], layer, step, pre);
    pre = std::span<const Spike>(layer.spikes.data() + mark, layer.spikes.size() - mark);
  }
  const LayerState& out = s.layers.back();
  return out.n_fired == static_cast<std::int32_t>(out.u0.size());
}

int RunWindowStepped(const LifModel& model, const Network& net, NetworkState& s, bool stop_early) {
  int steps = 0;
  while (s.step + 1 < model.window_steps()) {
    ++steps;
    if (StepNetwork(model, net, s) && stop_early) break;
  }
  return steps;
}

namespace {

// RunWindow's shortcut (see the header): a fresh window, one layer, every
// driven input on since step 0.
int RunSynchronousWindow(const LifModel& model, const Network& net, NetworkState& s, bool stop_early) {
  const LifParams& p = model.params();
  const Weights& w = net.layers[0];
  LayerState& out = s.layers[0];
  const int n_out = static_cast<int>(w.rows());
  const int last_step = model.window_steps() - 1;

  // The first crossing of each neuron, from its summed weight of driven
  // inputs. The state after the last step (traces, potential) is written in
  // the same pass for the window's last step, where it ends unless every
  // neuron fires early (then it is rewritten below for that step).
  int end = stop_early ? 0 : last_step;
  const auto a_last = model.TrainTrace0(last_step), b_last = model.TrainTrace1(last_step);
  const auto v_last = model.TrainResponse(last_step);
  for (int i = 0; i < n_out; ++i) {
    double w_sum = 0.0;
    for (const std::int32_t j : s.input.active) w_sum += static_cast<double>(w(i, j));
    out.u0[i] = static_cast<Scalar>(w_sum * a_last);
    out.u1[i] = static_cast<Scalar>(w_sum * b_last);
    out.v[i] = static_cast<Scalar>(w_sum * v_last);
    const int n = model.FirstTrainCrossing(w_sum);
    if (n < 0) {
      end = last_step;
      continue;
    }
    // No trace factors: they serve a layer above and the backward pass into
    // this layer's inputs' layer, neither of which a one-layer window has.
    detail::RecordFirstSpikeTime(model, out, i, n, w_sum * model.TrainResponse(n - 1),
                                 w_sum * model.TrainResponse(n));
    end = std::max(end, n);
  }
  // In time order (step, then neuron), as stepping records them: the spikes
  // were recorded by neuron, so a stable sort by step (insertion for a few).
  std::vector<Spike>& sp = out.spikes;
  if (sp.size() <= 32) {
    for (std::size_t k = 1; k < sp.size(); ++k) {
      const Spike x = sp[k];
      std::size_t m = k;
      for (; m > 0 && sp[m - 1].step > x.step; --m) sp[m] = sp[m - 1];
      sp[m] = x;
    }
  } else {
    std::sort(sp.begin(), sp.end(), [](const Spike& a, const Spike& b) {
      return a.step != b.step ? a.step < b.step : a.neuron < b.neuron;
    });
  }
  // The state after step `end`, as if stepped: traces, potentials, inputs.
  if (end != last_step) {
    for (int i = 0; i < n_out; ++i) {
      double w_sum = 0.0;
      for (const std::int32_t j : s.input.active) w_sum += static_cast<double>(w(i, j));
      out.u0[i] = static_cast<Scalar>(w_sum * model.TrainTrace0(end));
      out.u1[i] = static_cast<Scalar>(w_sum * model.TrainTrace1(end));
      out.v[i] = static_cast<Scalar>(w_sum * model.TrainResponse(end));
    }
  }
  const int isi = model.isi_steps();
  {
    // The inputs' spikes at steps 0, isi, ... <= end (room reserved by MakeInputState).
    std::vector<Spike>& in = s.input.spikes;
    const std::size_t n_active = s.input.active.size();
    const std::size_t base = in.size();
    in.resize(base + static_cast<std::size_t>(end / isi + 1) * n_active);
    Spike* q = in.data() + base;
    for (int m = 0; m <= end; m += isi)
      for (const std::int32_t j : s.input.active) *q++ = {j, m, m * p.dt_ms};
  }
  for (const std::int32_t j : s.input.active) {
    s.input.v[j] = model.DcAfterSpike(end % isi);
    s.input.since[static_cast<std::size_t>(j)] = end;
  }
  s.step = end;
  return end + 1;
}

}  // namespace

int RunWindow(const LifModel& model, const Network& net, NetworkState& s, bool stop_early) {
  if (s.step == -1 && net.layers.size() == 1 && s.input.synchronous)
    return RunSynchronousWindow(model, net, s, stop_early);
  return RunWindowEventDriven(model, net, s, stop_early);
}

}  // namespace spikefly::snn
