#include "server/engine/ball_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <stdexcept>

#include "scenarios/ball_policies.h"
#include "server/engine/config_json.h"
#include "server/engine/episode_record.h"
#include "server/engine/schedule.h"
#include "server/engine/seeding.h"
#include "server/engine/weights_json.h"

namespace spikefly::engine {
namespace {

constexpr std::uint64_t kInitStream = 0;
constexpr std::uint64_t kTrainStream = 1;
constexpr std::uint64_t kEvalStream = 2;
constexpr std::uint64_t kValidationStream = 3;
constexpr std::uint64_t kPolicySalt = 0x5bd1e995ull;
constexpr int kHistBins = 128;  // decision-time histogram: 1 ms bins, the last one open

void Require(bool ok, const std::string& field, const std::string& why) {
  if (!ok) throw ConfigError(field, why);
}

int Sample(const std::vector<double>& p, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double x = u(rng);
  double acc = 0.0;
  for (std::size_t a = 0; a < p.size(); ++a) {
    acc += p[a];
    if (x < acc) return static_cast<int>(a);
  }
  return static_cast<int>(p.size()) - 1;
}

std::unique_ptr<BallAgent> MakeAgent(const BallConfig& c) {
  const int n_pixels = c.scenario.camera.width_px * c.scenario.camera.height_px;
  if (c.agent == "snn") return MakeSpikingBallAgent(c.lif, c.snn, n_pixels);
  return MakeMlpBallAgent(c.ann, n_pixels);
}

BallEvaluation Aggregate(const std::vector<BallEpisodeResult>& results, std::size_t n) {
  BallEvaluation e;
  e.episodes = static_cast<int>(n);
  e.decision_hist.assign(kHistBins, 0);
  double decisions = 0, ms = 0, us = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const BallEpisodeResult& r = results[i];
    e.success_rate += r.success ? 1.0 : 0.0;
    e.mean_return += r.episode_return;
    decisions += r.decisions;
    ms += r.decision_ms_sum;
    us += r.compute_us;
    for (int b = 0; b < kHistBins; ++b) e.decision_hist[static_cast<std::size_t>(b)] += r.decision_hist[static_cast<std::size_t>(b)];
  }
  if (n > 0) {
    e.success_rate /= static_cast<double>(n);
    e.mean_return /= static_cast<double>(n);
    e.decisions_per_episode = decisions / static_cast<double>(n);
  }
  if (decisions > 0) {
    e.mean_decision_ms = ms / decisions;
    e.compute_us_per_decision = us / decisions;
  }
  return e;
}

// One episode's result as bytes for the ranks' gather (fixed fields, then the histogram).
std::string EncodeResult(const BallEpisodeResult& r) {
  nlohmann::json j = {r.success, r.hit, r.episode_return, r.decisions, r.decision_ms_sum, r.compute_us,
                      r.hidden_active_sum, r.value_sum, r.duration_ms, r.decision_hist};
  const std::vector<std::uint8_t> cbor = nlohmann::json::to_cbor(j);  // doubles stay exact
  return std::string(cbor.begin(), cbor.end());
}

BallEpisodeResult DecodeResult(const std::string& bytes) {
  const nlohmann::json j = nlohmann::json::from_cbor(bytes);
  BallEpisodeResult r;
  r.success = j[0].get<bool>();
  r.hit = j[1].get<bool>();
  r.episode_return = j[2].get<double>();
  r.decisions = j[3].get<int>();
  r.decision_ms_sum = j[4].get<double>();
  r.compute_us = j[5].get<double>();
  r.hidden_active_sum = j[6].get<int>();
  r.value_sum = j[7].get<double>();
  r.duration_ms = j[8].get<double>();
  r.decision_hist = j[9].get<std::vector<int>>();
  return r;
}

}  // namespace

