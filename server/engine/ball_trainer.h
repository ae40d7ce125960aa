// Training an agent to dodge a thrown ball (docs/design.md §4-5, paper §4.3):
// batches of Bullet episodes on a thread pool against one snapshot of the
// weights, per-episode gradients reduced in episode order, then applied.
// The same engine trains the spiking hidden-layer actor-critic ("snn") and
// the conventional MLP actor-critic ("ann").
//
// TD between consecutive decisions, discounted per elapsed time:
//   delta_i = sum_k g^k r_k + g^dt V(s_{i+1}) - V(s_i),  g = exp(-1 ms / discount_horizon_ms),
// r_k the 1 ms rewards in between and dt the milliseconds between the two
// decisions; the update of decision i uses the TD(lambda) advantage
//   A_i = delta_i + g^dt lambda A_{i+1}
// (lambda = 0: plain TD(0)). The weights are fixed during an episode (they
// change only between batches), so this forward view is exact. Per-time (not per-decision) discounting makes the objective
// the same for agents that decide at different rates: a faster network
// must not see a shorter horizon in seconds. A hit or a passed ball ends
// the episode (V = 0); so does the time limit (rare: the ball passes in ~1 s).
#ifndef SPIKEFLY_SERVER_ENGINE_BALL_TRAINER_H_
#define SPIKEFLY_SERVER_ENGINE_BALL_TRAINER_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "scenarios/ball_avoidance.h"
#include "scenarios/ball_policies.h"
#include "server/engine/ball_agents.h"
#include "server/engine/gradient_reduce.h"
#include "server/engine/thread_pool.h"
#include "server/engine/trainer.h"
#include "snn/hidden_actor_critic.h"

