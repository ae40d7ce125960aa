// Training the spiking actor-critic on the gridworld (paper §4.1): the
// synchronous sweep (every non-goal state once, then one update) or
// episodes from random starts with online updates, and the metrics of
// docs/design.md §4: latency, value error, policy, arrows, optimal moves.
#ifndef SPIKEFLY_SERVER_ENGINE_GRIDWORLD_TRAINER_H_
#define SPIKEFLY_SERVER_ENGINE_GRIDWORLD_TRAINER_H_

#include <array>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "scenarios/gridworld.h"
#include "server/engine/gradient_reduce.h"
#include "server/engine/trainer.h"
#include "snn/actor_critic.h"

namespace spikefly::engine {

struct GridworldTrainingParams {
  int sweep = 1;             // 1: synchronous sweeps; 0: episodes from random starts
  bool expected_actor = false;  // sweep mode: actor step over every move's TD error
  bool expected_critic = false;  // sweep mode: critic step on the expected TD error over the policy
  int episodes_per_iteration = 24;  // episodic mode: episodes per iteration
  int raster_every = 10;     // publish the spike raster of the start state every N iterations
  int anneal_iterations = 0;     // schedules run over this many iterations, then stay at their
                                 // end values, whatever the budget (0: stationary)
  double rate_end_scale = 1.0;   // learning rates decay geometrically to this fraction by anneal_iterations
  double temperature_start_ms = 0;  // > 0: policy temperature anneals geometrically from this
                                    // to agent.policy_temperature_ms by anneal_iterations
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, GridworldTrainingParams>
void VisitFields(Params& p, Visitor&& v) {
  v("sweep", p.sweep, "1: synchronous sweeps over every state; 0: episodes from random starts");
  v("expected_actor", p.expected_actor,
    "sweep mode: the actor steps along the expectation over every move's TD error (all-action policy gradient)");
  v("expected_critic", p.expected_critic,
    "sweep mode: the critic steps on the TD error expected over the policy, sum_a pi_a delta_a (expected SARSA), "
    "not the sampled move's");
  v("episodes_per_iteration", p.episodes_per_iteration, "episodic mode: episodes per iteration");
  v("raster_every", p.raster_every, "publish a spike raster every N iterations (0 = never)");
  v("anneal_iterations", p.anneal_iterations,
    "the schedules below run over this many iterations, then hold their end values, whatever the budget "
    "(0 = stationary)");
  v("rate_end_scale", p.rate_end_scale, "learning rates decay geometrically to this fraction by anneal_iterations");
  v("temperature_start_ms", p.temperature_start_ms,
    "> 0: the policy temperature anneals geometrically from this to agent.policy_temperature_ms by anneal_iterations");
}
void Validate(const GridworldTrainingParams& p);

// Everything a gridworld run is configured by.
struct GridworldConfig {
  std::string method = "reference";  // the preset the fields started from
  snn::LifParams lif;
  snn::ActorCriticParams agent;
  scenarios::GridworldParams gridworld;
  GridworldTrainingParams training;
};
nlohmann::json ToJson(const GridworldConfig& c);

// The two presets. "reference": the authors' algorithm (their net3-3-3.py,
// docs/design.md §2-3): Table 1, sampled TD actor-critic, value exp(-t/tau_v),
// policy ~ exp(-t/tau_v), each critic neuron on its own TD error, their
// stand-ins for silent neurons, synchronous sweeps over every non-goal
// state, destination the centre and latency from S = (0, 4).
// "spikefly": what reaches the targets (docs/results.md):
//   value decoded as min(1, exp(-(t - 100 ms)/250 ms)), so 1.0 and the
//     far states' 0.48 (at 284 ms) both fall where t(w) is steep and
//     before the late part of the window where t(w) jumps;
//   policy readout exp(-t/T), T annealed 500 -> 20 ms, so the policy can
//     become near-greedy (its TD fixed point is then gamma^(d-1));
//   sweep mode with the actor along every move's TD error and the critic on
//     the TD error expected over the policy (no sampling noise), plus a
//     pull towards the uniform policy, so equally good moves stay alive;
//   silent neurons pushed up by a constant (recruit), the mean's TD error;
//   schedules defined in sweeps (anneal_iterations = 2000), not by the budget.
GridworldConfig GridworldPreset(const std::string& method);
// Sweeps a preset trains for unless the budget says otherwise.
std::int64_t GridworldDefaultIterations(const std::string& method);
// The largest iteration budget a gridworld (or window) run accepts.
inline constexpr std::int64_t kGridworldMaxIterations = 10'000'000;
// A preset ("method", default "spikefly") overridden by the sections of
// `overrides` ({"method": ..., "lif": {...}, "agent": {...}, ...}); validated.
GridworldConfig GridworldConfigFromJson(const nlohmann::json& overrides);

// The metrics of one evaluation of the current weights on every state.
struct GridworldMetrics {
  std::vector<double> values;                       // (n_states) V(s); 0 at the destination
  std::vector<std::array<double, 4>> policy;        // (n_states) pi(a|s)
  std::vector<std::array<double, 2>> arrows;        // (n_states) sum_a pi(a|s) e_a (x right, y up)
  double sigma_v = 0;        // vs the TD fixed point gamma^(d-1)
  double sigma_v_paper = 0;  // vs gamma^d, the authors' scale
  double sigma_v_pi = 0;     // vs V^pi of the current policy: how well the critic tracks it
  int latency = 0;           // greedy moves from the start minus d(S, D)
  int optimal_states = 0;    // states whose most probable move is optimal
  double optimal_mass = 0;   // mean probability on optimal moves
  int tie_states = 0;        // states with two optimal moves
  int abandoned_ties = 0;    // ... of which one has probability < 0.1
  double mean_decision_ms = 0;  // mean time to the first actor spike

