// The two agents trained on ball avoidance by the same engine, behind one
// interface: the spiking hidden-layer actor-critic (snn/hidden_actor_critic.h)
// and a conventional (non-spiking) Eigen MLP actor-critic with the same input
// and hidden sizes. A BallAgent is the model, shared read-only by every worker
// while a batch runs; a BallAgentWorker is one episode's scratch.
//
// The decision clock (1 ms, shared with the physics):
//  * spiking: a window opens on the newest frame's events right after the
//    previous decision; the network is stepped with the physics; the first
//    actor spike decides, its step count is the decision time. For learning
//    the window is simulated on with its inputs frozen (critic value, every
//    actor's time); that costs wall time, not simulated time.
//  * conventional: it needs a fresh frame: a window opens after its previous
//    decision and closes at the next frame, where one forward pass decides.
//    Its decision time is therefore the time to the next frame (one frame
//    period, 32.3 ms at 31 fps; its compute, microseconds, is not added).
#ifndef SPIKEFLY_SERVER_ENGINE_BALL_AGENTS_H_
#define SPIKEFLY_SERVER_ENGINE_BALL_AGENTS_H_

#include <cstdint>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "physics/events.h"
#include "server/engine/trainer.h"
#include "snn/hidden_actor_critic.h"

namespace spikefly::engine {

// The conventional actor-critic: x (pixel had an event: 1, else 0) ->
// tanh hidden (n_hidden per head) -> 3 logits (softmax policy) / 1 value.
struct MlpParams {
  int n_hidden = 256;          // hidden units per head, as the spiking agent
  double alpha = 0.004;        // critic learning rate (the linear value sums 256 units: keep alpha * 256 < 2)
  double beta = 0.03;          // actor learning rate
  double init_in_std = 0.1;    // input -> hidden weights ~ N(0, std)
  double init_out_std = 0.05;  // hidden -> output weights ~ N(0, std)
  double entropy_bonus = 0.0;  // weight of the policy-entropy gradient
  int sparse_input = 0;        // 1: the forward pass sums only the columns of event pixels
                               // (exact; 0 = the conventional dense matrix-vector product)
  double max_grad_norm = 1.0;  // > 0: a batch's update is scaled down to at most this L2 norm
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, MlpParams>
void VisitFields(Params& p, Visitor&& v) {
  v("n_hidden", p.n_hidden, "hidden units per head");
  v("alpha", p.alpha, "critic learning rate");
  v("beta", p.beta, "actor learning rate");
  v("init_in_std", p.init_in_std, "initial input->hidden weights ~ N(0, std)");
  v("init_out_std", p.init_out_std, "initial hidden->output weights ~ N(0, std)");
  v("entropy_bonus", p.entropy_bonus, "weight of the policy-entropy gradient");
  v("sparse_input", p.sparse_input,
    "1: forward pass over the event pixels' columns only (exact); 0: the conventional dense product");
  v("max_grad_norm", p.max_grad_norm, "> 0: a batch's update is scaled down to at most this L2 norm");
}
void Validate(const MlpParams& p);

// A gradient (or update) shaped like an agent's parameter blocks. Block 0
// has one column per input neuron; `touched` marks the columns written,
// so clearing and reducing cost what the episode's input touched.
struct AgentGradient {
  std::vector<snn::Weights> blocks;
  std::vector<std::uint8_t> touched;  // (block 0 columns)

  void Clear();
  // this += other, columns of block 0 in ascending order, other blocks whole.
  void Add(const AgentGradient& other);
  double SquaredNorm() const;
};

// What one decision gives.
struct BallDecision {
  int greedy = -1;               // the action the agent takes when not exploring (-1: none)
  double value = 0.0;            // critic V(s)
  std::vector<double> policy;    // (3) pi(a|s)
  int hidden_active = 0;         // hidden neurons that fired / tanh units with |h| > 0.5
};

class BallAgentWorker;

// The model shared by the workers of a batch.
class BallAgent {
 public:
  virtual ~BallAgent() = default;
  virtual std::string kind() const = 0;  // "snn" or "ann"
  virtual void InitWeights(std::mt19937_64& rng) = 0;
  // A worker with `slots` decision slots (windows kept for the TD(lambda) update).
  virtual std::unique_ptr<BallAgentWorker> MakeWorker(int slots) const = 0;
  virtual AgentGradient MakeGradient() const = 0;
  // weights += scale * g, then the agent's constraints (clips, blocks).
  virtual void Apply(const AgentGradient& g, double scale) = 0;
  // A training schedule's policy temperature (spiking agent; 0 = the parameters').
  virtual void SetTemperature(double) {}
  // Largest L2 norm of a batch update (0 = none).
  virtual double max_grad_norm() const = 0;
  virtual std::vector<Tensor> Tensors() const = 0;
  // Loads tensors made by Tensors() (names and shapes checked).
  virtual void LoadTensors(const WeightsExport& w) = 0;
  // Layer shapes and decoding, for the export's metadata.
  virtual nlohmann::json Describe() const = 0;
};

// One episode's scratch: a fixed number of decision slots, each keeping one
// decision's window (spikes or activations) until its TD(lambda) update,
// which needs the values of the decisions after it.
class BallAgentWorker {
 public:
  virtual ~BallAgentWorker() = default;
  virtual int slots() const = 0;
  // Makes `slot` the current one (Open, Tick, Finish, window_ms, Raster act on it).
  virtual void Select(int slot) = 0;
  // Opens a decision window in the current slot on the newest frame's events.
  virtual void Open(std::span<const physics::PixelEvent> events) = 0;
  // One millisecond of the open window; `frame_ready` with `events`: a new
  // frame arrived at this millisecond. Returns true when the decision is made.
  virtual bool Tick(bool frame_ready, std::span<const physics::PixelEvent> events) = 0;
  // Reads the decision of the current slot; with `learning`, completes what
  // the TD update needs first (the spiking window runs on, inputs frozen).
  virtual const BallDecision& Finish(bool learning) = 0;
  // Adds the actor-critic update of the decision in `slot` for `action`
  // with TD error (or lambda-advantage) `delta`.
  virtual void Learn(int slot, int action, double delta, AgentGradient& g) = 0;
  // Milliseconds since the current window opened.
  virtual int window_ms() const = 0;
  // Spike raster (or activations) of the current slot, for the live view.
  virtual nlohmann::json Raster() const = 0;
};

// The agents, for a camera of n_pixels.
std::unique_ptr<BallAgent> MakeSpikingBallAgent(const snn::LifParams& lif, const snn::HiddenActorCriticParams& p,
                                                int n_pixels);
std::unique_ptr<BallAgent> MakeMlpBallAgent(const MlpParams& p, int n_pixels);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_BALL_AGENTS_H_