namespace spikefly::engine {

struct BallTrainingParams {
  int episodes_per_batch = 16;        // episodes against one weight snapshot, then one update
  int threads = 2;                    // worker threads (results do not depend on it)
  double discount_horizon_ms = 400;   // per-ms discount exp(-1/horizon)
  double lambda = 0.9;                // TD(lambda) over decisions (0 = TD(0) between consecutive ones)
  int decision_slots = 64;            // decisions kept per episode for the lambda-advantages; the
                                      // lambda-return is truncated every decision_slots - 1 decisions
  double rate_end_scale = 0.1;        // learning rates decay geometrically to this fraction by the end
  double temperature_start_ms = 3.0;  // > 0: the spiking policy's temperature anneals geometrically
                                      // from this to snn.policy_temperature_ms over the run
  int eval_episodes = 200;            // held-out throws of an evaluation
  int eval_every = 0;                 // evaluate every N batches into the metrics (0 = never)
  int raster_every = 10;              // publish a spike raster every N batches (0 = never)
  int validate_every = 25;            // > 0: every N batches, greedy success on validation throws
                                      // (their own seed stream, never the evaluation's)
  int validation_episodes = 100;      // throws of a validation
  int keep_best = 1;                  // 1: the run ends on the weights that validated best (early stopping)
  int reference_levels = 1;           // 1: measure the oracle and blind-best on the validation throws (score)
  std::int64_t curriculum_episodes = 0;  // the first N training throws come from the `curriculum` scenario
  // Imitation warm start (docs/results.md, "Fourth wave"): the first N
  // training throws learn the planning oracle's action (it knows the true
  // ball state: a teacher for the network, which sees only its camera),
  // DAgger-style: each decision of the agent is labelled with what the
  // oracle would do from the true state at that millisecond; a share of the
  // throws (linearly from imitation_oracle_start to imitation_oracle_end)
  // is flown by the oracle itself, the others by the agent's own policy.
  // The critic learns its usual TD(lambda) target on those flights.
  std::int64_t imitation_episodes = 0;
  double imitation_rate = 0.02;           // weight of the actor's cross-entropy step per decision
  double imitation_temperature_ms = 1.0;  // pi = softmax(-t / T) of the imitation loss (spiking agent)
  double imitation_oracle_start = 1.0;    // share of imitation throws the oracle flies, at the start
  double imitation_oracle_end = 0.0;      // ... at the end of the imitation phase
  int imitation_home = 1;                 // 1: with 4 actions the oracle's fly-back is labelled `home`
  double imitation_hover_weight = 1.0;    // the step of a `hover` label is scaled by this (hover is most labels)
  double imitation_margin_m = 0.03;       // the teacher oracle's safety margin (the reference oracle's: 0.03)
  // Who labels: "oracle" (the true ball state) or "camera" (CameraPolicy:
  // the agent's own events and odometry, so its labels are realisable).
  std::string imitation_teacher = "oracle";
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallTrainingParams>
void VisitFields(Params& p, Visitor&& v) {
  v("episodes_per_batch", p.episodes_per_batch, "episodes against one weight snapshot, then one update");
  v("threads", p.threads, "worker threads (the results do not depend on it)");
  v("discount_horizon_ms", p.discount_horizon_ms, "TD discount per elapsed ms: exp(-1/horizon)");
  v("lambda", p.lambda, "TD(lambda) over decisions: 0 = TD(0) between consecutive decisions");
  v("decision_slots", p.decision_slots,
    "decision windows kept per episode for the lambda-advantages (the lambda-return is truncated at this length)");
  v("rate_end_scale", p.rate_end_scale, "learning rates decay geometrically to this fraction by the end");
  v("temperature_start_ms", p.temperature_start_ms,
    "> 0: the spiking policy temperature anneals geometrically from this to snn.policy_temperature_ms");
  v("eval_episodes", p.eval_episodes, "held-out throws of an evaluation");
  v("eval_every", p.eval_every, "evaluate on held-out throws every N batches (0 = only at the end)");
  v("raster_every", p.raster_every, "publish a spike raster every N batches (0 = never)");
  v("validate_every", p.validate_every,
    "> 0: every N batches, greedy success on validation throws (a seed stream of their own, not the evaluation's)");
  v("validation_episodes", p.validation_episodes, "throws of a validation");
  v("keep_best", p.keep_best, "1: the run ends on the weights that validated best (early stopping); 0: the last");
  v("reference_levels", p.reference_levels,
    "1: the oracle's and blind-best's returns on the validation throws give validation_score (measured once)");
  v("curriculum_episodes", p.curriculum_episodes,
    "the first N training throws are drawn from the `curriculum` scenario (validation and evaluation never are)");
  v("imitation_episodes", p.imitation_episodes,
    "the first N training throws imitate the planning oracle (a teacher with the true ball state; DAgger labels)");
  v("imitation_rate", p.imitation_rate, "weight of the actor's cross-entropy step towards the oracle's action");
  v("imitation_temperature_ms", p.imitation_temperature_ms,
    "temperature of the imitation loss's softmax(-t/T) over the actor spike times");
  v("imitation_oracle_start", p.imitation_oracle_start,
    "share of imitation throws flown by the oracle (the others by the agent), at the start of imitation");
  v("imitation_oracle_end", p.imitation_oracle_end, "... at the end of imitation (linear in between)");
  v("imitation_home", p.imitation_home, "1: with snn.n_actions 4 the oracle's fly-back phase is labelled `home`");
  v("imitation_hover_weight", p.imitation_hover_weight,
    "the imitation step of a decision labelled `hover` is scaled by this (most labels are hover)");
  v("imitation_margin_m", p.imitation_margin_m,
    "safety margin of the teacher oracle's plans (wider: it dodges earlier and farther, easier to imitate)");
  v("imitation_teacher", p.imitation_teacher,
    "who labels: oracle (reads the true ball state) or camera (the camera-only policy: the agent's own inputs)");
}
void Validate(const BallTrainingParams& p);

// Everything a ball run is configured by.
struct BallConfig {
  std::string agent = "snn";  // "snn" (spiking) or "ann" (conventional)
  snn::LifParams lif;          // the spiking agent's neuron model
  snn::HiddenActorCriticParams snn;
  MlpParams ann;
  BallInputParams input;       // what both agents perceive
  scenarios::BallAvoidanceParams scenario;
  // The throws of the first training.curriculum_episodes training episodes:
  // the scenario with the "curriculum" section's overrides (same groups).
  scenarios::BallAvoidanceParams curriculum;
  BallTrainingParams training;
  // The camera-only reference policy (`camera` in the baselines) and the
  // imitation teacher with training.imitation_teacher "camera".
  scenarios::BallCameraParams camera_policy;
};
nlohmann::json ToJson(const BallConfig& c);
// The defaults (what README's results use) for an agent kind.
BallConfig BallDefaults(const std::string& agent = "snn");
std::int64_t BallDefaultEpisodes(const std::string& agent = "snn");
// Defaults overridden by {"agent": ..., "lif": {...}, "snn": {...}, "ann": {...},
// "scenario": {"ball": {...}, ...}, "curriculum": {"ball": {...}, ...}, "training": {...}};
// the curriculum starts from the (overridden) scenario. Validated, errors name the field.
BallConfig BallConfigFromJson(const nlohmann::json& overrides);

// What one episode gave.
struct BallEpisodeResult {
  bool success = false;
  bool hit = false;
  bool harmless = false;           // the throw was aimed beside the UAV
  double max_distance_m = 0.0;     // farthest from the start
  double final_distance_m = 0.0;   // from the start when the episode ended
  double stay_radius_m = 0.2;      // the scenario's stay radius (for stay_rate_harmless)
  double frame_to_action_ms_sum = 0.0;  // per decision: newest frame the window saw -> action
  double episode_return = 0.0;
  int decisions = 0;
  double decision_ms_sum = 0.0;   // simulated ms from window opening to action
  double compute_us = 0.0;        // wall time of the agent's decisions (forward only when evaluating)
  int hidden_active_sum = 0;
  double value_sum = 0.0;
  // Critic diagnosis: per decision, the discounted return that followed it
  // (the critic's target, same per-ms discount) and the squared error of V.
  // Only when learning: the spiking window then runs on until the critic
  // fired; a greedy decision stops at the first actor spike.
  int values_measured = 0;
  double return_to_go_sum = 0.0;
  double value_sq_error_sum = 0.0;
  double duration_ms = 0.0;
  std::vector<int> decision_hist;  // decisions per 1 ms bin of decision time
  // With a teacher: decisions labelled and those whose first spike (the
  // greedy action) was the teacher's.
  int labelled = 0;
  int agreed = 0;
  int labelled_move = 0;  // ... of them, labels other than hover
  int agreed_move = 0;
};

// The imitation teacher of an episode (RunBallEpisode): the planning
// oracle (on the true state) or the camera-only policy (on the agent's own
// events and odometry), run beside the agent every millisecond.
struct BallTeacher {
  scenarios::BallPolicy* oracle = nullptr;
  bool flies = false;            // the teacher's actions fly the UAV (else the agent's)
  bool learn = false;            // decisions learn the label (Imitate) instead of the TD actor step
  double weight = 0.0;           // imitation_rate
  double temperature_ms = 1.0;   // imitation_temperature_ms
  int n_actions = 3;             // labels are clipped to the agent's actions
  bool home_label = true;        // with 4 actions: the fly-back phase is `home`
  double hover_weight = 1.0;     // imitation_hover_weight
};

// Aggregate of an evaluation on held-out throws.
struct BallEvaluation {
  int episodes = 0;
  double success_rate = 0.0;
  double mean_return = 0.0;
  double mean_decision_ms = 0.0;     // window opening to the action (simulated)
  double frame_to_action_ms = 0.0;   // capture of the newest frame the deciding window saw -> action
  double hit_rate_threatening = 0.0;
  double stay_rate_harmless = 0.0;
  double decisions_per_episode = 0.0;
  double compute_us_per_decision = 0.0;
  // Diagnosis: the mean return on each kind of throw, where the UAV ended,
  // and the critic against the discounted return that followed each decision.
  double mean_return_threatening = 0.0;
  double mean_return_harmless = 0.0;
  double mean_final_distance_m = 0.0;   // from the start at the episode's end
  double mean_max_distance_m = 0.0;
  bool value_measured = false;          // learning episodes only (else the three below are null in JSON)
  double mean_value = 0.0;              // V(s) over the decisions
  double mean_return_to_go = 0.0;       // the discounted return that followed them
  double value_rmse = 0.0;              // sqrt(mean (V - return_to_go)^2)
  std::vector<int> decision_hist;
  double teacher_agreement = -1.0;      // greedy decisions equal to the oracle's label (-1: no teacher)
  double teacher_agreement_move = -1.0; // ... among the decisions the oracle labels other than hover
  nlohmann::json ToJson() const;
};

// The episode seeds of `episodes` throws of seed stream `stream` (the
// evaluation's, the validation's, ...): the same throws for agents and
// reference policies.
std::vector<std::uint64_t> BallThrowSeeds(std::uint64_t seed, std::uint64_t stream, int episodes);
inline constexpr std::uint64_t kBallEvalStream = 2;
inline constexpr std::uint64_t kBallValidationStream = 3;

// A reference policy's outcome on a set of throws.
struct BallPolicyResult {
  std::string policy;
  std::string plan;  // blind-best: the plan it found
  int episodes = 0;
  double success_rate = 0.0;
  double mean_return = 0.0;
  double hit_rate_threatening = 0.0;  // hits among the throws aimed at the UAV
  double stay_rate_harmless = 0.0;    // harmless throws on which the UAV never left stay_radius_m
  double mean_max_distance_m = 0.0;
  nlohmann::json ToJson() const;
};

// Runs hover, random, left, right, oracle, camera (the camera-only
// heuristic, settings `camera`) or blind-best (the best blind plan in
// hindsight on these throws, then replayed in the world) on the throws of
// `seeds`, with `threads` workers (the result does not depend on it).
BallPolicyResult RunBallPolicy(const std::string& policy, const scenarios::BallAvoidanceParams& p,
                               std::span<const std::uint64_t> seeds, int threads = 1,
                               const scenarios::BallCameraParams& camera = {});

// The two levels of `score` on a set of throws: the oracle's mean return
// (1) and the best blind policy's (0).
struct BallLevels {
  double oracle_return = 0.0;
  double oracle_success_rate = 0.0;
  double blind_best_return = 0.0;
  std::string blind_best_plan;
  // (R - R_blind_best) / (R_oracle - R_blind_best); 0 when the two coincide.
  double Score(double mean_return) const;
  nlohmann::json ToJson() const;
};
BallLevels MeasureBallLevels(const scenarios::BallAvoidanceParams& p, std::span<const std::uint64_t> seeds,
                             int threads = 1);

class BallTrainer final : public Trainer {
 public:
  BallTrainer(std::uint64_t seed, const BallConfig& config, std::int64_t episodes);

