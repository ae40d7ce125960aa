// The temporal-coding actor-critic with hidden layers (docs/design.md §2-3, ball
// avoidance): one population of DC-driven input neurons (one per camera
// pixel, plus an optional always-driven bias neuron) feeds two heads,
//   actor:  n_hidden spike-driven hidden neurons -> n_actions outputs,
//   critic: its own n_hidden hidden neurons      -> 1 output (the value).
// Both heads are one two-layer Network whose layers are block-structured:
// layer 0 stacks the actor's and the critic's hidden rows, layer 1 connects
// each output only to its own head's hidden neurons (the other block is held
// at zero), so the inputs are stepped once per millisecond for both heads and
// the exact multi-layer first-spike gradient (gradients.h) serves both.
//
// Decision: the first actor spike decides (the action is that neuron's); its
// grid time is the decision time. For learning, the window is simulated on
// (the inputs frozen) until every output fired or the window ends, which
// gives the critic's value and every actor's time for the policy
//   pi(a) = softmax_a(-t_a / T)   over the actors that fired.
#ifndef SPIKEFLY_SNN_HIDDEN_ACTOR_CRITIC_H_
#define SPIKEFLY_SNN_HIDDEN_ACTOR_CRITIC_H_

#include <cstdint>
#include <random>
#include <span>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "snn/gradients.h"
#include "snn/lif.h"
#include "snn/network.h"

