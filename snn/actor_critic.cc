#include "snn/actor_critic.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "snn/gradients.h"
#include "snn/param_checks.h"

namespace spikefly::snn {

using check::NonNegative;
using check::Reject;
using check::RequireRange;

void Validate(const ActorCriticParams& p) {
  if (p.n_critic < 1 || p.n_critic > 1000) Reject("n_critic", p.n_critic, "must be in [1, 1000]");
  if (!(p.gamma >= 0.0 && p.gamma <= 1.0)) Reject("gamma", p.gamma, "must be in [0, 1]");
  NonNegative("alpha", p.alpha);
  NonNegative("beta", p.beta);
  RequireRange("critic_w_min", p.critic_w_min, "critic_w_max", p.critic_w_max);
  RequireRange("actor_w_min", p.actor_w_min, "actor_w_max", p.actor_w_max);
  RequireRange("critic_init_min", p.critic_init_min, "critic_init_max", p.critic_init_max);
  RequireRange("actor_init_min", p.actor_init_min, "actor_init_max", p.actor_init_max);
  check::Positive("critic_w_max", p.critic_w_max);
  NonNegative("value_one_ms", p.value_one_ms);
  NonNegative("silent_critic_slope", p.silent_critic_slope);
  NonNegative("silent_actor_slope", p.silent_actor_slope);
  NonNegative("recruit", p.recruit);
  NonNegative("policy_temperature_ms", p.policy_temperature_ms);
  NonNegative("entropy_bonus", p.entropy_bonus);
  NonNegative("uniform_prior", p.uniform_prior);
}

ActorCritic::ActorCritic(const LifParams& lif, const ActorCriticParams& params, int n_inputs, int n_actions)
    : model_(lif), params_(params), n_actions_(n_actions) {
  Validate(params);
  if (n_inputs < 1) Reject("n_inputs", n_inputs, "must be >= 1");
  if (n_actions < 1) Reject("n_actions", n_actions, "must be >= 1");
  net_.layers.push_back(Weights::Zero(params.n_critic + n_actions, n_inputs));
}

void ActorCritic::InitWeights(std::mt19937_64& rng) {
  Weights& w = net_.layers[0];
  std::uniform_real_distribution<double> critic(params_.critic_init_min, params_.critic_init_max);
  std::uniform_real_distribution<double> actor(params_.actor_init_min, params_.actor_init_max);
  // Row-major draw order, so the weights do not depend on storage order.
  for (int r = 0; r < w.rows(); ++r)
    for (int c = 0; c < w.cols(); ++c)
      w(r, c) = static_cast<Scalar>(r < params_.n_critic ? critic(rng) : actor(rng));
  Clip(w);
}

void ActorCritic::SetWeights(const Weights& w) {
  const Weights& cur = net_.layers[0];
  if (w.rows() != cur.rows() || w.cols() != cur.cols()) {
    std::ostringstream msg;
    msg << "weights: expected " << cur.rows() << " x " << cur.cols() << ", got " << w.rows() << " x "
        << w.cols();
    throw std::invalid_argument(msg.str());
  }
  if (!w.allFinite()) throw std::invalid_argument("weights: every weight must be finite");
  net_.layers[0] = w;
  Clip(net_.layers[0]);
}

double ActorCritic::DecodeValue(double t_ms) const {
  if (t_ms < 0.0) return 0.0;
  return std::min(1.0, std::exp(-(t_ms - params_.value_one_ms) / model_.params().tau_v_ms));
}

Decision ActorCritic::MakeDecision() const {
  Decision d;
  const int n_out = params_.n_critic + n_actions_;
  d.values.assign(static_cast<std::size_t>(params_.n_critic), 0.0);
  d.policy.assign(static_cast<std::size_t>(n_actions_), 0.0);
  d.first_ms.assign(static_cast<std::size_t>(n_out), -1.0);
  d.dloss_dt = Eigen::VectorXd::Zero(n_out);
  return d;
}

void ActorCritic::Decide(NetworkState& state, std::span<const int> driven, std::span<const std::uint8_t> allowed,
                         Decision& d) const {
  assert(static_cast<int>(allowed.size()) == n_actions_);
  assert(d.first_ms.size() == static_cast<std::size_t>(params_.n_critic + n_actions_));
  std::fill(state.input.driven.begin(), state.input.driven.end(), 0);
  for (const int i : driven) state.input.driven[static_cast<std::size_t>(i)] = 1;
  ResetWindow(state);
  RunWindow(model_, net_, state);

  const LayerState& out = state.layers[0];
  const int nc = params_.n_critic;
  const int n_out = nc + n_actions_;
  for (int o = 0; o < n_out; ++o)
    d.first_ms[static_cast<std::size_t>(o)] = out.first_step[static_cast<std::size_t>(o)] < 0 ? -1.0 : out.first_ms[o];
  d.value = 0.0;
  for (int c = 0; c < nc; ++c) {
    d.values[static_cast<std::size_t>(c)] = DecodeValue(d.first_ms[static_cast<std::size_t>(c)]);
    d.value += d.values[static_cast<std::size_t>(c)];
  }
  d.value /= nc;

  // Softmax of -t_a / T over the allowed actions that fired.
  const double temp = temperature_ms();
  std::fill(d.policy.begin(), d.policy.end(), 0.0);
  d.decision_step = -1;
  double t_first = std::numeric_limits<double>::infinity();
  int n_allowed = 0;
  for (int a = 0; a < n_actions_; ++a) {
    if (!allowed[static_cast<std::size_t>(a)]) continue;
    ++n_allowed;
    const double t = d.first_ms[static_cast<std::size_t>(nc + a)];
    if (t >= 0.0) {
      t_first = std::min(t_first, t);
      const int step = out.first_step[static_cast<std::size_t>(nc + a)];
      if (d.decision_step < 0 || step < d.decision_step) d.decision_step = step;
    }
  }
  double total = 0.0;
  if (std::isfinite(t_first)) {
    for (int a = 0; a < n_actions_; ++a) {
      const double t = d.first_ms[static_cast<std::size_t>(nc + a)];
      if (!allowed[static_cast<std::size_t>(a)] || t < 0.0) continue;
      d.policy[static_cast<std::size_t>(a)] = std::exp(-(t - t_first) / temp);
      total += d.policy[static_cast<std::size_t>(a)];
    }
    for (double& pa : d.policy) pa /= total;
  } else if (n_allowed > 0) {
    for (int a = 0; a < n_actions_; ++a)
      if (allowed[static_cast<std::size_t>(a)]) d.policy[static_cast<std::size_t>(a)] = 1.0 / n_allowed;
  }
}

void ActorCritic::TdErrors(const Decision& d, double reward, const Decision* next, std::span<double> deltas) const {
  assert(deltas.size() == static_cast<std::size_t>(params_.n_critic));
  const double gamma = params_.gamma;
  if (!params_.per_neuron_td) {
    std::fill(deltas.begin(), deltas.end(), reward + gamma * (next ? next->value : 0.0) - d.value);
    return;
  }
  for (std::size_t c = 0; c < deltas.size(); ++c)
    deltas[c] = reward + gamma * (next ? next->values[c] : 0.0) - d.values[c];
}

void ActorCritic::AccumulateUpdate(NetworkState& state, Decision& d, std::span<const std::uint8_t> allowed,
                                   int action, std::span<const double> critic_deltas, std::vector<Weights>& update,
                                   std::span<const double> action_deltas, double actor_baseline) const {
  assert(critic_deltas.size() == static_cast<std::size_t>(params_.n_critic));
  const int nc = params_.n_critic;
  const double tau_v = model_.params().tau_v_ms;
  const double temp = temperature_ms();
  const double alpha = params_.alpha * rate_scale_, beta = params_.beta * rate_scale_;
  Eigen::VectorXd& c = d.dloss_dt;
  c.setZero();
  double delta = 0.0;
  for (const double x : critic_deltas) delta += x;
  delta /= nc;

  // Critic: dv/dt = -v / tau_v (0 where the decoding is clipped at 1). A
  // silent neuron takes the stand-in slope, signed by its own TD error.
  for (int o = 0; o < nc; ++o) {
    const double t = d.first_ms[static_cast<std::size_t>(o)];
    const double delta_c = critic_deltas[static_cast<std::size_t>(o)];
    if (t < 0.0) {
      const auto push = static_cast<Scalar>(alpha * delta_c * params_.silent_critic_slope);
      for (const std::int32_t j : state.input.active) update[0](o, j) += push;
      continue;
    }
    const double v = d.values[static_cast<std::size_t>(o)];
    if (v >= 1.0) {
      // At the clip: no gradient, unless the TD error asks for a later spike.
      if (params_.learn_saturated && delta_c < 0.0) c[o] = alpha * delta_c * (-1.0 / tau_v);
      continue;
    }
    c[o] = alpha * delta_c * (-v / tau_v);
  }
  delta -= actor_baseline;
  // Actor: z_b = -t_b / T; dlog pi(a)/dz_b = 1[a=b] - pi_b; dH/dz_b = -pi_b (log pi_b + H).
  double entropy = 0.0;
  for (const double p : d.policy)
    if (p > 0.0) entropy -= p * std::log(p);
  bool any_fired = false;
  int n_allowed = 0;
  for (int b = 0; b < n_actions_; ++b) {
    const double t = d.first_ms[static_cast<std::size_t>(nc + b)];
    if (allowed[static_cast<std::size_t>(b)] && t >= 0.0) any_fired = true;
    n_allowed += allowed[static_cast<std::size_t>(b)] ? 1 : 0;
  }
  if (!any_fired) {
    // Every allowed actor silent, the move drawn uniformly: the chosen one
    // moves with the stand-in slope (the others have nothing to follow).
    if (action >= 0 && allowed[static_cast<std::size_t>(action)]) {
      const auto push = static_cast<Scalar>(beta * delta * params_.silent_actor_slope);
      for (const std::int32_t j : state.input.active) update[0](nc + action, j) += push;
    }
  } else {
    double mean = 0.0;
    if (!action_deltas.empty())
      for (int a = 0; a < n_actions_; ++a)
        mean += d.policy[static_cast<std::size_t>(a)] * action_deltas[static_cast<std::size_t>(a)];
    for (int b = 0; b < n_actions_; ++b) {
      // Silent neurons among fired ones have pi_b = 0 and no gradient.
      if (!allowed[static_cast<std::size_t>(b)] || d.first_ms[static_cast<std::size_t>(nc + b)] < 0.0) continue;
      const double pb = d.policy[static_cast<std::size_t>(b)];
      // Expected over actions: sum_a pi_a delta_a dlog pi_a/dz_b = pi_b (delta_b - mean delta).
      double g = action_deltas.empty() ? delta * ((b == action ? 1.0 : 0.0) - pb)
                                       : pb * (action_deltas[static_cast<std::size_t>(b)] - mean);
      if (pb > 0.0) g += params_.entropy_bonus * (-pb * (std::log(pb) + entropy));
      g += params_.uniform_prior * (1.0 / n_allowed - pb);
      c[nc + b] = beta * g * (-1.0 / temp);
    }
  }
  AccumulateSpikeTimeGradient(model_, net_, state, c, update);

  if (params_.recruit > 0.0) {
    const auto r = static_cast<Scalar>(params_.recruit);
    for (int o = 0; o < nc + n_actions_; ++o) {
      const bool silent = d.first_ms[static_cast<std::size_t>(o)] < 0.0;
      if (!silent || (o >= nc && !allowed[static_cast<std::size_t>(o - nc)])) continue;
      for (const std::int32_t j : state.input.active) update[0](o, j) += r;
    }
  }
}

double ActorCritic::temperature_ms() const {
  if (temperature_override_ms_ > 0) return temperature_override_ms_;
  return params_.policy_temperature_ms > 0 ? params_.policy_temperature_ms : model_.params().tau_v_ms;
}

void ActorCritic::SetSchedule(double rate_scale, double temperature_ms) {
  NonNegative("rate_scale", rate_scale);
  NonNegative("temperature_ms", temperature_ms);
  rate_scale_ = rate_scale;
  temperature_override_ms_ = temperature_ms;
}

void ActorCritic::ApplyUpdate(const std::vector<Weights>& update) {
  net_.layers[0] += update[0];
  Clip(net_.layers[0]);
}

void ActorCritic::Clip(Weights& w) const {
  const int nc = params_.n_critic;
  w.topRows(nc) = w.topRows(nc).cwiseMax(static_cast<Scalar>(params_.critic_w_min))
                      .cwiseMin(static_cast<Scalar>(params_.critic_w_max));
  w.bottomRows(n_actions_) = w.bottomRows(n_actions_)
                                 .cwiseMax(static_cast<Scalar>(params_.actor_w_min))
                                 .cwiseMin(static_cast<Scalar>(params_.actor_w_max));
}

}  // namespace spikefly::snn