  std::string scenario() const override { return "ball"; }
  nlohmann::json config() const override;
  std::int64_t units_done() const override { return episodes_done_; }
  std::int64_t units_total() const override { return episodes_; }
  nlohmann::json Advance(EventSink& sink) override;
  nlohmann::json Summary() const override;
  std::string SaveCheckpoint() const override;
  void LoadCheckpoint(std::string_view bytes) override;
  WeightsExport ExportWeights() const override;
  nlohmann::json Evaluate(std::uint64_t seed) const override;
  // Episodes run on `executor` (one scratch environment and agent worker per
  // slot); nullptr: on the trainer's own pool of training.threads. The pool,
  // the environments, agent workers and gradients are made when first needed
  // (the first batch or evaluation), not here nor in the constructor: making
  // a trainer (what validates a run's config) stays cheap.
  void UseExecutor(Executor* executor) override;

  // Greedy evaluation on `episodes` held-out throws of `seed`.
  BallEvaluation EvaluateAgent(std::uint64_t seed, int episodes) const;
  // The same on `episodes` throws of seed stream `stream`.
  // With `teacher`, the oracle labels every decision (teacher_agreement).
  BallEvaluation EvaluateStream(std::uint64_t seed, std::uint64_t stream, int episodes, bool teacher = false) const;
  void ImportWeights(const WeightsExport& w);
  const BallAgent& agent() const { return *agent_; }
  double wall_s() const { return wall_s_; }
  // The oracle's and blind-best's mean returns on the validation throws
  // (measured once) and on evaluation throws of (seed, episodes) (cached).
  const BallLevels& ValidationLevels() const;
  const BallLevels& EvaluationLevels(std::uint64_t seed, int episodes) const;
  // Replaces the reduce backend (e.g. MPI: every rank of the job runs the
  // same calls; each runs its share of every batch and evaluation).
  void SetReducer(std::unique_ptr<GradientReducer> r) { reducer_ = std::move(r); }
  const GradientReducer& reducer() const { return *reducer_; }

