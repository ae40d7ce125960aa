#include "server/engine/gridworld_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "server/engine/config_json.h"
#include "server/engine/schedule.h"
#include "server/engine/seeding.h"
#include "server/engine/weights_json.h"
#include "snn/gradients.h"
#include "snn/param_checks.h"

namespace spikefly::engine {
namespace {

constexpr std::uint64_t kTrainStream = 1;
constexpr std::uint64_t kLatencyStream = 2;
constexpr const char* kWeightsName = "output.weight";

int SampleAction(const std::vector<double>& policy, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double x = u(rng), acc = 0.0;
  int last = -1;
  for (std::size_t a = 0; a < policy.size(); ++a) {
    if (policy[a] <= 0.0) continue;
    last = static_cast<int>(a);
    acc += policy[a];
    if (x < acc) return last;
  }
  return last;
}

int Argmax(const std::array<double, 4>& p) {
  return static_cast<int>(std::max_element(p.begin(), p.end()) - p.begin());
}

}  // namespace

void Validate(const GridworldTrainingParams& p) {
  using snn::check::Reject;
  if (p.sweep != 0 && p.sweep != 1) Reject("sweep", p.sweep, "must be 0 or 1");
  if (p.episodes_per_iteration < 1 || p.episodes_per_iteration > 100000)
    Reject("episodes_per_iteration", p.episodes_per_iteration, "must be in [1, 100000]");
  if (p.anneal_iterations < 0) Reject("anneal_iterations", p.anneal_iterations, "must be >= 0 (0 = stationary)");
  if (!(p.rate_end_scale > 0.0 && p.rate_end_scale <= 1.0)) Reject("rate_end_scale", p.rate_end_scale, "must be in (0, 1]");
  snn::check::NonNegative("temperature_start_ms", p.temperature_start_ms);
  if (p.raster_every < 0) Reject("raster_every", p.raster_every, "must be >= 0");
}

GridworldConfig GridworldPreset(const std::string& method) {
  GridworldConfig c;
  c.method = method;
  if (method == "reference") {
    // The authors' map: destination the centre, latency checked from (0, 4).
    c.gridworld.dest_row = 2;
    c.gridworld.dest_col = 2;
    c.gridworld.start_row = 0;
    c.gridworld.start_col = 4;
    return c;
  }
  if (method != "spikefly")
    throw ConfigError("method", "unknown method \"" + method + "\" (known: spikefly, reference)");
  c.lif.tau_v_ms = 250;
  c.agent.value_one_ms = 100;
  c.agent.alpha = 0.05;
  c.agent.beta = 0.3;
  c.agent.policy_temperature_ms = 20;
  c.agent.uniform_prior = 0.002;
  // Silent neurons: a constant push up instead of the authors' stand-ins,
  // and the critic neurons on their mean's TD error.
  c.agent.recruit = 0.01;
  c.agent.silent_critic_slope = 0;
  c.agent.silent_actor_slope = 0;
  c.agent.per_neuron_td = false;
  c.training.expected_actor = true;
  c.training.expected_critic = true;
  c.training.temperature_start_ms = 500;
  c.training.rate_end_scale = 0.1;
  c.training.anneal_iterations = 2000;
  return c;
}

std::int64_t GridworldDefaultIterations(const std::string& method) { return method == "reference" ? 200 : 2000; }

nlohmann::json ToJson(const GridworldConfig& c) {
  return {{"method", c.method}, {"lif", ToJson(c.lif)}, {"agent", ToJson(c.agent)}, {"gridworld", ToJson(c.gridworld)},
          {"training", ToJson(c.training)}};
}

GridworldConfig GridworldConfigFromJson(const nlohmann::json& overrides) {
  if (!overrides.is_null() && !overrides.is_object()) throw ConfigError("", "must be a JSON object");
  std::string method = "spikefly";
  if (overrides.contains("method")) {
    if (!overrides["method"].is_string()) throw ConfigError("method", "must be a string (spikefly, reference)");
    method = overrides["method"].get<std::string>();
  }
  GridworldConfig c = GridworldPreset(method);
  for (const auto& [key, value] : overrides.items()) {
    if (key == "method") continue;
    if (key == "lif") UpdateFromJson(value, c.lif, "lif");
    else if (key == "agent") UpdateFromJson(value, c.agent, "agent");
    else if (key == "gridworld") UpdateFromJson(value, c.gridworld, "gridworld");
    else if (key == "training") UpdateFromJson(value, c.training, "training");
    else throw ConfigError(key, "unknown section (known: method, lif, agent, gridworld, training)");
  }
  ValidateAs(c.lif, "lif");
  ValidateAs(c.agent, "agent");
  ValidateAs(c.gridworld, "gridworld");
  ValidateAs(c.training, "training");
  return c;
}

nlohmann::json GridworldMetrics::ToJson(const scenarios::Gridworld& env) const {
  const int rows = env.params().rows, cols = env.params().cols;
  nlohmann::json v = nlohmann::json::array(), pol = nlohmann::json::array(), arr = nlohmann::json::array();
  for (int r = 0; r < rows; ++r) {
    nlohmann::json vr = nlohmann::json::array(), pr = nlohmann::json::array(), ar = nlohmann::json::array();
    for (int c = 0; c < cols; ++c) {
      const auto s = static_cast<std::size_t>(env.State(r, c));
      vr.push_back(values[s]);
      pr.push_back(policy[s]);
      ar.push_back(arrows[s]);
    }
    v.push_back(vr);
    pol.push_back(pr);
    arr.push_back(ar);
  }
  return {{"rows", rows}, {"cols", cols}, {"destination", {env.params().dest_row, env.params().dest_col}},
          {"values", v}, {"policy", pol}, {"arrows", arr}, {"actions", {"up", "down", "left", "right"}}};
}

GridworldMetrics EvaluateGridworld(const snn::ActorCritic& agent, const scenarios::Gridworld& env) {
  GridworldMetrics m;
  const int n = env.n_states();
  const double gamma = agent.params().gamma;
  m.values.assign(static_cast<std::size_t>(n), 0.0);
  m.policy.assign(static_cast<std::size_t>(n), {0, 0, 0, 0});
  m.arrows.assign(static_cast<std::size_t>(n), {0, 0});
  snn::NetworkState st = agent.MakeState();
  snn::Decision d = agent.MakeDecision();
  double se = 0, se_paper = 0, mass = 0, decision_ms = 0;
  int decisions = 0;
  for (int s = 0; s < n; ++s) {
    if (s == env.destination()) continue;
    const auto allowed = env.Allowed(s);
    const int input[1] = {s};
    agent.Decide(st, input, allowed, d);
    const auto u = static_cast<std::size_t>(s);
    m.values[u] = d.value;
    for (int a = 0; a < 4; ++a) {
      m.policy[u][static_cast<std::size_t>(a)] = d.policy[static_cast<std::size_t>(a)];
      m.arrows[u][0] += d.policy[static_cast<std::size_t>(a)] * scenarios::kMoveDirection[static_cast<std::size_t>(a)][0];
      m.arrows[u][1] += d.policy[static_cast<std::size_t>(a)] * scenarios::kMoveDirection[static_cast<std::size_t>(a)][1];
    }
    if (d.decision_step >= 0) {
      decision_ms += d.decision_step * agent.model().params().dt_ms;
      ++decisions;
    }
    const int dist = env.Distance(s);
    se += std::pow(d.value - std::pow(gamma, dist - 1), 2);
    se_paper += std::pow(d.value - std::pow(gamma, dist), 2);
    // Optimal moves reduce the distance to the destination.
    int n_opt = 0;
    bool abandoned = false;
    double p_opt = 0;
    for (int a = 0; a < 4; ++a) {
      if (!allowed[static_cast<std::size_t>(a)] || env.Distance(env.Next(s, a)) >= dist) continue;
      ++n_opt;
      p_opt += m.policy[u][static_cast<std::size_t>(a)];
      abandoned = abandoned || m.policy[u][static_cast<std::size_t>(a)] < 0.1;
    }
    mass += p_opt;
    const int best = Argmax(m.policy[u]);
    if (allowed[static_cast<std::size_t>(best)] && env.Distance(env.Next(s, best)) < dist) ++m.optimal_states;
    if (n_opt >= 2) {
      ++m.tie_states;
      if (abandoned) ++m.abandoned_ties;
    }
  }
  const int non_goal = n - 1;
  m.sigma_v = std::sqrt(se / non_goal);
  m.sigma_v_paper = std::sqrt(se_paper / non_goal);
  // V^pi of the current policy, by iterating its Bellman equation.
  std::vector<double> v_pi(static_cast<std::size_t>(n), 0.0), next(v_pi.size(), 0.0);
  for (int it = 0; it < 2000; ++it) {
    double change = 0.0;
    for (int s = 0; s < n; ++s) {
      if (s == env.destination()) continue;
      double acc = 0.0;
      for (int a = 0; a < 4; ++a) {
        const double pa = m.policy[static_cast<std::size_t>(s)][static_cast<std::size_t>(a)];
        if (pa <= 0.0) continue;
        const int s2 = env.Next(s, a);
        acc += pa * (s2 == env.destination() ? env.params().goal_reward : gamma * v_pi[static_cast<std::size_t>(s2)]);
      }
      next[static_cast<std::size_t>(s)] = acc;
      change = std::max(change, std::abs(acc - v_pi[static_cast<std::size_t>(s)]));
    }
    v_pi.swap(next);
    if (change < 1e-9) break;
  }
  double se_pi = 0.0;
  for (int s = 0; s < n; ++s) se_pi += std::pow(m.values[static_cast<std::size_t>(s)] - v_pi[static_cast<std::size_t>(s)], 2);
  m.sigma_v_pi = std::sqrt(se_pi / non_goal);
  m.optimal_mass = mass / non_goal;
  m.mean_decision_ms = decisions ? decision_ms / decisions : 0.0;
  // Latency: greedy moves from the start until the destination (capped).
  const int start = env.State(env.params().start_row, env.params().start_col);
  int s = start, moves = 0;
  const int cap = 4 * n;
  while (s != env.destination() && moves < cap) {
    const int a = Argmax(m.policy[static_cast<std::size_t>(s)]);
    if (!env.Allowed(s)[static_cast<std::size_t>(a)]) break;
    s = env.Next(s, a);
    ++moves;
  }
  if (s != env.destination()) moves = cap;
  m.latency = moves - env.Distance(start);
  return m;
}

int SampledLatency(const GridworldMetrics& m, const scenarios::Gridworld& env, std::mt19937_64& rng) {
  const int start = env.State(env.params().start_row, env.params().start_col);
  const int cap = 4 * env.n_states();
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int s = start, moves = 0;
  while (s != env.destination() && moves < cap) {
    const auto& p = m.policy[static_cast<std::size_t>(s)];
    double x = u(rng);
    int a = -1;
    for (int b = 0; b < scenarios::kNumMoves && x >= 0.0; ++b) {
      if (p[static_cast<std::size_t>(b)] <= 0.0) continue;
      a = b;
      x -= p[static_cast<std::size_t>(b)];
    }
    if (a < 0) break;
    s = env.Next(s, a);
    ++moves;
  }
  if (s != env.destination()) moves = cap;
  return moves - env.Distance(start);
}

GridworldTrainer::GridworldTrainer(std::uint64_t seed, const GridworldConfig& config, std::int64_t iterations)
    : seed_(seed),
      config_(config),
      iterations_(iterations),
      agent_(config.lif, config.agent, config.gridworld.rows * config.gridworld.cols, scenarios::kNumMoves),
      env_(scenarios::ResolveDestination(config.gridworld, seed)) {
  if (iterations < 0 || iterations > kGridworldMaxIterations)
    throw ConfigError("iterations", "must be in [0, " + std::to_string(kGridworldMaxIterations) + "] (got " +
                                        std::to_string(iterations) + ")");
  config_.gridworld = env_.params();
  std::mt19937_64 rng(SeedFor(seed, 0, 0));
  agent_.InitWeights(rng);
  st_ = agent_.MakeState();
  st_next_ = agent_.MakeState();
  d_ = agent_.MakeDecision();
  d_next_ = agent_.MakeDecision();
  critic_deltas_.assign(static_cast<std::size_t>(config_.agent.n_critic), 0.0);
  update_ = snn::ZeroGradients(agent_.network());
}

nlohmann::json GridworldTrainer::config() const {
  nlohmann::json c = ToJson(config_);
  c["seed"] = seed_;
  c["iterations"] = iterations_;
  return c;
}

GridworldTrainer::Transition GridworldTrainer::Learn(int state, std::mt19937_64& rng) {
  const auto allowed = env_.Allowed(state);
  const int input[1] = {state};
  snn::Decision& d = d_;
  agent_.Decide(st_, input, allowed, d);
  const int action = SampleAction(d.policy, rng);
  env_.Reset(state);
  const scenarios::GridStep step = env_.Step(action);
  if (!step.terminated) {
    const int next_input[1] = {step.observation.state};
    agent_.Decide(st_next_, next_input, step.observation.allowed, d_next_);
  }
  agent_.TdErrors(d, step.reward, step.terminated ? nullptr : &d_next_, critic_deltas_);
  const double gamma = agent_.params().gamma;
  if (config_.training.sweep && (config_.training.expected_actor || config_.training.expected_critic)) {
    // Every move's TD error, from this sweep's snapshot of the values.
    std::array<double, scenarios::kNumMoves> deltas{};
    for (int b = 0; b < scenarios::kNumMoves; ++b) {
      if (!allowed[static_cast<std::size_t>(b)]) continue;
      const int s2 = env_.Next(state, b);
      deltas[static_cast<std::size_t>(b)] = s2 == env_.destination()
                                                ? env_.params().goal_reward - d.value
                                                : gamma * sweep_values_[static_cast<std::size_t>(s2)] - d.value;
    }
    if (config_.training.expected_critic) {
      double expected = 0.0;
      for (int b = 0; b < scenarios::kNumMoves; ++b)
        expected += d.policy[static_cast<std::size_t>(b)] * deltas[static_cast<std::size_t>(b)];
      std::fill(critic_deltas_.begin(), critic_deltas_.end(), expected);
    }
    if (config_.training.expected_actor) agent_.AccumulateUpdate(st_, d, allowed, action, critic_deltas_, update_, deltas);
    else agent_.AccumulateUpdate(st_, d, allowed, action, critic_deltas_, update_);
  } else {
    agent_.AccumulateUpdate(st_, d, allowed, action, critic_deltas_, update_);
  }
  return {step.observation.state, step.reward, step.terminated};
}

void GridworldTrainer::Sweep(std::mt19937_64& rng) {
  for (snn::Weights& u : update_) u.setZero();
  if (config_.training.expected_actor || config_.training.expected_critic) {
    sweep_values_.resize(static_cast<std::size_t>(env_.n_states()));
    std::fill(sweep_values_.begin(), sweep_values_.end(), 0.0);
    for (int s = 0; s < env_.n_states(); ++s) {
      if (s == env_.destination()) continue;
      const int input[1] = {s};
      agent_.Decide(st_next_, input, env_.Allowed(s), d_next_);
      sweep_values_[static_cast<std::size_t>(s)] = d_next_.value;
    }
  }
  if (reducer_->size() == 1) {
    for (int s = 0; s < env_.n_states(); ++s)
      if (s != env_.destination()) Learn(s, rng);
    agent_.ApplyUpdate(update_);
    return;
  }
  // Over MPI the non-destination states are split across ranks. Each state
  // draws exactly one number from the sweep's generator (its action), so a
  // rank skips the draws of the states before its share. Each state has its
  // own input neuron and writes only its own column of the update, so the
  // ranks' partial updates have disjoint supports and their sum (in rank
  // order) is bit for bit the one-process sequential sum.
  std::vector<int> states;
  for (int s = 0; s < env_.n_states(); ++s)
    if (s != env_.destination()) states.push_back(s);
  const Share share = reducer_->ShareOf(static_cast<int>(states.size()));
  rng.discard(static_cast<unsigned long long>(share.begin));
  for (int i = share.begin; i < share.end; ++i) Learn(states[static_cast<std::size_t>(i)], rng);
  const std::vector<std::string> parts = reducer_->AllGather({EncodeBlocks(update_)});
  std::vector<snn::Weights> part = update_;
  for (snn::Weights& u : update_) u.setZero();
  for (const std::string& bytes : parts) {
    DecodeBlocks(bytes, part);
    for (std::size_t b = 0; b < update_.size(); ++b) update_[b] += part[b];
  }
  agent_.ApplyUpdate(update_);
}

void GridworldTrainer::Episodes(std::mt19937_64& rng) {
  std::uniform_int_distribution<int> cell(0, env_.n_states() - 2);
  for (int e = 0; e < config_.training.episodes_per_iteration; ++e) {
    int s = cell(rng);
    if (s >= env_.destination()) ++s;  // any state but the destination
    for (int t = 0; t < env_.params().max_steps; ++t) {
      for (snn::Weights& u : update_) u.setZero();
      const Transition tr = Learn(s, rng);
      agent_.ApplyUpdate(update_);
      if (tr.terminal) break;
      s = tr.next;
    }
  }
}

void GridworldTrainer::TrainIteration() {
  std::mt19937_64 rng(SeedFor(seed_, kTrainStream, static_cast<std::uint64_t>(iteration_)));
  // Schedules in iterations, whatever the budget: a longer run does the
  // same first anneal_iterations, then holds the end values.
  const GridworldTrainingParams& tp = config_.training;
  const auto done = static_cast<double>(iteration_);
  const double span = tp.anneal_iterations;
  const double temperature =
      tp.temperature_start_ms > 0 ? GeometricAnneal(tp.temperature_start_ms, agent_.params().policy_temperature_ms > 0
                                                                                 ? agent_.params().policy_temperature_ms
                                                                                 : config_.lif.tau_v_ms,
                                                    done, span)
                                  : 0.0;
  agent_.SetSchedule(GeometricAnneal(1.0, tp.rate_end_scale, done, span), temperature);
  if (config_.training.sweep) Sweep(rng);
  else Episodes(rng);
  ++iteration_;
}

nlohmann::json GridworldTrainer::Advance(EventSink& sink) {
  const auto t0 = std::chrono::steady_clock::now();
  TrainIteration();
  const GridworldMetrics m = EvaluateGridworld(agent_, env_);
  std::mt19937_64 latency_rng(SeedFor(seed_, kLatencyStream, static_cast<std::uint64_t>(iteration_)));
  latency_sampled_ = SampledLatency(m, env_, latency_rng);
  nlohmann::json row = {{"iteration", iteration_},
                        {"sigma_v", m.sigma_v},
                        {"sigma_v_paper", m.sigma_v_paper},
                        {"sigma_v_pi", m.sigma_v_pi},
                        {"latency", m.latency},
                        {"latency_sampled", latency_sampled_},
                        {"optimal_states", m.optimal_states},
                        {"optimal_mass", m.optimal_mass},
                        {"abandoned_ties", m.abandoned_ties},
                        {"mean_decision_ms", m.mean_decision_ms}};
  sink.Publish({"iteration", row});
  sink.Publish({"value_map", m.ToJson(env_)});
  const int every = config_.training.raster_every;
  if (every > 0 && (iteration_ % every == 0 || iteration_ == 1)) {
    // The start state's decision: input and output spikes, time on x.
    const int start = env_.State(env_.params().start_row, env_.params().start_col);
    const int input[1] = {start};
    agent_.Decide(st_, input, env_.Allowed(start), d_);
    nlohmann::json spikes = nlohmann::json::array();
    for (const snn::Spike& sp : st_.input.spikes) spikes.push_back({0, sp.neuron, sp.time_ms});
    for (const snn::Spike& sp : st_.layers[0].spikes) spikes.push_back({1, sp.neuron, sp.time_ms});
    sink.Publish({"raster",
                  {{"iteration", iteration_}, {"state", start}, {"layers", {"input", "output"}},
                   {"layer_sizes", {agent_.n_inputs(), agent_.params().n_critic + agent_.n_actions()}},
                   {"critic_neurons", agent_.params().n_critic}, {"window_ms", agent_.model().params().window_ms},
                   {"spikes", spikes}}});
  }
  // Training and its per-iteration metrics: what one training costs.
  wall_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return row;
}

nlohmann::json GridworldTrainer::Summary() const {
  const GridworldMetrics m = EvaluateGridworld(agent_, env_);
  return {{"scenario", "gridworld"},
          {"method", config_.method},
          {"seed", seed_},
          {"destination", {env_.params().dest_row, env_.params().dest_col}},
          {"start", {env_.params().start_row, env_.params().start_col}},
          {"iterations", iteration_},
          {"sigma_v", m.sigma_v},
          {"sigma_v_paper", m.sigma_v_paper},
          {"sigma_v_pi", m.sigma_v_pi},
          {"latency_final", m.latency},
          {"latency_sampled", latency_sampled_},
          {"optimal_states", m.optimal_states},
          {"optimal_mass", m.optimal_mass},
          {"tie_states", m.tie_states},
          {"abandoned_ties", m.abandoned_ties},
          {"mean_decision_ms", m.mean_decision_ms},
          {"wall_s", wall_s_}};
}

WeightsExport GridworldTrainer::ExportWeights() const {
  WeightsExport w;
  const snn::Weights& m = agent_.weights();
  Tensor t{kWeightsName, {m.rows(), m.cols()}, {}};
  t.data.reserve(static_cast<std::size_t>(m.size()));
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) t.data.push_back(m(r, c));
  w.tensors.push_back(std::move(t));
  w.metadata = {{"format", "spikefly.weights.v1"},
                {"scenario", "gridworld"},
                {"method", config_.method},
                {"lif", ToJson(config_.lif)},
                {"agent", ToJson(config_.agent)},
                {"gridworld", ToJson(config_.gridworld)},
                {"training", ToJson(config_.training)},
                {"layers", {{{"name", kWeightsName}, {"shape", {m.rows(), m.cols()}},
                             {"inputs", "one DC-driven neuron per state (row * cols + col)"},
                             {"outputs", "rows [0, n_critic): critic; then actions up, down, left, right"}}}},
                {"decoding", {{"value", "min(1, exp(-(t - value_one_ms)/tau_v_ms)), mean over the critic rows"},
                              {"value_one_ms", agent_.params().value_one_ms},
                              {"policy_temperature_ms", agent_.temperature_ms()},
                              {"policy", "softmax of -t_a/T over allowed actions that fired"}}},
                {"iterations", iteration_},
                {"seed", seed_}};
  return w;
}