namespace spikefly::snn {

// Shape, decoding and learning parameters of the hidden-layer actor-critic.
struct HiddenActorCriticParams {
  int n_hidden = 256;               // hidden neurons per head (16 x 16)
  int n_actions = 3;                // actor outputs
  int bias_input = 1;               // 1: one extra input neuron driven in every window
  double drive_ms = 32.0;           // an event pixel drives its input for this long from the window's start
  double alpha = 0.05;              // critic learning rate
  double beta = 0.02;               // actor learning rate
  double value_min = -1.0;          // value of a silent critic (decoded 0)
  double value_max = 1.0;           // value of a critic spike at or before value_one_ms (decoded 1)
  double value_one_ms = 5.0;        // decoded = min(1, exp(-(t - value_one_ms) / tau_v))
  double policy_temperature_ms = 1.0;  // pi ~ exp(-t_a / T)
  double entropy_bonus = 0.0;       // weight of the policy-entropy gradient
  double latency_weight = 0.0;      // pushes every fired actor earlier by this (per ms of lateness)
  double latency_target_ms = 10.0;  // ... while the decision time exceeds this
  double w_in_max = 6.0;            // |input -> hidden| weights clipped to this (bias included)
  double w_out_max = 1.0;           // |hidden -> output| weights clipped to this
  double init_in_mean = 0.0;        // input -> hidden weights ~ N(mean, std)
  double init_in_std = 0.3;
  double init_bias_mean = 4.0;      // bias -> hidden weights ~ N(mean, std)
  double init_bias_std = 0.5;
  double init_out_mean = 0.04;      // hidden -> output weights ~ N(mean, std)
  double init_out_std = 0.02;
  double recruit_hidden = 0.001;    // weight push per window from the driven inputs to a silent hidden neuron
  double recruit_output = 0.005;    // weight push per window from the fired hidden neurons to a silent output
  double max_grad_norm = 0.0;       // > 0: a batch's update is scaled down to at most this L2 norm
  int event_driven = 1;             // 1: windows solved from event to event; 0: stepped every dt (the reference)
  // Imitation (AccumulateImitation): a label whose actor stayed silent has
  // no spike time to move; its weights from the fired actor hidden neurons
  // are pushed up by this times the step's weight.
  double imitation_silent_push = 0.01;
  // Imitation: while the decision (the first actor spike) is later than
  // latency_target_ms, every fired actor is pushed earlier by this times the
  // step's weight per ms (the softmax is invariant to a common shift, so
  // without it nothing in the imitation loss pulls the decision early).
  // 0: off (the step without it, bit for bit).
  double imitation_latency_weight = 0.0;
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, HiddenActorCriticParams>
void VisitFields(Params& p, Visitor&& v) {
  v("n_hidden", p.n_hidden, "hidden neurons per head (16x16 = 256)");
  v("n_actions", p.n_actions, "actor outputs");
  v("bias_input", p.bias_input, "1: one extra input neuron driven in every window (a bias)");
  v("drive_ms", p.drive_ms, "an event pixel drives its input neuron this long from the window's start");
  v("alpha", p.alpha, "critic learning rate");
  v("beta", p.beta, "actor learning rate");
  v("value_min", p.value_min, "value of a silent critic (decoded 0)");
  v("value_max", p.value_max, "value of a critic spike at or before value_one_ms (decoded 1)");
  v("value_one_ms", p.value_one_ms,
    "decoded value = min(1, exp(-(t - value_one_ms)/tau_v)); a clipped critic still moves later when delta < 0");
  v("policy_temperature_ms", p.policy_temperature_ms, "policy ~ exp(-t_a/T) over the actors that fired");
  v("entropy_bonus", p.entropy_bonus, "weight of the policy-entropy gradient");
  v("latency_weight", p.latency_weight,
    "pushes every fired actor's spike earlier (same shift for all: the policy is unchanged)");
  v("latency_target_ms", p.latency_target_ms, "... while the decision time exceeds this");
  v("w_in_max", p.w_in_max, "|input->hidden| weights are clipped to this");
  v("w_out_max", p.w_out_max, "|hidden->output| weights are clipped to this");
  v("init_in_mean", p.init_in_mean, "initial pixel->hidden weights ~ N(mean, std)");
  v("init_in_std", p.init_in_std, "initial pixel->hidden weights ~ N(mean, std)");
  v("init_bias_mean", p.init_bias_mean, "initial bias->hidden weights ~ N(mean, std)");
  v("init_bias_std", p.init_bias_std, "initial bias->hidden weights ~ N(mean, std)");
  v("init_out_mean", p.init_out_mean, "initial hidden->output weights ~ N(mean, std)");
  v("init_out_std", p.init_out_std, "initial hidden->output weights ~ N(mean, std)");
  v("recruit_hidden", p.recruit_hidden, "weight push per window from driven inputs to a silent hidden neuron");
  v("recruit_output", p.recruit_output, "weight push per window from fired hidden neurons to a silent output");
  v("max_grad_norm", p.max_grad_norm, "> 0: a batch's update is scaled down to at most this L2 norm");
  v("event_driven", p.event_driven,
    "1: windows solved from event to event (closed form in between, same results); 0: stepped every dt");
  v("imitation_silent_push", p.imitation_silent_push,
    "imitation: a silent label's weights from the fired actor hidden neurons are pushed up by this times the step");
  v("imitation_latency_weight", p.imitation_latency_weight,
    "imitation: while the decision is later than latency_target_ms, every fired actor is pushed earlier by this "
    "times the step's weight (per ms; 0 = off)");
}

// Throws std::invalid_argument "<field>: ..." for unusable parameters.
void Validate(const HiddenActorCriticParams& p);

// What one window gives.
struct HiddenDecision {
  int action = -1;              // the first actor to fire (earliest interpolated time), -1 if none
  int decision_step = -1;       // grid step of that spike, -1 if none fired in the window
  double value = 0.0;           // critic value V(s)
  std::vector<double> policy;   // (n_actions) softmax(-t/T) over fired actors; uniform if none fired
  std::vector<double> first_ms; // (n_actions + 1) interpolated output spikes, -1 = silent; last = critic
  int hidden_fired = 0;         // hidden neurons (both heads) that fired
};

// A window's mutable state plus the scratch of its learning step, sized once.
struct HiddenWindow {
  NetworkState net;
  std::vector<std::int32_t> pixels;  // the driven pixel inputs of this window, ascending
  std::vector<std::int32_t> driven;  // pixels, then the bias neuron
  Eigen::VectorXd dloss_dt;          // (n_actions + 1) scratch
  int drive_steps = 0;
  bool inputs_off = false;
  // The actor head alone (MakeWindow(true)): its state holds the actor's
  // hidden neurons and outputs only; the critic is not simulated.
  bool actor_only = false;
  // A greedy decision window (MakeDecisionWindow): an actor-only window that
  // Decide may solve for the decision alone (FirstOutputSpikeSynchronous).
  bool decision_only = false;
  // Set by Begin on a decision window, cleared once `net` holds the whole
  // window (the event-driven solver ran, or CompleteWindow): while set, only
  // the outputs, net.step and the first layer's n_fired are this window's.
  bool partial = false;
  DecisionScratch decision;          // the decision-only solve's scratch
};

// The model: parameters, neuron model and the two-layer block network.
// layers[0] is (2 n_hidden x n_inputs): rows [0, H) actor, [H, 2H) critic.
// layers[1] is (n_actions + 1 x 2 n_hidden): actor rows read columns [0, H),
// the critic row (last) reads [H, 2H); the other entries are 0.
class HiddenActorCritic {
 public:
  // n_pixels: input neurons fed by the camera; the bias neuron (if any) is
  // input n_pixels.
  HiddenActorCritic(const LifParams& lif, const HiddenActorCriticParams& params, int n_pixels);