void Validate(const BallTrainingParams& p) {
  Require(p.episodes_per_batch >= 1 && p.episodes_per_batch <= 4096, "episodes_per_batch",
          "must be in [1, 4096] (got " + std::to_string(p.episodes_per_batch) + ")");
  Require(p.threads >= 1 && p.threads <= 256, "threads", "must be in [1, 256] (got " + std::to_string(p.threads) + ")");
  Require(p.discount_horizon_ms > 0 && std::isfinite(p.discount_horizon_ms), "discount_horizon_ms",
          "must be > 0 (got " + std::to_string(p.discount_horizon_ms) + ")");
  Require(p.rate_end_scale > 0 && p.rate_end_scale <= 1, "rate_end_scale",
          "must be in (0, 1] (got " + std::to_string(p.rate_end_scale) + ")");
  Require(p.temperature_start_ms >= 0 && std::isfinite(p.temperature_start_ms), "temperature_start_ms",
          "must be >= 0 (got " + std::to_string(p.temperature_start_ms) + ")");
  Require(p.lambda >= 0 && p.lambda <= 1, "lambda", "must be in [0, 1] (got " + std::to_string(p.lambda) + ")");
  Require(p.decision_slots >= 2 && p.decision_slots <= 4096, "decision_slots",
          "must be in [2, 4096] (got " + std::to_string(p.decision_slots) + ")");
  Require(p.eval_episodes >= 1 && p.eval_episodes <= 1000000, "eval_episodes",
          "must be in [1, 1000000] (got " + std::to_string(p.eval_episodes) + ")");
  Require(p.eval_every >= 0, "eval_every", "must be >= 0 (got " + std::to_string(p.eval_every) + ")");
  Require(p.raster_every >= 0, "raster_every", "must be >= 0 (got " + std::to_string(p.raster_every) + ")");
  Require(p.validate_every >= 0, "validate_every", "must be >= 0 (got " + std::to_string(p.validate_every) + ")");
  Require(p.validation_episodes >= 1 && p.validation_episodes <= 1000000, "validation_episodes",
          "must be in [1, 1000000] (got " + std::to_string(p.validation_episodes) + ")");
  Require(p.keep_best == 0 || p.keep_best == 1, "keep_best", "must be 0 or 1 (got " + std::to_string(p.keep_best) + ")");
}

BallConfig BallDefaults(const std::string& agent) {
  Require(agent == "snn" || agent == "ann", "agent", "must be \"snn\" or \"ann\" (got \"" + agent + "\")");
  BallConfig c;
  c.agent = agent;
  // Ball windows are short: decisions in tens of ms, values decoded over them.
  c.lif.window_ms = 60.0;
  c.lif.tau_v_ms = 20.0;
  return c;
}

std::int64_t BallDefaultEpisodes(const std::string& agent) { return agent == "ann" ? 4000 : 4000; }

nlohmann::json ToJson(const BallConfig& c) {
  nlohmann::json scenario = nlohmann::json::object();
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { scenario[name] = ToJson(group); });
  return {{"agent", c.agent},        {"lif", ToJson(c.lif)},      {"snn", ToJson(c.snn)},
          {"ann", ToJson(c.ann)},    {"scenario", scenario},      {"training", ToJson(c.training)}};
}

BallConfig BallConfigFromJson(const nlohmann::json& overrides) {
  if (!overrides.is_null() && !overrides.is_object()) throw ConfigError("", "must be a JSON object");
  std::string agent = "snn";
  if (overrides.contains("agent")) {
    Require(overrides["agent"].is_string(), "agent", "must be a string (snn, ann)");
    agent = overrides["agent"].get<std::string>();
  }
  BallConfig c = BallDefaults(agent);
  for (const auto& [key, value] : overrides.items()) {
    if (key == "agent") continue;
    if (key == "lif") UpdateFromJson(value, c.lif, "lif");
    else if (key == "snn") UpdateFromJson(value, c.snn, "snn");
    else if (key == "ann") UpdateFromJson(value, c.ann, "ann");
    else if (key == "training") UpdateFromJson(value, c.training, "training");
    else if (key == "scenario") {
      Require(value.is_object(), "scenario", "must be a JSON object of groups");
      for (const auto& [group, fields] : value.items()) {
        bool found = false;
        VisitGroups(c.scenario, [&](const char* name, auto& sub) {
          if (group != name) return;
          found = true;
          UpdateFromJson(fields, sub, std::string("scenario.") + name);
        });
        Require(found, "scenario." + group, "unknown group (known: world, uav, ball, camera, events, episode, reward)");
      }
    } else {
      throw ConfigError(key, "unknown section (known: agent, lif, snn, ann, scenario, training)");
    }
  }
  ValidateAs(c.lif, "lif");
  ValidateAs(c.snn, "snn");
  ValidateAs(c.ann, "ann");
  ValidateAs(c.training, "training");
  WithinField("scenario", [&] { scenarios::Validate(c.scenario); });
  return c;
}