  nlohmann::json ToJson(const scenarios::Gridworld& env) const;
};

// Evaluates an agent on every state of env (no learning).
GridworldMetrics EvaluateGridworld(const snn::ActorCritic& agent, const scenarios::Gridworld& env);

// The authors' latency check: moves from the start to the destination
// sampling the policy of `m`, minus d(S, D) ("moves - 4" from (0, 4) to the
// centre); a walk that has not arrived after 4 * n_states moves counts as
// that many.
int SampledLatency(const GridworldMetrics& m, const scenarios::Gridworld& env, std::mt19937_64& rng);

class GridworldTrainer final : public Trainer {
 public:
  GridworldTrainer(std::uint64_t seed, const GridworldConfig& config, std::int64_t iterations);

  std::string scenario() const override { return "gridworld"; }
  nlohmann::json config() const override;
  std::int64_t units_done() const override { return iteration_; }
  std::int64_t units_total() const override { return iterations_; }
  nlohmann::json Advance(EventSink& sink) override;
  nlohmann::json Summary() const override;
  std::string SaveCheckpoint() const override;
  void LoadCheckpoint(std::string_view bytes) override;
  WeightsExport ExportWeights() const override;
  nlohmann::json Evaluate(std::uint64_t seed) const override;

  // One iteration of training (a sweep or a batch of episodes) without the
  // metrics: what Advance does before it evaluates. Allocates nothing.
  void TrainIteration();

  const snn::ActorCritic& agent() const { return agent_; }
  const scenarios::Gridworld& env() const { return env_; }
  // Loads weights exported by ExportWeights (shape and semantics checked).
  void ImportWeights(const WeightsExport& w);
  // Replaces the reduce backend: over MPI (sweep mode) every rank learns its
  // share of the states of each sweep; episodic mode stays on every rank whole.
  void SetReducer(std::unique_ptr<GradientReducer> r) { reducer_ = std::move(r); }

 private:
  void Sweep(std::mt19937_64& rng);
  void Episodes(std::mt19937_64& rng);
  // One TD(0) transition from `state` (decision already in st_); online
  // updates go into update_ and are applied by the caller.
  struct Transition {
    int next = 0;
    double reward = 0;
    bool terminal = false;
  };
  Transition Learn(int state, std::mt19937_64& rng);
  std::vector<double> sweep_values_;  // V(s) of every state at the start of a sweep

  std::uint64_t seed_;
  GridworldConfig config_;
  std::int64_t iterations_;
  std::int64_t iteration_ = 0;
  double wall_s_ = 0;
  snn::ActorCritic agent_;
  scenarios::Gridworld env_;
  int latency_sampled_ = 0;  // the last iteration's sampled latency
  snn::NetworkState st_, st_next_;
  snn::Decision d_, d_next_;
  std::vector<double> critic_deltas_;  // (n_critic) TD errors of the transition being learnt
  std::vector<snn::Weights> update_;
  std::unique_ptr<GradientReducer> reducer_ = std::make_unique<LocalReducer>();
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_GRIDWORLD_TRAINER_H_