  void InitWeights(std::mt19937_64& rng);

  const LifModel& model() const { return model_; }
  const HiddenActorCriticParams& params() const { return params_; }
  const Network& network() const { return net_; }
  int n_pixels() const { return n_pixels_; }
  int n_inputs() const { return net_.n_inputs(); }
  int critic_row() const { return params_.n_actions; }

  // Replaces the weights (shapes checked), re-imposes the block structure and clips.
  void SetWeights(const std::vector<Weights>& layers);

  // A window for learning (both heads). With actor_only (and event_driven):
  // a window for greedy decisions, which simulates the actor head alone
  // (the rows [0, H) of layer 0 and [0, n_actions) of layer 1 are prefixes
  // of the block network's columns, so the same weights serve). Its action,
  // decision step and actors' spike times are bit-identical to a full
  // window's; it cannot Finish or learn, and reads no critic value (0).
  // With event_driven 0 (the stepped reference) it is a full window.
  HiddenWindow MakeWindow(bool actor_only = false) const;
  // An actor-only window for greedy decisions that Decide solves for the
  // decision alone when it can (event-driven, at most 4 actors, the first
  // actor spike before drive_ms: FirstOutputSpikeSynchronous), otherwise as
  // MakeWindow(true). Its action, decision step, hidden_fired and actor spike
  // steps are the actor-only window's; the actors' interpolated times may
  // differ from them by rounding (the output layer's sums are added in
  // another order), so in rare near-ties the action may too. Its hidden and
  // input spikes are left unsolved (CompleteWindow solves them).
  HiddenWindow MakeDecisionWindow() const;
  // Brings a decision window's state to what MakeWindow(true)'s would hold
  // (solving it again with the event-driven solver; e.g. for a raster). A
  // no-op on other windows and on decision windows already complete.
  void CompleteWindow(HiddenWindow& w) const;

  // Opens a window on `pixels` (event pixel indices, any order, duplicates
  // allowed) and the bias neuron.
  void Begin(HiddenWindow& w, std::span<const std::int32_t> pixels) const;
  // Simulates the next step by stepping; returns the grid step simulated.
  // Event inputs are switched off after drive_ms.
  int Step(HiddenWindow& w) const;
  // Simulates on to the first actor spike (the decision) or the end of the
  // window, with the solver of the parameters; returns the last step
  // simulated. The same state as calling Step until FirstActor >= 0.
  int Decide(HiddenWindow& w) const;
  // The earliest actor that has fired so far, or -1.
  int FirstActor(const HiddenWindow& w) const;
  // Simulates on until every output fired or the window ended (not for an
  // actor-only window: std::logic_error).
  void Finish(HiddenWindow& w) const;
  bool ended(const HiddenWindow& w) const { return w.net.step + 1 >= model_.window_steps(); }

