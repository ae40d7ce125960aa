// Window crossing learned from Bullet flights (DESIGN.md §4-5, paper §4.2,
// issue 12). A flight: the camera image goes through Canny + contours, the
// perceived state is coded into the input neurons of the spiking
// actor-critic (the gridworld's one-layer network, snn/actor_critic.h), its
// move is flown by the UAV's controller in the wind, and once the window is
// perceived straight ahead the UAV aligns and flies through it (+1), or
// touches the wall or frame (-1); each move costs episode.move_cost.
//
// Training runs batches of flights on the thread pool against one snapshot
// of the weights, the per-flight updates reduced in flight order
// (GradientReducer), then applied: the same seed gives the same weights
// whatever the number of threads. TD(0) between consecutive decisions of a
// flight (a move, and the forced final pass when it leads to the centre,
// is one transition):
//   delta_i = r_i + gamma V(s_{i+1}) - V(s_i),   V(end of flight) = 0.
// The actor starts from the gridworld-trained actor (destination the
// centre; training.init_gridworld) or from scratch. The same engine flies
// the baselines on the same placements: the gridworld-trained actor without
// flight training, a scripted proportional centring controller and an
// oracle that knows where the window is.
#ifndef SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_
#define SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_

#include <array>
#include <cstdint>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "scenarios/window_crossing.h"
#include "server/engine/ball_agents.h"
#include "server/engine/gradient_reduce.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/thread_pool.h"
#include "server/engine/trainer.h"

namespace spikefly::engine {

struct WindowTrainingParams {
  int episodes_per_batch = 16;   // flights against one weight snapshot, then one update
  int threads = 2;               // worker threads (the results do not depend on it)
  int input_code = 1;            // 0: the perceived cell (one-hot) + "not found"; 1: also where in its cell
                                 // the window is (4 neurons) and "low confidence" (1)
  double offset_threshold_cells = 0.2;  // code 1: a sub-cell neuron fires beyond this offset from the cell centre
  double low_confidence = 0.5;   // code 1: the low-confidence neuron fires below this perception confidence
  int init_gridworld = 1;        // 1: start from the gridworld-trained actor (transfer); 0: from scratch
  int gridworld_sweeps = 0;           // sweeps of the gridworld actor trained first (transfer and the
                                      // gridworld baseline); 0: the gridworld method's default
  double rate_end_scale = 0.3;   // learning rates decay geometrically to this fraction by the end
  double policy_temperature_ms = 5;  // the exploring policy's temperature in flight (pi ~ exp(-t_a / T))
  double temperature_start_ms = 0;  // > 0: the temperature anneals from this to policy_temperature_ms
  double uniform_prior = 0.0;    // the flight agent's pull towards the uniform policy (the gridworld preset's 0.005
                                 // flattens the policy when flights give no all-action gradient to balance it)
  double update_scale = 0.05;    // a batch's summed update is applied times this * 16 / episodes_per_batch
  double max_update_norm = 0.05;  // > 0: a batch's update is scaled down to at most this L2 norm (first-spike
                                  // gradients blow up where a neuron barely reaches threshold)
  int raster_every = 5;          // publish a raster and a sampled flight's decisions every N batches (0 = never)
  int eval_every = 0;            // evaluate on held-out placements every N batches (0 = never)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowTrainingParams>
void VisitFields(Params& p, Visitor&& v) {
  v("episodes_per_batch", p.episodes_per_batch, "flights against one weight snapshot, then one update");
  v("threads", p.threads, "worker threads (the results do not depend on it)");
  v("input_code", p.input_code,
    "0: perceived cell one-hot + not-found; 1: + where in the cell the window is (4) + low confidence (1)");
  v("offset_threshold_cells", p.offset_threshold_cells, "code 1: sub-cell neurons fire beyond this offset (cells)");
  v("low_confidence", p.low_confidence, "code 1: the low-confidence neuron fires below this confidence");
  v("init_gridworld", p.init_gridworld, "1: start from the gridworld-trained actor (transfer); 0: from scratch");
  v("gridworld_sweeps", p.gridworld_sweeps,
    "sweeps of the gridworld actor trained first (transfer, gridworld baseline); 0: the method's default");
  v("rate_end_scale", p.rate_end_scale, "learning rates decay geometrically to this fraction by the end");
  v("policy_temperature_ms", p.policy_temperature_ms, "the exploring policy's temperature in flight: pi ~ exp(-t_a/T)");
  v("temperature_start_ms", p.temperature_start_ms, "> 0: the temperature anneals from this to policy_temperature_ms");
  v("uniform_prior", p.uniform_prior, "the flight agent's pull towards the uniform policy (gridworld.agent's is not used)");
  v("update_scale", p.update_scale, "a batch's summed update is applied times this * 16 / episodes_per_batch");
  v("max_update_norm", p.max_update_norm, "> 0: a batch's update is scaled down to at most this L2 norm");
  v("raster_every", p.raster_every, "publish a raster and a sampled flight every N batches (0 = never)");
  v("eval_every", p.eval_every, "evaluate on held-out placements every N batches (0 = never)");
}
void Validate(const WindowTrainingParams& p);

// Everything a window run is configured by.
struct WindowConfig {
  GridworldConfig gridworld;  // the gridworld actor (destination forced to (2, 2)) and the flight agent's
                              // neuron model and learning parameters (lif, agent)
  scenarios::WindowCrossingParams scenario;
  WindowTrainingParams training;
  scenarios::WindowScriptedParams scripted;  // the scripted baseline
  int placements = 500;       // held-out placements of an evaluation
};
nlohmann::json ToJson(const WindowConfig& c);
// Defaults overridden by {"gridworld": {...}, "scenario": {group: {...}}, "training": {...},
// "scripted": {...}, "placements": N}; validated, errors name the field.
WindowConfig WindowConfigFromJson(const nlohmann::json& overrides);
std::int64_t WindowDefaultEpisodes();

// Input neurons of a code: 25 cells, "not found", then code 1's extras.
int WindowInputs(int input_code);

// Who flies: the spiking actor (its input code; the gridworld actor has 25
// inputs and no "not found"), the scripted controller or the oracle.
enum class WindowPilot { kSpiking, kGridworld, kScripted, kOracle };

// What one flight gave.
struct WindowFlight {
  bool success = false;
  bool contact = false;
  bool lost = false;           // perception found no window and the pilot could not go on
  bool truncated = false;
  int moves = 0;
  int optimal_moves = 0;
  int looks = 0;               // observations a decision was taken on
  int perception_errors = 0;   // ... whose perceived state was not the geometric one (or not found)
  int decisions = 0;           // spiking decisions
  double decision_ms_sum = 0;
  double episode_return = 0;
  double duration_ms = 0;      // simulated flight time to the end
};

// What a sampled flight shows on the live stream.
struct WindowSample {
  nlohmann::json trajectory = nlohmann::json::array();
  nlohmann::json window;
  nlohmann::json decisions = nlohmann::json::array();
  nlohmann::json raster;       // of the first decision
};

// Aggregate over flights.
struct WindowEvaluation {
  int episodes = 0;
  double success_rate = 0, contact_rate = 0, lost_rate = 0, moves_ratio = 0, mean_moves = 0, mean_optimal_moves = 0;
  double perception_error_rate = 0, mean_return = 0, mean_duration_ms = 0, mean_decision_ms = 0;
  nlohmann::json ToJson() const;
};
WindowEvaluation Aggregate(std::span<const WindowFlight> flights);

class WindowTrainer final : public Trainer {
 public:
  // Trains the gridworld actor (the preset's sweeps, ~0.2 s) first; the
  // flight budget is `episodes`.
  WindowTrainer(std::uint64_t seed, const WindowConfig& config, std::int64_t episodes);