nlohmann::json BallEvaluation::ToJson() const {
  return {{"episodes", episodes},
          {"success_rate", success_rate},
          {"mean_return", mean_return},
          {"mean_decision_ms", mean_decision_ms},
          {"decisions_per_episode", decisions_per_episode},
          {"compute_us_per_decision", compute_us_per_decision}};
}

BallEpisodeResult RunBallEpisode(const BallAgent& agent, BallAgentWorker& worker, scenarios::BallAvoidance& env,
                                 std::uint64_t seed, double discount_horizon_ms, double lambda, AgentGradient* g,
                                 nlohmann::json* raster) {
  using Clock = std::chrono::steady_clock;
  (void)agent;
  const bool learning = g != nullptr;
  BallEpisodeResult r;
  r.decision_hist.assign(kHistBins, 0);
  std::mt19937_64 rng(Mix64(seed ^ kPolicySalt));
  const double gamma_ms = std::exp(-1.0 / discount_horizon_ms);
  const int capacity = worker.slots();

  // The decisions whose update waits for later values: slot, action, value,
  // then the discounted reward and the discount up to the next decision.
  struct Pending {
    int slot;
    int action;
    double value;
    double reward;
    double discount;
  };
  std::vector<Pending> chunk;
  chunk.reserve(static_cast<std::size_t>(capacity));
  // TD(lambda) advantages backwards over the chunk; the last entry is
  // terminal (V(end) = 0) or, when not, kept for the next chunk.
  auto flush = [&](bool terminal) {
    const std::size_t n = chunk.size();
    const std::size_t learn = terminal ? n : n - 1;
    double adv = 0.0;
    for (std::size_t k = learn; k-- > 0;) {
      const Pending& p = chunk[k];
      const double v_next = k + 1 < n ? chunk[k + 1].value : 0.0;
      const double delta = p.reward + p.discount * v_next - p.value;
      adv = k + 1 < learn ? delta + p.discount * lambda * adv : delta;
      worker.Learn(p.slot, p.action, adv, *g);
    }
    if (!terminal) chunk.erase(chunk.begin(), chunk.begin() + static_cast<std::ptrdiff_t>(n - 1));
  };

  scenarios::BallObservation obs = env.Reset(seed);
  std::span<const physics::PixelEvent> events = obs.events;
  bool frame_ready = obs.frame_ready;
  int action = static_cast<int>(scenarios::BallAction::kHover);
  int slot = 0;
  worker.Select(slot);
  worker.Open(events);
  double compute_s = 0.0;
  const int raster_at = 8;  // the decision whose raster is published
  for (;;) {
    const auto t0 = Clock::now();
    const bool decided = worker.Tick(frame_ready, events);
    if (decided) {
      const int ms = worker.window_ms();  // before Finish runs the window on
      const BallDecision& d = worker.Finish(learning);
      compute_s += std::chrono::duration<double>(Clock::now() - t0).count();
      int next = d.greedy;
      if (learning) next = Sample(d.policy, rng);
      else if (next < 0) next = action;  // no actor spiked: the action holds
      r.decision_ms_sum += ms;
      ++r.decision_hist[static_cast<std::size_t>(std::min(ms, kHistBins - 1))];
      ++r.decisions;
      r.hidden_active_sum += d.hidden_active;
      r.value_sum += d.value;
      if (raster && r.decisions == raster_at) *raster = worker.Raster();
      if (learning) {
        chunk.push_back({slot, next, d.value, 0.0, 1.0});
        if (static_cast<int>(chunk.size()) == capacity) flush(false);
      }
      action = next;
      slot = (slot + 1) % capacity;
      worker.Select(slot);
      worker.Open(events);  // the next window opens on the newest frame
    } else {
      compute_s += std::chrono::duration<double>(Clock::now() - t0).count();
    }
    const scenarios::BallStep step = env.Step(action);
    if (!chunk.empty()) {
      Pending& p = chunk.back();
      p.reward += p.discount * step.reward;
      p.discount *= gamma_ms;
    }
    events = step.observation.events;
    frame_ready = step.observation.frame_ready;
    if (step.terminated || step.truncated) {
      if (learning && !chunk.empty()) flush(true);
      r.success = step.info.success;
      r.hit = step.info.hit;
      r.episode_return = step.info.episode_return;
      r.duration_ms = step.observation.time_ms;
      break;
    }
  }
  r.compute_us = compute_s * 1e6;
  return r;
}