  // A decision sized for this model (its vectors allocated once).
  HiddenDecision MakeDecision() const;
  // Reads the decision from a finished (or stopped) window into d (made by
  // MakeDecision); allocates nothing. An actor-only window reads value 0
  // and counts the actor's hidden neurons only.
  void Readout(const HiddenWindow& w, HiddenDecision& d) const;
  // The same into a fresh decision (allocates; for tests and tools).
  HiddenDecision Readout(const HiddenWindow& w) const;

  // Adds to `grads` (shaped like the network) the TD actor-critic step of
  // the decision read from w: alpha * delta * dV/dW for the critic,
  // beta * (delta * dlog pi(action)/dW + entropy + latency terms) for the
  // actor, plus the recruit pushes. `touched` collects the input columns
  // written (for sparse reductions). Allocates nothing.
  void AccumulateUpdate(HiddenWindow& w, const HiddenDecision& d, int action, double delta,
                        std::vector<Weights>& grads, std::vector<std::uint8_t>& touched) const;
  // The same into a sparse first-layer gradient (only the columns the
  // window wrote are stored) and layer 1's dense g1: the same bits in the
  // written columns. Allocates nothing once g0's storage holds the columns.
  void AccumulateUpdate(HiddenWindow& w, const HiddenDecision& d, int action, double delta, SparseColumns& g0,
                        Weights& g1) const;

  // The imitation (behaviour-cloning) step of the decision read from w
  // towards `label`: the critic's TD term as in AccumulateUpdate (alpha *
  // critic_delta * dV/dW), the actor's the cross-entropy step
  //   weight * dlog pi(label)/dW,  pi = softmax(-t / temperature_ms) over the actors that fired,
  // through the exact first-spike-time gradient. A silent label has no
  // spike time: its weights from the fired actor hidden neurons are pushed
  // up by imitation_silent_push * weight (the fired actors are left alone).
  // With imitation_latency_weight > 0 and the decision later than
  // latency_target_ms, the objective also has
  //   - imitation_latency_weight * weight * sum of the fired actors' times.
  // The recruit pushes are AccumulateUpdate's (the silent critic's only when
  // critic_delta > 0). Allocates nothing once g0's storage holds the columns.
  void AccumulateImitation(HiddenWindow& w, const HiddenDecision& d, int label, double weight, double temperature_ms,
                           double critic_delta, SparseColumns& g0, Weights& g1) const;
  // The same into dense gradients (tests): the same bits.
  void AccumulateImitation(HiddenWindow& w, const HiddenDecision& d, int label, double weight, double temperature_ms,
                           double critic_delta, std::vector<Weights>& grads) const;

  // weights += scale * update; block structure and clips re-imposed.
  void ApplyUpdate(const std::vector<Weights>& update, double scale = 1.0);
  // The same when only the input columns c with touched[c] != 0 of
  // update[0] can be nonzero (AccumulateUpdate's `touched`): costs those
  // columns, not the whole input matrix; the same weights as the dense call.
  void ApplyUpdate(const std::vector<Weights>& update, double scale, std::span<const std::uint8_t> touched);
  // The same with the first layer's update sparse: costs its touched columns.
  void ApplyUpdate(const SparseColumns& g0, const Weights& g1, double scale);

  // Decoded value of a critic spike at t_ms (-1 = silent).
  double DecodeValue(double t_ms) const;

  // The policy temperature in force: a schedule's (SetTemperature) or the parameters'.
  double temperature_ms() const { return temperature_ms_ > 0 ? temperature_ms_ : params_.policy_temperature_ms; }
  // Overrides policy_temperature_ms (0 = back to the parameters').
  void SetTemperature(double temperature_ms);

 private:
  void Constrain();
  void ConstrainOutput();  // layer 1's clip and blocks
  // Simulates until `stop` holds or the window ends, switching the event
  // pixels off at drive_ms.
  void RunUntil(HiddenWindow& w, const WindowStop& stop) const;

  LifModel model_;
  HiddenActorCriticParams params_;
  int n_pixels_;
  Network net_;
  double temperature_ms_ = 0.0;
};

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_HIDDEN_ACTOR_CRITIC_H_
