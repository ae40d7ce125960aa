#include "snn/hidden_actor_critic.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "snn/gradients.h"
#include "snn/param_checks.h"

namespace spikefly::snn {
namespace {

using check::NonNegative;
using check::Positive;
using check::Reject;

}  // namespace

void Validate(const HiddenActorCriticParams& p) {
  if (p.n_hidden < 1 || p.n_hidden > 100000) Reject("n_hidden", p.n_hidden, "must be in [1, 100000]");
  if (p.n_actions < 1 || p.n_actions > 64) Reject("n_actions", p.n_actions, "must be in [1, 64]");
  if (p.bias_input != 0 && p.bias_input != 1) Reject("bias_input", p.bias_input, "must be 0 or 1");
  Positive("drive_ms", p.drive_ms);
  NonNegative("alpha", p.alpha);
  NonNegative("beta", p.beta);
  if (!std::isfinite(p.value_min)) Reject("value_min", p.value_min, "must be finite");
  if (!(std::isfinite(p.value_max) && p.value_max > p.value_min))
    Reject("value_max", p.value_max, "must be finite and > value_min");
  NonNegative("value_one_ms", p.value_one_ms);
  Positive("policy_temperature_ms", p.policy_temperature_ms);
  NonNegative("entropy_bonus", p.entropy_bonus);
  NonNegative("latency_weight", p.latency_weight);
  NonNegative("latency_target_ms", p.latency_target_ms);
  Positive("w_in_max", p.w_in_max);
  Positive("w_out_max", p.w_out_max);
  if (!std::isfinite(p.init_in_mean)) Reject("init_in_mean", p.init_in_mean, "must be finite");
  NonNegative("init_in_std", p.init_in_std);
  if (!std::isfinite(p.init_bias_mean)) Reject("init_bias_mean", p.init_bias_mean, "must be finite");
  NonNegative("init_bias_std", p.init_bias_std);
  if (!std::isfinite(p.init_out_mean)) Reject("init_out_mean", p.init_out_mean, "must be finite");
  NonNegative("init_out_std", p.init_out_std);
  NonNegative("recruit_hidden", p.recruit_hidden);
  NonNegative("recruit_output", p.recruit_output);
  NonNegative("max_grad_norm", p.max_grad_norm);
  NonNegative("imitation_silent_push", p.imitation_silent_push);
  NonNegative("imitation_latency_weight", p.imitation_latency_weight);
  if (p.event_driven != 0 && p.event_driven != 1) Reject("event_driven", p.event_driven, "must be 0 or 1");
}

HiddenActorCritic::HiddenActorCritic(const LifParams& lif, const HiddenActorCriticParams& params, int n_pixels)
    : model_(lif), params_(params), n_pixels_(n_pixels) {
  Validate(params);
  if (n_pixels < 1) Reject("n_pixels", n_pixels, "must be >= 1");
  const int h2 = 2 * params.n_hidden;
  net_.layers.push_back(Weights::Zero(h2, n_pixels + params.bias_input));
  net_.layers.push_back(Weights::Zero(params.n_actions + 1, h2));
}

void HiddenActorCritic::InitWeights(std::mt19937_64& rng) {
  const HiddenActorCriticParams& p = params_;
  std::normal_distribution<double> in(p.init_in_mean, p.init_in_std);
  std::normal_distribution<double> bias(p.init_bias_mean, p.init_bias_std);
  std::normal_distribution<double> out(p.init_out_mean, p.init_out_std);
  // Row-major draw order: the weights do not depend on storage order.
  Weights& w0 = net_.layers[0];
  for (int r = 0; r < w0.rows(); ++r)
    for (int c = 0; c < w0.cols(); ++c) w0(r, c) = static_cast<Scalar>(c < n_pixels_ ? in(rng) : bias(rng));
  Weights& w1 = net_.layers[1];
  for (int r = 0; r < w1.rows(); ++r)
    for (int c = 0; c < w1.cols(); ++c) w1(r, c) = static_cast<Scalar>(out(rng));
  Constrain();
}

void HiddenActorCritic::SetWeights(const std::vector<Weights>& layers) {
  if (layers.size() != net_.layers.size()) throw std::invalid_argument("layers: expected 2 layers");
  for (std::size_t l = 0; l < layers.size(); ++l) {
    if (layers[l].rows() != net_.layers[l].rows() || layers[l].cols() != net_.layers[l].cols()) {
      std::ostringstream msg;
      msg << "layers: layer " << l << " must be " << net_.layers[l].rows() << " x " << net_.layers[l].cols()
          << " (got " << layers[l].rows() << " x " << layers[l].cols() << ")";
      throw std::invalid_argument(msg.str());
    }
    if (!layers[l].allFinite()) throw std::invalid_argument("layers: every weight must be finite");
  }
  net_.layers = layers;
  Constrain();
}

void HiddenActorCritic::Constrain() {
  const auto in_max = static_cast<Scalar>(params_.w_in_max);
  Weights& w0 = net_.layers[0];
  w0 = w0.cwiseMax(-in_max).cwiseMin(in_max);
  ConstrainOutput();
}

void HiddenActorCritic::ConstrainOutput() {
  const int h = params_.n_hidden;
  const auto out_max = static_cast<Scalar>(params_.w_out_max);
  Weights& w1 = net_.layers[1];
  w1 = w1.cwiseMax(-out_max).cwiseMin(out_max);
  w1.topRightCorner(params_.n_actions, h).setZero();
  w1.bottomLeftCorner(1, h).setZero();
}

HiddenWindow HiddenActorCritic::MakeWindow(bool actor_only) const {
  HiddenWindow w;
  if (actor_only && params_.event_driven) {
    // Sized for the actor's rows: the event-driven solver works on the
    // state's sizes and reads column prefixes of the full weights.
    w.net.input = MakeInputState(model_, n_inputs());
    w.net.layers.push_back(MakeLayerState(params_.n_hidden, n_inputs(), model_.window_steps()));
    w.net.layers.push_back(MakeLayerState(params_.n_actions, params_.n_hidden, model_.window_steps()));
    w.actor_only = true;
  } else {
    // MakeNetworkState without its check of every weight: net_ was checked
    // when it was set, and a worker makes one window per decision slot (64
    // checks of 6 M weights were a quarter of a short run's set-up).
    w.net.input = MakeInputState(model_, n_inputs());
    for (const Weights& l : net_.layers)
      w.net.layers.push_back(MakeLayerState(static_cast<int>(l.rows()), static_cast<int>(l.cols()), model_.window_steps()));
  }
  w.pixels.reserve(static_cast<std::size_t>(n_pixels_));
  w.driven.reserve(static_cast<std::size_t>(n_pixels_ + 1));
  w.dloss_dt = Eigen::VectorXd::Zero(params_.n_actions + 1);
  w.drive_steps = std::max(1, static_cast<int>(std::lround(params_.drive_ms / model_.params().dt_ms)));
  return w;
}

HiddenWindow HiddenActorCritic::MakeDecisionWindow() const {
  HiddenWindow w = MakeWindow(true);
  const LifParams& lif = model_.params();
  if (w.actor_only && params_.n_actions <= 4 && lif.dt_ms / lif.tau0_ms < 0.02) {
    w.decision_only = true;
    w.decision = MakeDecisionScratch(params_.n_hidden, std::min(w.drive_steps, model_.window_steps()));
  }
  return w;
}

void HiddenActorCritic::CompleteWindow(HiddenWindow& w) const {
  if (!w.partial) return;
  w.partial = false;
  w.inputs_off = false;
  ResetWindow(w.net, w.driven);
  Decide(w);
}

void HiddenActorCritic::Begin(HiddenWindow& w, std::span<const std::int32_t> pixels) const {
  InputState& in = w.net.input;
  for (const std::int32_t i : w.pixels) in.driven[static_cast<std::size_t>(i)] = 0;
  w.pixels.clear();
  for (const std::int32_t i : pixels) {
    assert(i >= 0 && i < n_pixels_);
    if (in.driven[static_cast<std::size_t>(i)]) continue;
    in.driven[static_cast<std::size_t>(i)] = 1;
    w.pixels.push_back(i);
  }
  std::sort(w.pixels.begin(), w.pixels.end());
  w.driven.assign(w.pixels.begin(), w.pixels.end());
  if (params_.bias_input) {
    in.driven[static_cast<std::size_t>(n_pixels_)] = 1;
    w.driven.push_back(n_pixels_);
  }
  w.inputs_off = false;
  if (w.decision_only) {
    // The decision alone is solved (Decide): the outputs are reset, the
    // first layer and the inputs only when the event-driven solver runs.
    ResetLayer(w.net.layers[1]);
    w.net.layers[0].n_fired = 0;
    w.net.step = -1;
    w.partial = true;
    return;
  }
  ResetWindow(w.net, w.driven);
}

int HiddenActorCritic::Step(HiddenWindow& w) const {
  if (w.actor_only) throw std::logic_error("HiddenActorCritic::Step: an actor-only window is solved by Decide");
  const int next = w.net.step + 1;
  if (!w.inputs_off && next >= w.drive_steps) {
    SetUndriven(w.net.input, w.pixels, next);
    w.inputs_off = true;
  }
  StepNetwork(model_, net_, w.net);
  return w.net.step;
}

int HiddenActorCritic::FirstActor(const HiddenWindow& w) const {
  const LayerState& out = w.net.layers[1];
  int best = -1;
  for (int a = 0; a < params_.n_actions; ++a) {
    if (out.first_step[static_cast<std::size_t>(a)] < 0) continue;
    if (best < 0 || out.first_ms[a] < out.first_ms[best]) best = a;
  }
  return best;
}

void HiddenActorCritic::RunUntil(HiddenWindow& w, const WindowStop& stop) const {
  const WindowSolver solver = params_.event_driven ? WindowSolver::kEventDriven : WindowSolver::kStepped;
  while (!ended(w) && !StopHolds(w.net, stop)) {
    const int next = w.net.step + 1;
    if (!w.inputs_off && next >= w.drive_steps) {
      SetUndriven(w.net.input, w.pixels, next);
      w.inputs_off = true;
    }
    const int last = w.inputs_off ? model_.window_steps() - 1 : w.drive_steps - 1;
    AdvanceWindow(model_, net_, w.net, last, stop, solver);
  }
}

int HiddenActorCritic::Decide(HiddenWindow& w) const {
  if (w.partial) {
    if (w.net.step >= 0) return w.net.step;  // decided already
    const int last = std::min(w.drive_steps, model_.window_steps()) - 1;
    std::int32_t hidden_fired = 0;
    const int n = FirstOutputSpikeSynchronous(model_, net_, params_.n_hidden, w.driven, last, w.decision,
                                              w.net.layers[1], &hidden_fired);
    if (n >= 0) {
      w.net.step = n;
      w.net.layers[0].n_fired = hidden_fired;
      return n;
    }
    // No actor fires while the pixels drive: the whole window, event-driven.
    w.partial = false;
    ResetWindow(w.net, w.driven);
  }
  WindowStop stop;
  stop.all_outputs = false;
  stop.any_of_first = params_.n_actions;
  RunUntil(w, stop);
  return w.net.step;
}

void HiddenActorCritic::Finish(HiddenWindow& w) const {
  if (w.actor_only) throw std::logic_error("HiddenActorCritic::Finish: an actor-only window cannot learn");
  RunUntil(w, WindowStop{});
}

double HiddenActorCritic::DecodeValue(double t_ms) const {
  if (t_ms < 0.0) return params_.value_min;
  const double x = std::min(1.0, std::exp(-(t_ms - params_.value_one_ms) / model_.params().tau_v_ms));
  return params_.value_min + (params_.value_max - params_.value_min) * x;
}

HiddenDecision HiddenActorCritic::MakeDecision() const {
  HiddenDecision d;
  d.policy.assign(static_cast<std::size_t>(params_.n_actions), 0.0);
  d.first_ms.assign(static_cast<std::size_t>(params_.n_actions + 1), -1.0);
  return d;
}

HiddenDecision HiddenActorCritic::Readout(const HiddenWindow& w) const {
  HiddenDecision d = MakeDecision();
  Readout(w, d);
  return d;
}

void HiddenActorCritic::Readout(const HiddenWindow& w, HiddenDecision& d) const {
  const LayerState& out = w.net.layers[1];
  const int na = params_.n_actions;
  d.first_ms.assign(static_cast<std::size_t>(na + 1), -1.0);
  const int n_out = static_cast<int>(out.first_step.size());  // na without the critic (actor-only)
  for (int o = 0; o < n_out; ++o)
    if (out.first_step[static_cast<std::size_t>(o)] >= 0) d.first_ms[static_cast<std::size_t>(o)] = out.first_ms[o];
  d.value = w.actor_only ? 0.0 : DecodeValue(d.first_ms[static_cast<std::size_t>(na)]);
  d.action = FirstActor(w);
  d.decision_step = d.action < 0 ? -1 : out.first_step[static_cast<std::size_t>(d.action)];
  d.hidden_fired = w.net.layers[0].n_fired;
  d.policy.assign(static_cast<std::size_t>(na), 0.0);
  if (d.action < 0) {
    std::fill(d.policy.begin(), d.policy.end(), 1.0 / na);
    return;
  }
  const double t_first = d.first_ms[static_cast<std::size_t>(d.action)];
  const double temp = temperature_ms();
  double total = 0.0;
  for (int a = 0; a < na; ++a) {
    const double t = d.first_ms[static_cast<std::size_t>(a)];
    if (t < 0.0) continue;
    d.policy[static_cast<std::size_t>(a)] = std::exp(-(t - t_first) / temp);
    total += d.policy[static_cast<std::size_t>(a)];
  }
  for (double& p : d.policy) p /= total;
}

namespace {

// The TD actor-critic step of HiddenActorCritic::AccumulateUpdate into a
// first-layer gradient reached by column (input_col(j), dense or sparse) and
// layer 1's dense g1; backward(dloss_dt) runs the spike-time backward pass
// into the same storage.
// With blocks_skipped the backward pass left layer 1's entries outside its
// blocks alone (TopBlocks), so they are still zero and not zeroed again.
template <class InputColumn, class Backward>
void AccumulateUpdateInto(const HiddenActorCritic& ac, HiddenWindow& w, const HiddenDecision& d, int action,
                          double delta, InputColumn&& input_col, Weights& g1, Backward&& backward,
                          bool blocks_skipped) {
  if (w.actor_only) throw std::logic_error("HiddenActorCritic::AccumulateUpdate: an actor-only window cannot learn");
  const HiddenActorCriticParams& p = ac.params();
  const int na = p.n_actions, h = p.n_hidden;
  const double tau_v = ac.model().params().tau_v_ms;
  w.dloss_dt.setZero();

  // Critic: dV/dt = -(V - value_min) / tau_v where the decoding is not
  // clipped. A spike before value_one_ms reads the clipped 1: were it left
  // without a gradient, a critic that fires too early would stay there for
  // good (a dead critic, seen in training), so when the value must fall it
  // moves later with the slope at the clip.
  const double t_c = d.first_ms[static_cast<std::size_t>(na)];
  const bool critic_silent = t_c < 0.0;
  if (!critic_silent && t_c > p.value_one_ms) {
    w.dloss_dt[na] = p.alpha * delta * (-(d.value - p.value_min) / tau_v);
  } else if (!critic_silent && delta < 0.0) {
    w.dloss_dt[na] = p.alpha * delta * (-(p.value_max - p.value_min) / tau_v);
  }

  // Actor: z_b = -t_b / T; dlog pi(a)/dz_b = 1[a=b] - pi_b; dH/dz_b = -pi_b (log pi_b + H).
  if (d.action >= 0) {
    double entropy = 0.0;
    for (const double pb : d.policy)
      if (pb > 0.0) entropy -= pb * std::log(pb);
    const bool late = d.first_ms[static_cast<std::size_t>(d.action)] > p.latency_target_ms;
    for (int b = 0; b < na; ++b) {
      if (d.first_ms[static_cast<std::size_t>(b)] < 0.0) continue;
      const double pb = d.policy[static_cast<std::size_t>(b)];
      double g = delta * ((b == action ? 1.0 : 0.0) - pb);
      if (pb > 0.0) g += p.entropy_bonus * (-pb * (std::log(pb) + entropy));
      w.dloss_dt[b] = p.beta * g * (-1.0 / ac.temperature_ms());
      if (late) w.dloss_dt[b] -= p.latency_weight;
    }
  }
  // Silent neurons have no gradient: push their weights from what fired.
  // The push of the input columns (r times the silent mask: 1 silent, 0
  // fired, + 0 leaves a fired neuron's entry as it is) is handed to the
  // backward pass, which adds it in its own write of each column.
  LayerState& hidden = w.net.layers[0];
  const LayerState& out = w.net.layers[1];
  ColumnPush push;
  if (p.recruit_hidden > 0.0 && hidden.n_fired < 2 * h) {
    hidden.back_push = static_cast<Scalar>(p.recruit_hidden) * hidden.silent;
    push.cols = w.driven;  // the pixels, then the bias neuron
    push.push = hidden.back_push.data();
  }
  if (!backward(w.dloss_dt, push) && push.push != nullptr) {
    for (const std::int32_t j : w.driven) input_col(j) += hidden.back_push;
  }
  // Layer 1 is block-structured: the entries held at zero get no update
  // (the pushes below stay inside the blocks).
  if (!blocks_skipped) {
    g1.topRightCorner(na, h).setZero();
    g1.bottomLeftCorner(1, h).setZero();
  }

  if (p.recruit_output > 0.0) {
    const auto r = static_cast<Scalar>(p.recruit_output);
    for (int o = 0; o <= na; ++o) {
      if (out.first_step[static_cast<std::size_t>(o)] >= 0) continue;
      // A silent critic is only pushed up when the value should rise.
      if (o == na && delta <= 0.0) continue;
      const int lo = o == na ? h : 0;
      for (const Spike& sp : hidden.spikes)
        if (sp.neuron >= lo && sp.neuron < lo + h) g1(o, sp.neuron) += r;
    }
  }
}

}  // namespace

void HiddenActorCritic::AccumulateUpdate(HiddenWindow& w, const HiddenDecision& d, int action, double delta,
                                         std::vector<Weights>& grads, std::vector<std::uint8_t>& touched) const {
  AccumulateUpdateInto(
      *this, w, d, action, delta, [&](int j) { return grads[0].col(j); }, grads[1],
      [&](const Eigen::VectorXd& dloss, const ColumnPush&) {
        AccumulateSpikeTimeGradient(model_, net_, w.net, dloss, grads);
        return false;  // the push is added afterwards
      },
      false);
  for (const Spike& sp : w.net.input.spikes) touched[static_cast<std::size_t>(sp.neuron)] = 1;
  for (const std::int32_t j : w.pixels) touched[static_cast<std::size_t>(j)] = 1;
  if (params_.bias_input) touched[static_cast<std::size_t>(n_pixels_)] = 1;
}

void HiddenActorCritic::AccumulateUpdate(HiddenWindow& w, const HiddenDecision& d, int action, double delta,
                                         SparseColumns& g0, Weights& g1) const {
  AccumulateUpdateInto(
      *this, w, d, action, delta, [&](int j) { return g0.col(j); }, g1,
      [&](const Eigen::VectorXd& dloss, const ColumnPush& push) {
        // Layer 1's blocks (the actors read the actor head, the critic the
        // critic head; AccumulateUpdateInto zeroes the entries outside them).
        const TopBlocks blocks{params_.n_actions, params_.n_hidden};
        AccumulateSpikeTimeGradient(model_, net_, w.net, dloss, g0, std::span<Weights>(&g1, 1), push, blocks);
        return true;
      },
      true);
}

namespace {

// HiddenActorCritic::AccumulateImitation into a first-layer gradient reached
// by column (input_col(j)) and layer 1's dense g1; backward(dloss_dt) runs
// the spike-time backward pass into the same storage.
template <class InputColumn, class Backward>
void AccumulateImitationInto(const HiddenActorCritic& ac, HiddenWindow& w, const HiddenDecision& d, int label,
                             double weight, double temperature_ms, double critic_delta, InputColumn&& input_col,
                             Weights& g1, Backward&& backward) {
  if (w.actor_only) throw std::logic_error("HiddenActorCritic::AccumulateImitation: an actor-only window cannot learn");
  const HiddenActorCriticParams& p = ac.params();
  const int na = p.n_actions, h = p.n_hidden;
  assert(label >= 0 && label < na);
  const double tau_v = ac.model().params().tau_v_ms;
  w.dloss_dt.setZero();
  const double t_c = d.first_ms[static_cast<std::size_t>(na)];
  if (t_c >= 0.0 && t_c > p.value_one_ms) {
    w.dloss_dt[na] = p.alpha * critic_delta * (-(d.value - p.value_min) / tau_v);
  } else if (t_c >= 0.0 && critic_delta < 0.0) {
    w.dloss_dt[na] = p.alpha * critic_delta * (-(p.value_max - p.value_min) / tau_v);
  }
  // Softmax of -t / T over the fired actors (shifted by the earliest).
  double t_min = 1e300;
  for (int b = 0; b < na; ++b) {
    const double t = d.first_ms[static_cast<std::size_t>(b)];
    if (t >= 0.0) t_min = std::min(t_min, t);
  }
  const bool label_fired = d.first_ms[static_cast<std::size_t>(label)] >= 0.0;
  if (t_min < 1e300 && label_fired) {
    double pi[64];
    double total = 0.0;
    for (int b = 0; b < na; ++b) {
      const double t = d.first_ms[static_cast<std::size_t>(b)];
      pi[b] = 0.0;
      if (t >= 0.0) total += (pi[b] = std::exp(-(t - t_min) / temperature_ms));
    }
    for (int b = 0; b < na; ++b) {
      if (d.first_ms[static_cast<std::size_t>(b)] < 0.0) continue;
      const double gb = weight * ((b == label ? 1.0 : 0.0) - pi[b] / total);
      w.dloss_dt[b] = gb * (-1.0 / temperature_ms);
    }
  }
  // The latency push: every fired actor earlier while the decision is late.
  if (p.imitation_latency_weight > 0.0 && d.action >= 0 &&
      d.first_ms[static_cast<std::size_t>(d.action)] > p.latency_target_ms) {
    for (int b = 0; b < na; ++b)
      if (d.first_ms[static_cast<std::size_t>(b)] >= 0.0) w.dloss_dt[b] -= p.imitation_latency_weight * weight;
  }
  backward(w.dloss_dt);
  g1.topRightCorner(na, h).setZero();
  g1.bottomLeftCorner(1, h).setZero();
  const LayerState& hidden = w.net.layers[0];
  const LayerState& out = w.net.layers[1];
  if (!label_fired) {
    const auto r = static_cast<Scalar>(p.imitation_silent_push * weight);
    for (const Spike& sp : hidden.spikes)
      if (sp.neuron < h) g1(label, sp.neuron) += r;
  }
  if (p.recruit_hidden > 0.0 && hidden.n_fired < 2 * h) {
    const auto r = static_cast<Scalar>(p.recruit_hidden);
    for (const std::int32_t j : w.pixels) input_col(j) += r * hidden.silent;
    if (p.bias_input) input_col(ac.n_pixels()) += r * hidden.silent;
  }
  if (p.recruit_output > 0.0 && out.first_step[static_cast<std::size_t>(na)] < 0 && critic_delta > 0.0) {
    const auto r = static_cast<Scalar>(p.recruit_output);
    for (const Spike& sp : hidden.spikes)
      if (sp.neuron >= h && sp.neuron < 2 * h) g1(na, sp.neuron) += r;
  }
}

}  // namespace

void HiddenActorCritic::AccumulateImitation(HiddenWindow& w, const HiddenDecision& d, int label, double weight,
                                            double temperature_ms, double critic_delta, SparseColumns& g0,
                                            Weights& g1) const {
  AccumulateImitationInto(
      *this, w, d, label, weight, temperature_ms, critic_delta, [&](int j) { return g0.col(j); }, g1,
      [&](const Eigen::VectorXd& dloss) {
        AccumulateSpikeTimeGradient(model_, net_, w.net, dloss, g0, std::span<Weights>(&g1, 1));
      });
}

void HiddenActorCritic::AccumulateImitation(HiddenWindow& w, const HiddenDecision& d, int label, double weight,
                                            double temperature_ms, double critic_delta,
                                            std::vector<Weights>& grads) const {
  AccumulateImitationInto(
      *this, w, d, label, weight, temperature_ms, critic_delta, [&](int j) { return grads[0].col(j); }, grads[1],
      [&](const Eigen::VectorXd& dloss) { AccumulateSpikeTimeGradient(model_, net_, w.net, dloss, grads); });
}

void HiddenActorCritic::SetTemperature(double temperature_ms) {
  if (!(temperature_ms >= 0.0 && std::isfinite(temperature_ms))) Reject("temperature_ms", temperature_ms, "must be >= 0");
  temperature_ms_ = temperature_ms;
}

void HiddenActorCritic::ApplyUpdate(const std::vector<Weights>& update, double scale) {
  assert(update.size() == net_.layers.size());
  for (std::size_t l = 0; l < update.size(); ++l) net_.layers[l] += static_cast<Scalar>(scale) * update[l];
  Constrain();
}

void HiddenActorCritic::ApplyUpdate(const std::vector<Weights>& update, double scale,
                                    std::span<const std::uint8_t> touched) {
  assert(update.size() == net_.layers.size());
  assert(touched.size() == static_cast<std::size_t>(net_.layers[0].cols()));
  // Untouched columns receive + 0 and were clipped already: left alone.
  const auto s = static_cast<Scalar>(scale);
  const auto in_max = static_cast<Scalar>(params_.w_in_max);
  Weights& w0 = net_.layers[0];
  for (std::size_t c = 0; c < touched.size(); ++c) {
    if (!touched[c]) continue;
    const auto j = static_cast<Eigen::Index>(c);
    w0.col(j) = (w0.col(j) + s * update[0].col(j)).cwiseMax(-in_max).cwiseMin(in_max);
  }
  net_.layers[1] += s * update[1];
  ConstrainOutput();
}

void HiddenActorCritic::ApplyUpdate(const SparseColumns& g0, const Weights& g1, double scale) {
  assert(g0.rows() == net_.layers[0].rows() && g0.cols() == net_.layers[0].cols());
  // The same expression per column as the dense-with-touched call: the same weights.
  const auto s = static_cast<Scalar>(scale);
  const auto in_max = static_cast<Scalar>(params_.w_in_max);
  Weights& w0 = net_.layers[0];
  for (int k = 0; k < g0.n_touched(); ++k) {
    const auto j = static_cast<Eigen::Index>(g0.touched()[static_cast<std::size_t>(k)]);
    w0.col(j) = (w0.col(j) + s * g0.stored(k)).cwiseMax(-in_max).cwiseMin(in_max);
  }
  net_.layers[1] += s * g1;
  ConstrainOutput();
}

}  // namespace spikefly::snn