nlohmann::json EvaluateBallPolicy(const std::string& policy_name, const scenarios::BallAvoidanceParams& p,
                                  std::uint64_t seed, int episodes) {
  scenarios::BallAvoidance env(p);
  auto policy = scenarios::MakeBallPolicy(policy_name, p);
  double success = 0, ret = 0;
  for (int e = 0; e < episodes; ++e) {
    const std::uint64_t s = SeedFor(seed, kEvalStream, static_cast<std::uint64_t>(e));
    scenarios::BallObservation obs = env.Reset(s);
    policy->Reset(Mix64(s ^ kPolicySalt));
    scenarios::BallInfo info;
    info.uav = env.world().uav();
    info.ball = env.world().ball();
    scenarios::BallStep step;
    do {
      step = env.Step(policy->Act(obs, info));
      obs = step.observation;
      info = step.info;
    } while (!step.terminated && !step.truncated);
    success += info.success ? 1 : 0;
    ret += info.episode_return;
  }
  return {{"policy", policy_name}, {"episodes", episodes}, {"success_rate", success / episodes},
          {"mean_return", ret / episodes}};
}

BallTrainer::BallTrainer(std::uint64_t seed, const BallConfig& config, std::int64_t episodes)
    : seed_(seed), config_(config), episodes_(episodes), agent_(MakeAgent(config)), pool_(config.training.threads),
      reducer_(std::make_unique<LocalReducer>()) {
  Require(episodes >= 0 && episodes <= 100'000'000, "episodes",
          "must be in [0, 100000000] (got " + std::to_string(episodes) + ")");
  std::mt19937_64 rng(SeedFor(seed, kInitStream, 0));
  agent_->InitWeights(rng);
  for (int w = 0; w < pool_.size(); ++w) {
    envs_.push_back(std::make_unique<scenarios::BallAvoidance>(config.scenario));
    workers_.push_back(agent_->MakeWorker(config.training.decision_slots));
  }
  for (int b = 0; b < config.training.episodes_per_batch; ++b) grads_.push_back(agent_->MakeGradient());
  total_ = agent_->MakeGradient();
}

nlohmann::json BallTrainer::config() const {
  nlohmann::json c = ToJson(config_);
  c["seed"] = seed_;
  c["episodes"] = episodes_;
  return c;
}

