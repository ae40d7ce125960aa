// Simulation of a feed-forward spiking network over one decision window:
// DC-driven input neurons (rate coded) followed by layers of spike-driven
// neurons whose first spike time is their output (temporal coding).
//
// Layers fold their weights into two traces per neuron (DESIGN.md §1):
// u0 = sum_j W_ij a_j and u1 = sum_j W_ij b_j, where a_j, b_j are the slow and
// fast exponential traces of presynaptic neuron j. A step costs O(n_out) plus
// O(n_out) per presynaptic spike, so sparse input is cheap. Nothing is
// allocated after Reset: every buffer is sized from the network's shape.
#ifndef SPIKEFLY_SNN_NETWORK_H_
#define SPIKEFLY_SNN_NETWORK_H_

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "snn/lif.h"

namespace spikefly::snn {

// Weights and traces are single precision: a presynaptic spike reads one
// weight column, so the hot loop is bound by memory traffic, and float halves
// it. Spike times, crossings and the backward pass's bookkeeping stay double.
// The tests also build the library in double (SPIKEFLY_SNN_DOUBLE), where
// gradients can be checked against finite differences to 1e-5.
#ifdef SPIKEFLY_SNN_DOUBLE
using Scalar = double;
#else
using Scalar = float;
#endif
using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;
// Weights of one spike-driven layer, (n_out x n_in). Column-major, so the
// column that a presynaptic spike adds to the traces is contiguous.
using Weights = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic>;

// One spike. `time_ms` is exact for DC-driven inputs (step * dt) and the
// linearly interpolated threshold crossing in ((step - 1) * dt, step * dt] for
// spike-driven neurons; downstream neurons integrate K(t - time_ms). Spike
// times are piecewise continuous in the weights, not continuous: late in the
// window the summed input ripples with the input interval, and where the
// threshold meets the top of a ripple t*(w) jumps to the previous ripple
// (one driven input: up to 15.6 ms, for t* > 260 ms; docs/design.md,
// "Continuity"). Gradients are those of the branch the spike is on.
struct Spike {
  std::int32_t neuron = 0;
  std::int32_t step = 0;
  double time_ms = 0.0;
};

// State of a population of DC-driven input neurons during a window.
struct InputState {
  Eigen::VectorXd v;               // (n_in) DC membrane potential V_dc
  std::vector<std::uint8_t> driven;  // (n_in) 1 while the neuron receives i_dc
  std::vector<std::int32_t> since;   // (n_in) step at which v was last brought up to date
  std::vector<std::int32_t> active;  // driven neurons, ascending; the only ones stepped
  std::vector<Spike> spikes;         // every input spike of the window, in time order
  bool synchronous = true;           // every driven input has been driven since step 0
};

// State of one spike-driven layer during a window (structure of arrays).
struct LayerState {
  Vector u0;                       // (n_out) weighted slow trace
  Vector u1;                       // (n_out) weighted fast trace
  Vector v;                        // (n_out) potential (u0 - u1) / kappa at the last step
  Vector silent;                   // (n_out) 1 until the neuron fires, then 0
  Vector add;                      // (n_out) scratch: columns of this step's on-grid spikes
  Vector v_new;                    // (n_out) scratch: potential at this step
  std::vector<std::int32_t> first_step;  // (n_out) grid step of the first spike, -1 = silent
  Eigen::VectorXd first_ms;        // (n_out) interpolated first spike time (valid if fired)
  Eigen::VectorXd v_before;        // (n_out) V one step before the crossing
  Eigen::VectorXd v_at;            // (n_out) V at the crossing step
  std::int32_t n_fired = 0;
  std::vector<Spike> spikes;       // first spikes, in time order (at most n_out)
  Eigen::VectorXd adjoint;         // (n_out) scratch of the backward pass: dL/dt of each first spike
};

// Creates the state of an input population of n_in neurons, able to record
// every spike of a window of the model without allocating.
InputState MakeInputState(const LifModel& model, int n_in);

// Creates the state of a layer with n_out neurons.
LayerState MakeLayerState(int n_out);

// Starts a new window at step 0: driven neurons are at rest at i_dc (so they
// fire at step 0), the others at 0; the spike record is cleared.
void ResetInputs(InputState& s);

// Switches the DC stimulus of input `i` on or off from the step `step` on. A
// neuron that turns on relaxes from its present potential towards i_dc.
void SetDriven(const LifModel& model, InputState& s, int i, bool driven, int step);

// Advances the inputs to step `step` (steps must be consecutive after a
// reset, starting at 0) and appends the spikes of this step to s.spikes.
void StepInputs(const LifModel& model, InputState& s, int step);

// Clears the layer for a new window.
void ResetLayer(LayerState& s);

// Advances a layer to step `step`: decays its traces, fires the neurons that
// cross theta (first spike only; appended to s.spikes), then integrates the
// presynaptic spikes `pre` emitted at this step, which act from the next step
// on. w is (n_out x n_pre).
void StepLayer(const LifModel& model, const Weights& w, LayerState& s, int step,
               std::span<const Spike> pre);

// A chain of spike-driven layers fed by one input population.
// layers[0] is (n_1 x n_inputs), layers[l] is (n_{l+1} x n_l).
struct Network {
  std::vector<Weights> layers;

  int n_inputs() const { return static_cast<int>(layers.front().cols()); }
  int n_outputs() const { return static_cast<int>(layers.back().rows()); }
};

// Throws std::invalid_argument naming "layers" when the shapes do not chain
// or a weight is not finite.
void Validate(const Network& net);

// Everything that changes while a network runs a window.
struct NetworkState {
  InputState input;
  std::vector<LayerState> layers;
  std::int32_t step = -1;  // last simulated step, -1 before the first
};

// Creates a state for net (validated) sized for a window of the model.
NetworkState MakeNetworkState(const LifModel& model, const Network& net);

// Starts a new window: layers cleared, inputs at rest (ResetInputs).
void ResetWindow(NetworkState& s);

// Simulates the next step of the whole network. Returns true once every
// output neuron has fired.
bool StepNetwork(const LifModel& model, const Network& net, NetworkState& s);

// Simulates from the current step to the end of the window, stopping early
// once every output has fired (when stop_early). Returns the number of steps
// simulated in this call.
//
// A fresh window of a one-layer network whose driven inputs all started at
// step 0 (the gridworld's case) is solved without stepping: every driven
// input then emits the same regular train, so V_i(n) = W_i * S(n) with
// W_i the sum of neuron i's weights from driven inputs and S the response
// to one train (LifModel::TrainResponse), and the first crossing is a
// binary search in the running maximum of S. Same grid semantics, same
// state afterwards (traces, records) as stepping.
int RunWindow(const LifModel& model, const Network& net, NetworkState& s, bool stop_early = true);

// RunWindow by stepping only (no shortcut); for tests and benchmarks.
int RunWindowStepped(const LifModel& model, const Network& net, NetworkState& s,
                     bool stop_early = true);

// The output layer's first spike times on the step grid (ms), -1 = silent.
// The grid time is the one reported; the interpolated one drives gradients.
inline double FirstSpikeGridMs(const LifModel& model, const LayerState& s, int neuron) {
  const int step = s.first_step[static_cast<std::size_t>(neuron)];
  return step < 0 ? -1.0 : step * model.params().dt_ms;
}

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_NETWORK_H_