  std::string scenario() const override { return "window"; }
  nlohmann::json config() const override;
  std::int64_t units_done() const override { return episodes_done_; }
  std::int64_t units_total() const override { return episodes_; }
  nlohmann::json Advance(EventSink& sink) override;
  nlohmann::json Summary() const override;
  std::string SaveCheckpoint() const override;
  void LoadCheckpoint(std::string_view bytes) override;
  WeightsExport ExportWeights() const override;
  // The flight-trained actor on `placements` held-out placements of seed.
  nlohmann::json Evaluate(std::uint64_t seed) const override;

  // A pilot on `episodes` held-out placements of `seed` (the same placements for every pilot).
  WindowEvaluation EvaluatePilot(WindowPilot pilot, std::uint64_t seed, int episodes) const;
  // Evaluate plus the baselines {"gridworld", "scripted", "oracle"} on the same placements.
  nlohmann::json EvaluateWithBaselines(std::uint64_t seed) const;
  // Loads exported weights: a gridworld export (the actor with destination
  // (2, 2)) becomes the gridworld baseline and, under init_gridworld, the
  // flight agent's start; a window export is the flight agent itself.
  void ImportWeights(const WeightsExport& w);
  const snn::ActorCritic& agent() const { return agent_; }
  const GridworldTrainer& gridworld() const { return grid_; }
  double wall_s() const { return wall_s_; }
  void SetReducer(std::unique_ptr<GradientReducer> r) { reducer_ = std::move(r); }

 private:
  void InitFromGridworld();
  WindowFlight Fly(WindowPilot pilot, int worker, std::uint64_t seed, std::mt19937_64* explore, AgentGradient* g,
                   WindowSample* sample) const;

  std::uint64_t seed_;
  WindowConfig config_;
  std::int64_t episodes_;
  std::int64_t episodes_done_ = 0;
  std::int64_t batches_ = 0;
  double wall_s_ = 0;
  double grid_wall_s_ = 0;
  GridworldTrainer grid_;
  snn::ActorCritic agent_;
  mutable ThreadPool pool_;
  std::unique_ptr<GradientReducer> reducer_;
  mutable std::vector<std::unique_ptr<scenarios::WindowCrossing>> envs_;  // one per worker
  mutable std::vector<std::array<snn::NetworkState, 2>> states_;           // one pair per worker
  std::vector<AgentGradient> grads_;                                       // one per batch slot
  AgentGradient total_;
  std::vector<WindowFlight> results_;
  nlohmann::json last_eval_;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_