nlohmann::json BallTrainer::Advance(EventSink& sink) {
  const auto t0 = std::chrono::steady_clock::now();
  const BallTrainingParams& tp = config_.training;
  const int n = static_cast<int>(std::min<std::int64_t>(tp.episodes_per_batch, episodes_ - episodes_done_));
  if (n <= 0) throw std::logic_error("BallTrainer::Advance: the run is finished");
  results_.resize(static_cast<std::size_t>(n));
  const bool want_raster = tp.raster_every > 0 && batches_ % tp.raster_every == 0;
  nlohmann::json raster;
  const std::int64_t first = episodes_done_;
  const double progress = episodes_ > 1 ? static_cast<double>(first) / static_cast<double>(episodes_) : 1.0;
  if (tp.temperature_start_ms > 0)
    agent_->SetTemperature(GeometricAnneal(tp.temperature_start_ms, config_.snn.policy_temperature_ms, progress, 1.0));
  // This process's share of the batch (all of it without MPI); episode
  // `share.begin + task` uses gradient slot `task`.
  const Share share = reducer_->ShareOf(n);
  pool_.Run(share.size(), [&](int task, int worker) {
    AgentGradient& g = grads_[static_cast<std::size_t>(task)];
    g.Clear();
    const int episode = share.begin + task;
    const std::uint64_t s = SeedFor(seed_, kTrainStream, static_cast<std::uint64_t>(first + episode));
    results_[static_cast<std::size_t>(episode)] =
        RunBallEpisode(*agent_, *workers_[static_cast<std::size_t>(worker)], *envs_[static_cast<std::size_t>(worker)], s,
                       tp.discount_horizon_ms, tp.lambda, &g, want_raster && episode == 0 ? &raster : nullptr);
  });
  std::vector<const AgentGradient*> parts;
  for (int i = 0; i < share.size(); ++i) parts.push_back(&grads_[static_cast<std::size_t>(i)]);
  reducer_->Reduce(parts, total_);
  GatherResults(share, results_);
  double scale = std::pow(tp.rate_end_scale, progress) / n;
  const double norm = std::sqrt(total_.SquaredNorm()) * scale;
  if (agent_->max_grad_norm() > 0 && norm > agent_->max_grad_norm()) scale *= agent_->max_grad_norm() / norm;
  agent_->Apply(total_, scale);
  episodes_done_ += n;
  ++batches_;

  const BallEvaluation train = Aggregate(results_, results_.size());
  double hidden = 0, value = 0, hits = 0;
  int decisions = 0;
  for (const BallEpisodeResult& r : results_) {
    hidden += r.hidden_active_sum;
    value += r.value_sum;
    decisions += r.decisions;
    hits += r.hit ? 1 : 0;
    sink.Publish({"episode", {{"episode", first + (&r - results_.data())},
                              {"success", r.success}, {"hit", r.hit}, {"return", r.episode_return},
                              {"decisions", r.decisions},
                              {"mean_decision_ms", r.decisions ? r.decision_ms_sum / r.decisions : 0.0},
                              {"duration_ms", r.duration_ms}}});
  }
  wall_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  double eval_success = -1, eval_ms = -1;
  if (tp.eval_every > 0 && batches_ % tp.eval_every == 0) {
    const BallEvaluation e = EvaluateAgent(seed_, tp.eval_episodes);
    eval_success = e.success_rate;
    eval_ms = e.mean_decision_ms;
    last_eval_ = e.ToJson();
  }
  const auto t_validate = std::chrono::steady_clock::now();
  double validation = -1;
  if (tp.validate_every > 0 && (batches_ % tp.validate_every == 0 || episodes_done_ >= episodes_)) {
    const BallEvaluation v = EvaluateStream(seed_, kValidationStream, tp.validation_episodes);
    validation = v.success_rate;
    sink.Publish({"episode_record", RecordBallEpisode(*agent_, config_.scenario, SeedFor(seed_, kValidationStream, 0))});
    // The latest of the best: ties go to the later weights, so early
    // stopping only guards against a late collapse.
    const double score = v.success_rate;
    if (score >= best_score_) {
      best_score_ = score;
      best_batch_ = batches_;
      best_ = agent_->Tensors();
    }
  }
  if (tp.keep_best && episodes_done_ >= episodes_ && !best_.empty() && best_batch_ != batches_) {
    WeightsExport w;
    w.tensors = best_;
    agent_->LoadTensors(w);
  }
  // Validation (early stopping) is part of training; the learning-curve evaluation is not.
  wall_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t_validate).count();
  nlohmann::json row = {{"batch", batches_},
                        {"episodes", episodes_done_},
                        {"return", train.mean_return},
                        {"success_rate", train.success_rate},
                        {"hit_rate", hits / n},
                        {"mean_decision_ms", train.mean_decision_ms},
                        {"decisions_per_episode", train.decisions_per_episode},
                        {"hidden_active", decisions ? hidden / decisions : 0.0},
                        {"mean_value", decisions ? value / decisions : 0.0},
                        {"update_norm", norm},
                        {"eval_success_rate", eval_success},
                        {"eval_mean_decision_ms", eval_ms},
                        {"validation_success_rate", validation},
                        {"best_batch", best_batch_},
                        {"wall_s", wall_s_}};
  sink.Publish({"iteration", row});
  if (!raster.is_null()) {
    raster["batch"] = batches_;
    raster["agent"] = config_.agent;
    raster["frame"] = {{"width", config_.scenario.camera.width_px}, {"height", config_.scenario.camera.height_px}};
    sink.Publish({"raster", raster});
  }
  return row;
}

BallEvaluation BallTrainer::EvaluateAgent(std::uint64_t seed, int episodes) const {
  return EvaluateStream(seed, kEvalStream, episodes);
}

