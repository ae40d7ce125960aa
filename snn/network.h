// Simulation of a feed-forward spiking network over one decision window:
// DC-driven input neurons (rate coded) followed by layers of spike-driven
// neurons whose first spike time is their output (temporal coding).
//
// Layers fold their weights into two traces per neuron (docs/design.md §1):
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
  std::vector<std::int32_t> dirty;   // neurons whose v, since or train_start may be off their reset values
  std::vector<std::uint8_t> is_dirty;  // (n_in)
  bool synchronous = true;           // every driven input has been driven since step 0
  // Event-driven windows: the step of the spike that started the present
  // regular train (-1: none; the neuron then relaxes from v at `since`), and
  // the next spike step of each active neuron.
  std::vector<std::int32_t> train_start;  // (n_in)
  std::vector<std::int32_t> next_fire;    // (n_in)
  // Scratch of the backward pass (AccumulateSpikeTimeGradient with a
  // ColumnPush): -1 outside it.
  std::vector<std::int32_t> back_mark;    // (n_in)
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
  Vector back_col;                 // (n_out) scratch of the backward pass: one column of dL/dW
  Eigen::VectorXd back_f;          // (n_out) scratch of the backward pass: crossing fraction f of each first spike
  Eigen::VectorXd back_scale;      // (n_out) ... adjoint * dt / max(dV, min_dV)
  std::vector<double> back_terms;  // (8 n_out) scratch of the backward pass: per-spike kernel coefficients
  Vector back_push;                // (n_out) scratch of the learning step: a push added to some input columns
  // exp(-(step * dt - time_ms) / tau0) and the same for tau1 of each first
  // spike: how much of it a downstream trace has lost when it is integrated
  // at the end of its step (1 for on-grid spikes). Valid if fired, in every
  // layer below another (the only readers are the layer above and the
  // backward pass of the layer above); the one-layer shortcut of RunWindow
  // does not compute them.
  Eigen::VectorXd decay0_at;       // (n_out)
  Eigen::VectorXd decay1_at;       // (n_out)

  // Scratch of the event-driven solver (RunWindowEventDriven). Between two
  // steps at which the layer integrates presynaptic spikes its traces only
  // decay, so they are kept at `ref_step` and V(n) is evaluated in closed
  // form; `v` is then the potential tested at ref_step.
  std::int32_t ref_step = -1;
  bool frozen = false;                   // every neuron fired: the traces stop (as stepping leaves them)
  bool cand_valid = false;               // the candidate crossings below are up to date
  std::int32_t cand_horizon = -1;        // ... for steps up to this one
  std::int32_t cand_count = 0, cand_pos = 0;
  std::vector<std::int32_t> cand_neuron; // (n_out) neurons that cross before the horizon, by step then index
  std::vector<std::int32_t> cand_step;   // (n_out) their crossing steps
  Vector search_u0, search_u1;           // (n_out) traces of the silent neurons, compacted
  std::vector<std::int32_t> search_idx;  // (n_out)
  std::vector<std::int32_t> search_k;    // (n_out) first crossing (steps after ref_step)
  std::vector<std::int32_t> bucket;      // (4 (window steps + 2)) counting sorts by step
  std::vector<std::int32_t> sum_cols;    // (n_pre) the on-grid columns last summed into `add`
  std::int32_t n_sum_cols = -1;
};

// Creates the state of an input population of n_in neurons, able to record
// every spike of a window of the model without allocating.
InputState MakeInputState(const LifModel& model, int n_in);

// Creates the state of a layer with n_out neurons fed by n_pre neurons; with
// window_steps > 0 also the scratch of the event-driven solver.
LayerState MakeLayerState(int n_out, int n_pre = 0, int window_steps = 0);

// Starts a new window at step 0: driven neurons are at rest at i_dc (so they
// fire at step 0), the others at 0; the spike record is cleared.
void ResetInputs(InputState& s);
// The same when the driven neurons are known: `driven` lists exactly the
// neurons whose s.driven flag is set, ascending. Costs what the window
// touched, not the population size.
void ResetInputs(InputState& s, std::span<const std::int32_t> driven);

// Switches the DC stimulus of input `i` on or off from the step `step` on. A
// neuron that turns on relaxes from its present potential towards i_dc.
void SetDriven(const LifModel& model, InputState& s, int i, bool driven, int step);
// SetDriven(model, s, i, false, step) for every i of `inputs` (ascending,
// each driven now), in one pass over the active list.
void SetUndriven(InputState& s, std::span<const std::int32_t> inputs, int step);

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
// The same with the driven inputs listed (ResetInputs(s, driven)).
void ResetWindow(NetworkState& s, std::span<const std::int32_t> driven);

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

// RunWindow by stepping only (no shortcut): the reference implementation.
int RunWindowStepped(const LifModel& model, const Network& net, NetworkState& s,
                     bool stop_early = true);

// How a window is simulated.
enum class WindowSolver {
  kStepped,      // every step of every layer, the reference semantics (StepNetwork)
  kEventDriven,  // from event to event: same grid semantics, closed form in between
};

