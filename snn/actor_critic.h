// The temporal-coding spiking actor-critic (docs/design.md §2-3): one layer of
// spike-driven neurons over the input neurons, the first n_critic of which
// are the critic (value = mean of their decoded first spikes) and the next
// n_actions the actor (one neuron per action). It knows nothing of any task:
// it takes which inputs are driven and which actions are allowed, and gives
// back values, a policy and TD(0) weight updates.
#ifndef SPIKEFLY_SNN_ACTOR_CRITIC_H_
#define SPIKEFLY_SNN_ACTOR_CRITIC_H_

#include <cstdint>
#include <random>
#include <span>
#include <vector>

#include "snn/lif.h"
#include "snn/network.h"

namespace spikefly::snn {

// Learning and decoding parameters of the actor-critic (docs/design.md §1, Table 1;
// the last group is what spikefly adds to the reference method).
struct ActorCriticParams {
  int n_critic = 10;                 // critic neurons; the value is their mean
  double gamma = 0.9;                // discount
  double alpha = 0.01;               // critic learning rate
  double beta = 0.01;                // actor learning rate
  double critic_w_min = 0.0;         // critic weights are clipped to [min, max]
  double critic_w_max = 3.0;         // after every update
  double actor_w_min = 0.1;          // actor weights are clipped to [min, max]
  double actor_w_max = 0.35;         // after every update
  double critic_init_min = 0.10;     // initial critic weights ~ U(min, max)
  double critic_init_max = 0.18;
  double actor_init_min = 0.20;      // initial actor weights ~ U(min, max)
  double actor_init_max = 0.30;
  // Silent neurons have no gradient; the authors' stand-ins (net3-3-3.py):
  double silent_critic_slope = 2.5;  // dv/dW of a silent critic neuron, times alpha * delta_c
  double silent_actor_slope = 1.0;   // dlog pi/dW of a silent actor that was the chosen move
                                     // (all allowed actors silent, move drawn uniformly), times
                                     // beta * delta
  bool per_neuron_td = true;         // each critic neuron learns from its own TD error
                                     // r + gamma v_c(s') - v_c(s) (the authors'); false: the mean's
  double recruit = 0;                // spikefly's alternative for silent neurons: this push per visit
                                     // to every silent critic and allowed actor neuron, whatever the
                                     // TD error (0 = off, the authors' rules alone)
  // --- beyond the reference ---
  double value_one_ms = 0;           // > 0: value = min(1, exp(-(t* - value_one_ms)/tau_v)),
                                     // so a spike at value_one_ms or earlier is worth 1.0
  double policy_temperature_ms = 0;  // > 0: pi ~ exp(-t_a / T) instead of exp(-t_a / tau_v)
  double entropy_bonus = 0;          // weight of the policy-entropy gradient in the actor update
  double uniform_prior = 0;          // weight of the pull towards the uniform policy over the
                                     // allowed actions, sum_a u_a log pi_a (= -KL(u || pi) + c)
  bool learn_saturated = false;      // a critic neuron decoded at the clip (value 1) whose TD error asks
                                     // for less takes the unclipped slope -1/tau_v (false: no gradient there)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, ActorCriticParams>
void VisitFields(Params& p, Visitor&& v) {
  v("n_critic", p.n_critic, "critic neurons; the value is their mean");
  v("gamma", p.gamma, "discount");
  v("alpha", p.alpha, "critic learning rate");
  v("beta", p.beta, "actor learning rate");
  v("critic_w_min", p.critic_w_min, "lower clip of critic weights");
  v("critic_w_max", p.critic_w_max, "upper clip of critic weights");
  v("actor_w_min", p.actor_w_min, "lower clip of actor weights");
  v("actor_w_max", p.actor_w_max, "upper clip of actor weights");
  v("critic_init_min", p.critic_init_min, "initial critic weights ~ U(min, max)");
  v("critic_init_max", p.critic_init_max, "initial critic weights ~ U(min, max)");
  v("actor_init_min", p.actor_init_min, "initial actor weights ~ U(min, max)");
  v("actor_init_max", p.actor_init_max, "initial actor weights ~ U(min, max)");
  v("silent_critic_slope", p.silent_critic_slope,
    "stand-in dv/dW of a silent critic neuron (times alpha * its TD error), as the authors");
  v("silent_actor_slope", p.silent_actor_slope,
    "stand-in dlog pi/dW of a silent actor neuron that was the chosen move (times beta * TD error)");
  v("per_neuron_td", p.per_neuron_td,
    "each critic neuron learns from its own TD error r + gamma v_c(s') - v_c(s); false: from the mean's");
  v("recruit", p.recruit,
    "push per visit to every silent critic and allowed actor neuron, whatever the TD error (0 = off, the authors')");
  v("value_one_ms", p.value_one_ms,
    "> 0: value = min(1, exp(-(t* - value_one_ms)/tau_v)); 0: exp(-t*/tau_v) as the reference");
  v("policy_temperature_ms", p.policy_temperature_ms,
    "> 0: policy ~ exp(-t_a/T) (sharper readout); 0: exp(-t_a/tau_v) as the reference");
  v("entropy_bonus", p.entropy_bonus, "weight of the policy-entropy gradient in the actor update");
  v("uniform_prior", p.uniform_prior,
    "weight of the pull towards the uniform policy, sum_a u_a log pi_a: keeps equally good moves alive");
  v("learn_saturated", p.learn_saturated,
    "a critic neuron decoded at 1 (before value_one_ms) whose TD error asks for less takes the slope -1/tau_v");
}

// Throws std::invalid_argument "<field>: ..." for unusable parameters.
void Validate(const ActorCriticParams& p);

// What one decision window gives: values, policy and first spikes. Made
// once by ActorCritic::MakeDecision and refilled by every Decide.
struct Decision {
  double value = 0.0;               // critic: mean decoded value
  std::vector<double> values;       // (n_critic) each critic neuron's decoded value
  std::vector<double> policy;       // (n_actions) pi(a|s); 0 for disallowed actions
  std::vector<double> first_ms;     // (n_outputs) interpolated first spikes, -1 = silent
  int decision_step = -1;           // grid step of the first allowed actor spike, -1 if none
  Eigen::VectorXd dloss_dt;         // (n_outputs) scratch of AccumulateUpdate
};

// The model: parameters, neuron model and the weights, (n_critic +
// n_actions) x n_inputs. Rows [0, n_critic) are the critic.
class ActorCritic {
 public:
  ActorCritic(const LifParams& lif, const ActorCriticParams& params, int n_inputs, int n_actions);

