#include "snn/network.h"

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
  s.active.reserve(n);
  const std::size_t per_input =
      static_cast<std::size_t>(model.window_steps() / ShortestInterval(model) + 2);
  s.spikes.reserve(n * per_input);
  return s;
}

void ResetInputs(InputState& s) {
  s.active.clear();
  s.spikes.clear();
  for (std::size_t i = 0; i < s.driven.size(); ++i) {
    s.since[i] = 0;
    s.v[static_cast<Eigen::Index>(i)] = 0.0;
    if (s.driven[i]) s.active.push_back(static_cast<std::int32_t>(i));
  }
}

void SetDriven(const LifModel& model, InputState& s, int i, bool driven, int step) {
  const auto u = static_cast<std::size_t>(i);
  assert(u < s.driven.size());
  if (static_cast<bool>(s.driven[u]) == driven) return;
  s.driven[u] = driven ? 1 : 0;
  auto pos = std::lower_bound(s.active.begin(), s.active.end(), i);
  if (driven) {
    // An undriven neuron relaxed towards 0 since it was last updated.
    if (step > s.since[u] + 1) {
      s.v[i] *= std::pow(model.dc_decay(), step - 1 - s.since[u]);
      s.since[u] = step - 1;
    }
    s.active.insert(pos, i);
  } else {
    s.active.erase(pos);
  }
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
      v = p.v_reset;
    }
    s.v[i] = v;
  }
}

LayerState MakeLayerState(int n_out) {
  assert(n_out > 0);
  LayerState s;
  s.u0 = Eigen::VectorXd::Zero(n_out);
  s.u1 = Eigen::VectorXd::Zero(n_out);
  s.v = Eigen::VectorXd::Zero(n_out);
  s.add = Eigen::VectorXd::Zero(n_out);
  s.first_step.assign(static_cast<std::size_t>(n_out), -1);
  s.first_ms = Eigen::VectorXd::Zero(n_out);
  s.v_before = Eigen::VectorXd::Zero(n_out);
  s.v_at = Eigen::VectorXd::Zero(n_out);
  s.adjoint = Eigen::VectorXd::Zero(n_out);
  s.spikes.reserve(static_cast<std::size_t>(n_out));
  return s;
}

void ResetLayer(LayerState& s) {
  s.u0.setZero();
  s.u1.setZero();
  s.v.setZero();
  std::fill(s.first_step.begin(), s.first_step.end(), -1);
  s.n_fired = 0;
  s.spikes.clear();
}

void StepLayer(const LifModel& model, const Weights& w, LayerState& s, int step,
               std::span<const Spike> pre) {
  const auto n_out = static_cast<std::int32_t>(s.u0.size());
  // A layer whose neurons have all fired has nothing left to say.
  if (s.n_fired == n_out) return;
  const LifParams& p = model.params();
  const double inv_kappa = 1.0 / model.kappa();

  s.u0 *= model.decay0();
  s.u1 *= model.decay1();
  for (std::int32_t i = 0; i < n_out; ++i) {
    const double v = (s.u0[i] - s.u1[i]) * inv_kappa;
    const auto u = static_cast<std::size_t>(i);
    if (s.first_step[u] < 0 && v > p.theta) {
      const double v_prev = s.v[i];
      const double frac = (p.theta - v_prev) / (v - v_prev);
      const double t_ms = (step - 1 + frac) * p.dt_ms;
      s.first_step[u] = step;
      s.first_ms[i] = t_ms;
      s.v_before[i] = v_prev;
      s.v_at[i] = v;
      s.spikes.push_back({i, step, t_ms});
      ++s.n_fired;
    }
    s.v[i] = v;
  }

  // Spikes of this step act from the next step on. On-grid spikes add their
  // column to both traces; an interpolated spike at t < step*dt enters each
  // trace already decayed by the time since it was emitted.
  const double now_ms = step * p.dt_ms;
  bool any_on_grid = false;
  for (const Spike& sp : pre) {
    const auto col = w.col(sp.neuron);
    const double age_ms = now_ms - sp.time_ms;
    if (age_ms <= 0.0) {
      if (any_on_grid) {
        s.add += col;
      } else {
        s.add = col;
        any_on_grid = true;
      }
    } else {
      s.u0.noalias() += std::exp(-age_ms / p.tau0_ms) * col;
      s.u1.noalias() += std::exp(-age_ms / model.tau1_ms()) * col;
    }
  }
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
  for (const Weights& w : net.layers) s.layers.push_back(MakeLayerState(static_cast<int>(w.rows())));
  return s;
}

void ResetWindow(NetworkState& s) {
  ResetInputs(s.input);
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

int RunWindow(const LifModel& model, const Network& net, NetworkState& s, bool stop_early) {
  int steps = 0;
  while (s.step + 1 < model.window_steps()) {
    ++steps;
    if (StepNetwork(model, net, s) && stop_early) break;
  }
  return steps;
}

}  // namespace spikefly::snn