// When AdvanceWindow stops before its last step.
struct WindowStop {
  bool all_outputs = true;  // every output neuron has fired
  int any_of_first = 0;     // one of outputs [0, any_of_first) has fired (0: unused)
};

// Whether `stop` holds for the state s.
bool StopHolds(const NetworkState& s, const WindowStop& stop);

// Simulates steps s.step + 1 ... last_step, stopping after the first step at
// which `stop` holds (nothing is simulated if it holds already). Returns the
// number of steps simulated. Inputs must not be switched in between (call
// SetDriven between two calls, for the step after the last simulated one).
//
// The event-driven solver gives the state stepping gives (spikes, grid
// steps, interpolated times, crossings, traces, inputs) up to rounding: a
// layer's traces only decay between the steps at which it integrates
// presynaptic spikes, so the potential of neuron i k steps after such a step
// e is V = (u0_i d0^k - u1_i d1^k) / kappa (d1 = d0^4: a quartic in d0^k,
// docs/design.md §1). For every silent neuron that can still reach theta (a bound
// from the quartic's maximum) the first grid step above theta is searched up
// to the layer's next event, vectorised over neurons; the solver then jumps
// from event to event (input spikes, first spikes of a layer feeding the
// next). Work is proportional to the events and to the neuron-steps of
// neurons that may fire, not to all neuron-steps. Small layers above the
// first (at most 64 neurons, as every layer above them) are stepped.
//
// The event-driven solver works on the state's sizes: a state whose layer l
// has fewer neurons than net.layers[l] has rows simulates the sub-network of
// the first rows of every layer (and the first columns of the layer above),
// e.g. one head of a block network; the stepped solver needs the full shape.
int AdvanceWindow(const LifModel& model, const Network& net, NetworkState& s, int last_step,
                  const WindowStop& stop, WindowSolver solver);

// Scratch of FirstOutputSpikeSynchronous, sized once (MakeDecisionScratch):
// nothing is allocated per window.
struct DecisionScratch {
  Vector add;                       // (n0) summed weights of the driven inputs
  Vector tmp;                       // (n0) partial sums
  Vector decay0, decay1;            // (n0) trace factors of the first layer's crossings
  std::vector<std::int32_t> found;  // (n0) crossing steps
  std::vector<std::int32_t> entry;  // (n0) each neuron's entry of the per-step sums
  std::vector<Scalar> response;     // (max_steps + 1) LifModel::train_response in Scalar
  // The train response tables in float for the AVX-512 pass, padded to 32
  // steps, valid for tables_rmax and tables_n_hi (filled on first use; a
  // scratch serves the one model whose tables these are).
  float tables_x32[32] = {}, tables_r32[32] = {};
  const double* tables_rmax = nullptr;
  int tables_n_hi = -1;
  std::vector<Scalar> acc_store;    // per-step sums of the output layer (aligned inside)
  int max_steps = 0;                // last_step + 1 the scratch holds
};

// A scratch for first layers of n0 neurons and stretches of up to max_steps steps.
DecisionScratch MakeDecisionScratch(int n0, int max_steps);

// The greedy decision of a fresh window of a two-layer network whose driven
// inputs all fire one regular train from step 0 (the synchronous start): the
// first step n <= last_step at which some neuron of the second layer (the
// first `out.u0.size()` <= 4 rows of net.layers[1], reading its first n0
// columns; the first layer is the first n0 rows of net.layers[0]) crosses
// theta. Only what that needs is computed: the first layer's crossings
// (the synchronous start's, the same bits), their trace factors in Scalar,
// and the second layer's traces from per-step sums of the crossings' columns
// (four interleaved copies, then one scan over the steps): no spike list,
// no sort, nothing of the first layer's or the inputs' state. The second
// layer's summation order is not stepping's, so its potentials may differ
// from stepping's by rounding (the same steps and interpolated times to
// rounding; EventWindowTest.DecisionWindowsDecideAsTheActorOnlyAndSteppedWindows).
//
// Returns n and leaves `out` reset and holding the first spikes of step n
// (RecordFirstSpike) and *hidden_fired the first layer's neurons fired by
// step n; returns -1 (out untouched) when nothing fires by last_step.
// Requires dt / tau0 < 0.02 (the trace factors' polynomial) and
// last_step < scratch.max_steps.
int FirstOutputSpikeSynchronous(const LifModel& model, const Network& net, int n0,
                                std::span<const std::int32_t> driven, int last_step, DecisionScratch& scratch,
                                LayerState& out, std::int32_t* hidden_fired);

// RunWindow with the event-driven solver only (no synchronous shortcut).
int RunWindowEventDriven(const LifModel& model, const Network& net, NetworkState& s,
                         bool stop_early = true);

// The output layer's first spike times on the step grid (ms), -1 = silent.
// The grid time is the one reported; the interpolated one drives gradients.
inline double FirstSpikeGridMs(const LifModel& model, const LayerState& s, int neuron) {
  const int step = s.first_step[static_cast<std::size_t>(neuron)];
  return step < 0 ? -1.0 : step * model.params().dt_ms;
}

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_NETWORK_H_