  // Draws the initial weights from the parameters' ranges.
  void InitWeights(std::mt19937_64& rng);

  const LifModel& model() const { return model_; }
  const ActorCriticParams& params() const { return params_; }
  const Network& network() const { return net_; }
  // Replaces the weights (shape checked); clips them to their ranges.
  void SetWeights(const Weights& w);
  const Weights& weights() const { return net_.layers[0]; }
  int n_inputs() const { return net_.n_inputs(); }
  int n_actions() const { return n_actions_; }

  // Decoded value of a critic spike at t_ms (-1 = silent -> 0).
  double DecodeValue(double t_ms) const;

  // Runs one window with `driven` inputs on; `allowed[a]` masks actions.
  // Uses (and leaves its spikes in) `state`, made by MakeState(), and writes
  // the result into `out`, made by MakeDecision(): allocates nothing.
  void Decide(NetworkState& state, std::span<const int> driven, std::span<const std::uint8_t> allowed,
              Decision& out) const;
  NetworkState MakeState() const { return MakeNetworkState(model_, net_); }
  Decision MakeDecision() const;

  // Fills `deltas` (n_critic) with the TD errors of the transition from
  // decision `d` with `reward` to decision `next` (nullptr: terminal, value
  // 0): delta_c = r + gamma v_c(s') - v_c(s) with per_neuron_td, else every
  // entry is the mean's r + gamma V(s') - V(s).
  void TdErrors(const Decision& d, double reward, const Decision* next, std::span<double> deltas) const;

  // Adds to `update` (shaped like weights()) the TD(0) actor-critic update
  // for the decision `d` just made in `state`, with each critic neuron's TD
  // error `critic_deltas` (n_critic, from TdErrors) and the actor's
  // delta = their mean:
  //   critic c: alpha * delta_c * dv_c/dW  (silent: dv_c/dW := silent_critic_slope),
  //   actor:    beta * (delta * dlog pi(a)/dtheta + entropy_bonus * dH/dtheta
  //                     + uniform_prior * d(sum_a u_a log pi_a)/dtheta);
  //             when every allowed actor was silent, only the chosen one moves,
  //             by beta * delta * silent_actor_slope;
  //   plus `recruit` on every silent critic and allowed actor neuron.
  // With `action_deltas` (the TD error each action would have had, where the
  // task can tell) the actor step is the expectation over the policy,
  //   beta * sum_a pi_a delta_a dlog pi_a/dtheta
  // (all-action / expected policy gradient): no sampling noise, so equally
  // good actions are not driven apart. The critic step stays the sampled one.
  // `actor_baseline` is subtracted from the actor's delta (not the critic's):
  // a constant baseline leaves the expected policy gradient unchanged but
  // removes the drift a biased critic causes where weights sit at a clip.
  // Uses d's scratch; allocates nothing.
  void AccumulateUpdate(NetworkState& state, Decision& d, std::span<const std::uint8_t> allowed, int action,
                        std::span<const double> critic_deltas, std::vector<Weights>& update,
                        std::span<const double> action_deltas = {}, double actor_baseline = 0.0) const;

  // A training schedule: learning rates alpha, beta scaled by rate_scale,
  // and the policy temperature (0 = the parameters' own).
  void SetSchedule(double rate_scale, double temperature_ms);
  // The policy readout's temperature in force (ms).
  double temperature_ms() const;

  // weights += update, then clip every block to its range.
  void ApplyUpdate(const std::vector<Weights>& update);

 private:
  void Clip(Weights& w) const;

  LifModel model_;
  ActorCriticParams params_;
  int n_actions_;
  Network net_;
  double rate_scale_ = 1.0;
  double temperature_override_ms_ = 0.0;
};

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_ACTOR_CRITIC_H_