void GridworldTrainer::ImportWeights(const WeightsExport& w) {
  const Tensor& t = FindTensor(w, kWeightsName);
  const snn::Weights& cur = agent_.weights();
  if (t.shape.size() != 2 || t.shape[0] != cur.rows() || t.shape[1] != cur.cols()) {
    std::ostringstream msg;
    msg << "tensors." << kWeightsName << ".shape: expected [" << cur.rows() << ", " << cur.cols() << "]";
    throw std::invalid_argument(msg.str());
  }
  snn::Weights m(cur.rows(), cur.cols());
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) m(r, c) = t.data[static_cast<std::size_t>(r * m.cols() + c)];
  agent_.SetWeights(m);
}

std::string GridworldTrainer::SaveCheckpoint() const {
  nlohmann::json j = {{"iteration", iteration_}, {"wall_s", wall_s_}, {"weights", WeightsToJson(ExportWeights())}};
  return j.dump();
}

void GridworldTrainer::LoadCheckpoint(std::string_view bytes) {
  const nlohmann::json j = nlohmann::json::parse(bytes, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.contains("iteration") || !j.contains("weights"))
    throw std::invalid_argument("checkpoint: not a gridworld checkpoint");
  ImportWeights(WeightsFromJson(j["weights"]));
  iteration_ = j["iteration"].get<std::int64_t>();
  wall_s_ = j.value("wall_s", 0.0);
}

nlohmann::json GridworldTrainer::Evaluate(std::uint64_t) const {
  // The gridworld is deterministic: evaluation visits every state once.
  nlohmann::json s = Summary();
  s["value_map"] = EvaluateGridworld(agent_, env_).ToJson(env_);
  return s;
}

}  // namespace spikefly::engine
