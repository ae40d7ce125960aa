// Window crossing learned from Bullet flights (docs/design.md §4-5, paper §4.2,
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
// centre; training.init_gridworld) or from scratch. Besides the grid moves
// it has diagonal moves (new: flights teach it where to take them) and
// "look again"; its moves centre on the perceived window (docs/scenarios.md). The same engine flies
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
  int input_code = 3;            // 0: the perceived cell (one-hot) + "not found"; 1: also where in its cell
                                 // the window is (4 neurons) and "low confidence" (1); 2: code 0, and when
                                 // not found the dead-reckoned cell fires with "not found"; 3: code 2, and
                                 // when not found and never seen yet, a search input (after 0, 1, 2+ such looks)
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
  double recruit = 0;         // the flight agent's push on silent neurons per visit (the gridworld preset's 0.01)
  int per_neuron_td = 0;         // 1: each critic neuron learns from its own TD error (the authors'); 0: the mean's
  double silent_actor_slope = 0;  // the flight agent's stand-in dlog pi/dW of a silent chosen actor (authors': 1)
  double silent_critic_slope = 2.5;  // the flight agent's stand-in dv/dW of a silent critic neuron (authors': 2.5)
  int bootstrap_truncated = 1;   // 1: a flight out of moves bootstraps on V(last state); 0: treats it as terminal
  double td_baseline_rate = 0.3;   // > 0: the actor's delta is the TD error minus a running mean of past batches'
                                 // TD errors (this rate per batch); 0: the TD error itself
  double update_scale = 0.05;    // a batch's summed update is applied times this * 16 / episodes_per_batch
  double max_update_norm = 0;  // > 0: a batch's update is scaled down to at most this L2 norm (first-spike
                                  // gradients blow up where a neuron barely reaches threshold)
  double max_weight_step = 0.004;    // > 0: each weight moves by at most this per batch (after max_update_norm)
  double critic_rate_scale = 20;  // the flight critic's learning rate is gridworld.agent.alpha times this
  int learn_saturated = 1;       // 1: critic neurons decoded at the clip (value 1) can learn a lower value
  int look_action = 1;           // 1: the agent has an action hover and look again (counts as a move), the last
  int diagonal_moves = 1;        // 1: four diagonal moves (up-left, up-right, down-left, down-right: one move, both
                                 // axes at once) after the four grid moves; learned from flights
  int centring_moves = 1;        // 1: the agent's moves also take out where in its cell the window was seen (they end
                                 // where the window should appear at the next cell's centre); 0: one cell exactly
  int freeze_transferred = 1;    // 1 (with init_gridworld): the moves' weights stay the transferred ones (but on
                                 // the centre cell, the gridworld's terminal); the critic and "look again" learn
  int forward_on_memory = 1;     // codes 2, 3: the window lost with the dead-reckoned cell the centre: fly through
                                 // on the last sighting (corrected by odometry) instead of deciding there
  int search_looks = 0;          // code 3: with the window never seen, look again this many times first (at most 2)
  int search_move = 1;           // code 3: ... then this move starts as the favourite (0 up, 1 down, 2 left, 3 right,
                                 // 4-7 the diagonals; -1: look again throughout); flights refine it
  int search_sweep = 1;          // code 3: with the window never seen, when the search move is blocked (altitude
                                 // limit) the search turns: its decisions are flown reversed (down <-> up, left <->
                                 // right), so it sweeps back past the start to the other limit
  int search_give_up = 1;        // code 3: with the window never seen, the flight is given up (lost) when the search
                                 // move is blocked with nowhere left to sweep; 0: look again until max_moves
  int mirror_updates = 1;        // 1: each batch's update is averaged with its left-right mirror image (cell (r, c)
                                 // <-> (r, 4 - c), left <-> right): the task is left-right symmetric
  int raster_every = 5;          // publish a raster and a sampled flight's decisions every N batches (0 = never)
  int eval_every = 0;            // evaluate on held-out placements every N batches (0 = never)
  int validate_every = 10;       // validate every N batches (and before the first, and after the last; 0 = never)
  int validation_placements = 100;  // validation placements: their own seed stream, none of them held out
  int keep_best = 1;             // 1 (with validate_every): the run ends with the weights of the best validation
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowTrainingParams>
void VisitFields(Params& p, Visitor&& v) {
  v("episodes_per_batch", p.episodes_per_batch, "flights against one weight snapshot, then one update");
  v("threads", p.threads, "worker threads (the results do not depend on it)");
  v("input_code", p.input_code,
    "0: perceived cell one-hot + not-found; 1: + where in the cell the window is (4) + low confidence (1); "
    "2: code 0, and when not found the dead-reckoned cell (last perceived, moved by the moves since) fires too; "
    "3: code 2, and when not found and never seen in the flight, a search input (after 0, 1, 2+ such looks)");
  v("offset_threshold_cells", p.offset_threshold_cells, "code 1: sub-cell neurons fire beyond this offset (cells)");
  v("low_confidence", p.low_confidence, "code 1: the low-confidence neuron fires below this confidence");
  v("init_gridworld", p.init_gridworld, "1: start from the gridworld-trained actor (transfer); 0: from scratch");
  v("gridworld_sweeps", p.gridworld_sweeps,
    "sweeps of the gridworld actor trained first (transfer, gridworld baseline); 0: the method's default");
  v("rate_end_scale", p.rate_end_scale, "learning rates decay geometrically to this fraction by the end");
  v("policy_temperature_ms", p.policy_temperature_ms, "the exploring policy's temperature in flight: pi ~ exp(-t_a/T)");
  v("temperature_start_ms", p.temperature_start_ms, "> 0: the temperature anneals from this to policy_temperature_ms");
  v("uniform_prior", p.uniform_prior, "the flight agent's pull towards the uniform policy (gridworld.agent's is not used)");
  v("recruit", p.recruit, "the flight agent's push on silent critic and allowed actor neurons per visit (0 = off)");
  v("per_neuron_td", p.per_neuron_td, "1: each critic neuron learns from its own TD error (the authors'); 0: the mean's");
  v("silent_actor_slope", p.silent_actor_slope,
    "the flight agent's stand-in dlog pi/dW of a chosen actor when every allowed actor was silent (authors': 1)");
  v("silent_critic_slope", p.silent_critic_slope,
    "the flight agent's stand-in dv/dW of a silent critic neuron, times alpha * its TD error (authors': 2.5)");
  v("bootstrap_truncated", p.bootstrap_truncated,
    "1: a flight out of moves bootstraps on the value of its last state; 0: treats it as terminal (V = 0)");
  v("td_baseline_rate", p.td_baseline_rate,
    "> 0: the actor learns from the TD error minus a running mean of past batches' TD errors (this rate per batch)");
  v("update_scale", p.update_scale, "a batch's summed update is applied times this * 16 / episodes_per_batch");
  v("max_update_norm", p.max_update_norm, "> 0: a batch's update is scaled down to at most this L2 norm");
  v("max_weight_step", p.max_weight_step, "> 0: each weight moves by at most this per batch (0 = unbounded)");
  v("critic_rate_scale", p.critic_rate_scale, "the flight critic's learning rate is gridworld.agent.alpha times this");
  v("learn_saturated", p.learn_saturated, "1: critic neurons decoded at the clip (value 1) can learn a lower value");
  v("look_action", p.look_action, "1: an action hover and look again (counts as a move), after the moves");
  v("diagonal_moves", p.diagonal_moves,
    "1: four diagonal moves (up-left, up-right, down-left, down-right) after the grid moves, learned from flights");
  v("centring_moves", p.centring_moves,
    "1: the agent's moves also take out where in its cell the window was seen; 0: exactly one cell");
  v("freeze_transferred", p.freeze_transferred,
    "1 (with init_gridworld): the moves keep the transferred weights (but on the centre cell); critic and look-again learn");
  v("forward_on_memory", p.forward_on_memory,
    "codes 2, 3: window lost with the dead-reckoned cell the centre: fly through on the last sighting (odometry)");
  v("search_looks", p.search_looks, "code 3: with the window never seen, look again this many times first (0-2)");
  v("search_move", p.search_move,
    "code 3: ... then this move starts as the favourite (0 up, 1 down, 2 left, 3 right, 4-7 diagonals; -1: look again)");
  v("search_sweep", p.search_sweep,
    "code 3: window never seen, search move blocked (altitude limit): the search turns (moves flown reversed)");
  v("search_give_up", p.search_give_up,
    "code 3: window never seen, search move blocked with nowhere left to sweep: give the flight up (0: look again)");
  v("mirror_updates", p.mirror_updates,
    "1: each batch's update is averaged with its left-right mirror image (cells (r, c) <-> (r, 4 - c), left <-> right)");
  v("raster_every", p.raster_every, "publish a raster and a sampled flight every N batches (0 = never)");
  v("eval_every", p.eval_every, "evaluate on held-out placements every N batches (0 = never)");
  v("validate_every", p.validate_every,
    "validate every N batches, before the first and after the last (0 = never; nor in runs shorter than N "
    "batches); the score is the mean moves per flight with a failed flight counted as max_moves");
  v("validation_placements", p.validation_placements,
    "validation placements (a seed stream of their own: disjoint from the held-out evaluation's)");
  v("keep_best", p.keep_best, "1 (with validate_every): the run ends with the weights of its best validation score");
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
// Actions of the flight agent: up, down, left, right, then (diagonal_moves)
// up-left, up-right, down-left, down-right, then (look_action) look again.
int WindowActions(const WindowTrainingParams& p);

// Who flies: the spiking actor (its input code; the gridworld actor has 25
// inputs and no "not found"), the scripted controller or the oracle.
// kOracleDiagonal: the oracle with the flight agent's action set (diagonal
// moves, each ending at the true centre of the next cell): the honest optimum in flight.
enum class WindowPilot { kSpiking, kGridworld, kScripted, kOracle, kOracleDiagonal };

// What one flight gave.
struct WindowFlight {
  bool success = false;
  bool contact = false;
  bool lost = false;           // perception found no window and the pilot could not go on
  bool truncated = false;
  int moves = 0;
  int optimal_moves = 0;
  int optimal_moves_diagonal = 0;  // with diagonal moves: the larger of the row and column distances
  int looks = 0;               // observations a decision was taken on
  int perception_errors = 0;   // ... whose perceived state was not the geometric one (or not found)
  int decisions = 0;           // spiking decisions
  double decision_ms_sum = 0;
  double episode_return = 0;
  double duration_ms = 0;      // simulated flight time to the end
  // Diagnostics of the spiking pilot's critic and moves (docs/results.md).
  int not_found_decisions = 0;  // decisions taken with the window not found
  int relooks = 0;              // "look again" decisions
  int reversals = 0;            // moves that undo the previous move (up after down, ...)
  double first_value = 0;       // V(s_0) at the first decision
  double first_return = 0;      // the discounted return that followed it
  double value_error_sq = 0;    // sum over decisions of (V(s_i) - G_i)^2
  double last_td = 0;           // TD error of the flight's last transition
  double td_sum = 0;            // sum of the (mean-value) TD errors of its transitions
  int transitions = 0;          // ... and their number
  // Where the moves went (every pilot): a move is "progress" when the true
  // state's distance to the centre fell; the others by cause, in this order.
  int progress_moves = 0;
  int wasted_relook = 0;        // hover and look again
  int wasted_not_found = 0;     // a grid move taken with the window not found (dead reckoning)
  int wasted_wrong_state = 0;   // a move taken on a perceived state that was not the true one
  int wasted_flight = 0;        // on the true state, but the true state did not follow (wind, under/overshoot)
};

// What a sampled flight shows on the live stream.
struct WindowSample {
  bool full = true;            // false: the decisions only (no camera frame, trajectory or raster): a flight log
  nlohmann::json trajectory = nlohmann::json::array();
  nlohmann::json window;
  nlohmann::json decisions = nlohmann::json::array();
  nlohmann::json raster;       // of the first decision
};

// Aggregate over flights.
struct WindowEvaluation {
  int episodes = 0;
  double success_rate = 0, contact_rate = 0, lost_rate = 0, mean_moves = 0, mean_optimal_moves = 0;
  // Moves flown per optimal move (from the true start cell), summed over the
  // successful flights only (a pilot that gives up early is not flattered);
  // moves_ratio_all is over every flight (the first version's figure).
  double moves_ratio = 0, moves_ratio_all = 0, mean_moves_success = 0;
  // The same over successful flights against the optimum with diagonal moves (max of the row, column distances).
  double moves_ratio_diagonal = 0, mean_optimal_moves_diagonal = 0;
  // Per flight: progress moves and the wasted ones by cause (WindowFlight).
  double mean_progress_moves = 0, mean_wasted_relook = 0, mean_wasted_not_found = 0, mean_wasted_wrong_state = 0,
         mean_wasted_flight = 0;
  double perception_error_rate = 0, mean_return = 0, mean_duration_ms = 0, mean_decision_ms = 0;
  double mean_duration_success_ms = 0;  // simulated time to cross, over the successful flights
  double mean_reversals = 0, mean_not_found_decisions = 0, mean_relooks = 0;
  // The critic against the returns that followed (spiking pilots): by outcome.
  double value_rmse = 0;                                  // over all decisions
  double success_first_value = 0, success_first_return = 0, success_last_td = 0;
  double failure_first_value = 0, failure_first_return = 0, failure_last_td = 0;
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
  // The spiking pilot on `validation_placements` placements of the run's validation stream.
  WindowEvaluation Validate() const;
  // Validation score: mean moves per flight, a flight that did not succeed counted as max_moves (lower is better).
  double ValidationScore(const WindowEvaluation& e) const;
  // The same, also logging every flight (placement, outcome, each decision's perceived and true state,
  // confidence and action) into `log`, one JSON object per flight in placement order.
  // With `camera` each decision also carries its camera frame (PNG) and detected outline.
  WindowEvaluation EvaluatePilot(WindowPilot pilot, std::uint64_t seed, int episodes,
                                 std::vector<nlohmann::json>* log, bool camera = false) const;
  // Evaluate plus the baselines {"gridworld", "scripted", "oracle", "oracle_diagonal"} on the same placements.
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
  WindowEvaluation EvaluateOn(WindowPilot pilot, std::uint64_t seed, std::uint64_t stream, int episodes,
                              std::vector<nlohmann::json>* log, bool camera) const;
  // Validates the weights now; keeps them as the best when they score better (or are the first validated).
  nlohmann::json ValidateAndKeep();
  WindowFlight Fly(WindowPilot pilot, int worker, std::uint64_t seed, std::mt19937_64* explore, AgentGradient* g,
                   WindowSample* sample) const;

  std::uint64_t seed_;
  WindowConfig config_;
  std::int64_t episodes_;
  std::int64_t episodes_done_ = 0;
  std::int64_t batches_ = 0;
  double wall_s_ = 0;
  double td_baseline_ = 0;      // the running mean TD error the actor's delta is taken against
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
  // Keep-best: the best validated weights, their score and batch (-1: none validated yet).
  snn::Weights best_weights_;
  double best_score_ = 0;
  std::int64_t best_batch_ = -1;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_