BallEvaluation BallTrainer::EvaluateStream(std::uint64_t seed, std::uint64_t stream, int episodes) const {
  std::vector<BallEpisodeResult> results(static_cast<std::size_t>(episodes));
  const Share share = reducer_->ShareOf(episodes);
  pool_.Run(share.size(), [&](int task, int worker) {
    const int episode = share.begin + task;
    const std::uint64_t s = SeedFor(seed, stream, static_cast<std::uint64_t>(episode));
    results[static_cast<std::size_t>(episode)] =
        RunBallEpisode(*agent_, *workers_[static_cast<std::size_t>(worker)], *envs_[static_cast<std::size_t>(worker)], s,
                       config_.training.discount_horizon_ms, config_.training.lambda, nullptr);
  });
  GatherResults(share, results);
  return Aggregate(results, results.size());
}

// Over MPI, every rank receives every episode's result of the batch (the
// metrics row and the validation score are then the same on every rank).
void BallTrainer::GatherResults(const Share& share, std::vector<BallEpisodeResult>& results) const {
  if (reducer_->size() == 1) return;
  std::vector<std::string> local;
  for (int e = share.begin; e < share.end; ++e) local.push_back(EncodeResult(results[static_cast<std::size_t>(e)]));
  const std::vector<std::string> all = reducer_->AllGather(std::move(local));
  if (all.size() != results.size()) throw std::runtime_error("ball: gathered " + std::to_string(all.size()) +
                                                             " episode results, expected " + std::to_string(results.size()));
  for (std::size_t e = 0; e < all.size(); ++e) results[e] = DecodeResult(all[e]);
}

nlohmann::json BallTrainer::Summary() const {
  const BallEvaluation e = EvaluateAgent(seed_, config_.training.eval_episodes);
  nlohmann::json s = e.ToJson();
  s["scenario"] = "ball";
  s["agent"] = config_.agent;
  s["seed"] = seed_;
  s["eval_episodes"] = e.episodes;
  s["episodes"] = episodes_done_;
  s["threads"] = pool_.size();
  s["wall_s"] = wall_s_;
  s["best_batch"] = best_batch_;
  return s;
}

nlohmann::json BallTrainer::Evaluate(std::uint64_t seed) const {
  const BallEvaluation e = EvaluateAgent(seed, config_.training.eval_episodes);
  nlohmann::json j = e.ToJson();
  j["agent"] = config_.agent;
  j["decision_hist_ms"] = e.decision_hist;
  return j;
}

WeightsExport BallTrainer::ExportWeights() const {
  WeightsExport w;
  w.tensors = agent_->Tensors();
  w.metadata = agent_->Describe();
  w.metadata["format"] = "spikefly.weights.v1";
  w.metadata["scenario"] = "ball";
  w.metadata["agent"] = config_.agent;
  w.metadata["config"] = ToJson(config_);
  if (config_.agent == "snn") {
    w.metadata["lif"] = ToJson(config_.lif);
    w.metadata["snn"] = ToJson(config_.snn);
  } else {
    w.metadata["ann"] = ToJson(config_.ann);
  }
  w.metadata["episodes"] = episodes_done_;
  w.metadata["seed"] = seed_;
  return w;
}

void BallTrainer::ImportWeights(const WeightsExport& w) { agent_->LoadTensors(w); }

std::string BallTrainer::SaveCheckpoint() const {
  nlohmann::json j = {{"episodes_done", episodes_done_}, {"batches", batches_}, {"wall_s", wall_s_},
                      {"weights", WeightsToJson(ExportWeights())}, {"best_batch", best_batch_}};
  if (!best_.empty()) {
    WeightsExport b;
    b.tensors = best_;
    j["best"] = WeightsToJson(b);
    j["best_score"] = best_score_;
  }
  return j.dump();
}

void BallTrainer::LoadCheckpoint(std::string_view bytes) {
  const nlohmann::json j = nlohmann::json::parse(bytes, nullptr, false);
  if (j.is_discarded() || !j.contains("episodes_done") || !j.contains("weights"))
    throw std::invalid_argument("checkpoint: not a ball checkpoint");
  ImportWeights(WeightsFromJson(j["weights"]));
  episodes_done_ = j["episodes_done"].get<std::int64_t>();
  batches_ = j.value("batches", std::int64_t{0});
  wall_s_ = j.value("wall_s", 0.0);
  best_batch_ = j.value("best_batch", std::int64_t{0});
  best_.clear();
  best_score_ = -1e300;
  if (j.contains("best")) {
    best_ = WeightsFromJson(j["best"]).tensors;
    best_score_ = j.value("best_score", -1e300);
  }
}

}  // namespace spikefly::engine