 private:
  // rank_of: the rank of each episode (GradientReducer::AssignByCost, RanksOfShares).
  void GatherResults(std::span<const int> rank_of, std::vector<BallEpisodeResult>& results) const;
  // The executor (the own pool made on first use) with one environment,
  // agent worker and input encoder per slot; the batch's gradients.
  Executor& Slots() const;
  void EnsureGradients();
  // Over ranks that share a counter: this rank's workers draw the batch's
  // n episodes until none is left, running each with run_episode(slot,
  // worker); then every rank learns who ran which (rank_of_) and `parts`
  // gets this rank's gradients in episode order (mine_ sorted).
  void RunDrawn(int n, const std::function<void(int task, int worker)>& run_episode,
                std::vector<const AgentGradient*>& parts);

  // The first checkpoint format (weights as JSON text), still readable.
  void LoadJsonCheckpoint(std::string_view bytes);
  std::uint64_t seed_;
  BallConfig config_;
  std::int64_t episodes_;
  std::int64_t episodes_done_ = 0;
  std::int64_t batches_ = 0;
  double wall_s_ = 0.0;
  std::unique_ptr<BallAgent> agent_;
  mutable std::unique_ptr<ThreadPool> own_pool_;  // training.threads, unless a server's executor is used
  mutable Executor* exec_ = nullptr;              // where episodes run: own_pool_ or the server's (Slots())
  std::unique_ptr<GradientReducer> reducer_;
  // One environment and agent worker per thread; one gradient per batch slot.
  mutable std::vector<std::unique_ptr<scenarios::BallAvoidance>> envs_;
  mutable std::vector<std::unique_ptr<scenarios::BallAvoidance>> curriculum_envs_;  // when curriculum_episodes > 0
  mutable std::vector<std::unique_ptr<BallAgentWorker>> workers_;
  mutable std::vector<std::unique_ptr<BallInputEncoder>> encoders_;
  mutable std::vector<std::unique_ptr<scenarios::BallPolicy>> teachers_;  // one per slot (oracle or camera)
  std::vector<AgentGradient> grads_;
  AgentGradient total_;
  mutable std::vector<BallEpisodeResult> results_;
  std::vector<double> costs_;  // over MPI: the batch's expected episode lengths (AssignByCost)
  std::vector<int> rank_of_, mine_;  // the batch's episodes' ranks, this process's episodes
  std::vector<int> order_;           // over a shared counter: the order the episodes are drawn in
  nlohmann::json last_eval_;
  nlohmann::json Scored(const BallEvaluation& e, std::uint64_t seed) const;
  mutable std::optional<BallLevels> validation_levels_;
  mutable std::map<std::pair<std::uint64_t, int>, std::optional<BallLevels>> eval_levels_;
  // Early stopping: the best validated weights so far.
  std::vector<Tensor> best_;
  double best_score_ = -1e300;
  std::int64_t best_batch_ = 0;
};

// Runs one episode of `env` from `seed` with a worker of `agent`. With `g`
// the episode learns (policy sampled, TD updates added to g); without, the
// greedy action is taken and only the forward pass is timed.
BallEpisodeResult RunBallEpisode(const BallAgent& agent, BallAgentWorker& worker, BallInputEncoder& encoder,
                                 scenarios::BallAvoidance& env, std::uint64_t seed, double discount_horizon_ms,
                                 double lambda, AgentGradient* g, nlohmann::json* raster = nullptr,
                                 const BallTeacher* teacher = nullptr);

// A reference policy on the same held-out throws as
// BallTrainer::EvaluateAgent(seed, episodes), with its score.
nlohmann::json EvaluateBallPolicy(const std::string& policy, const scenarios::BallAvoidanceParams& p,
                                  std::uint64_t seed, int episodes, int threads = 1,
                                  const scenarios::BallCameraParams& camera = {});

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_BALL_TRAINER_H_
