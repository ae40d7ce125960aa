#include "server/engine/ball_trainer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <mutex>
#include <optional>
#include <random>
#include <stdexcept>

#include "physics/param_checks.h"
#include "scenarios/ball_policies.h"
#include "server/engine/config_json.h"
#include "server/engine/episode_record.h"
#include "server/engine/schedule.h"
#include "server/engine/safetensors.h"
#include "server/engine/seeding.h"
#include "server/engine/weights_json.h"

namespace spikefly::engine {
namespace {

constexpr std::uint64_t kInitStream = 0;
constexpr std::uint64_t kTrainStream = 1;
constexpr std::uint64_t kEvalStream = kBallEvalStream;
constexpr std::uint64_t kValidationStream = kBallValidationStream;
constexpr std::uint64_t kPolicySalt = 0x5bd1e995ull;
constexpr std::uint64_t kTeacherSalt = 0x7feb352dull;  // whether the oracle flies an imitation throw
constexpr int kHistBins = 128;  // decision-time histogram: 1 ms bins, the last one open

using physics::check::InRange;
using physics::check::NonNegative;
using physics::check::Positive;
using physics::check::Reject;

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
  const int n_inputs = BallInputEncoder(c.input, c.scenario.camera.width_px, c.scenario.camera.height_px).n_inputs();
  if (c.agent == "snn") return MakeSpikingBallAgent(c.lif, c.snn, n_inputs);
  return MakeMlpBallAgent(c.ann, n_inputs);
}

BallEvaluation Aggregate(const std::vector<BallEpisodeResult>& results, std::size_t n) {
  BallEvaluation e;
  e.episodes = static_cast<int>(n);
  e.decision_hist.assign(kHistBins, 0);
  double decisions = 0, ms = 0, us = 0, f2a = 0, value = 0, to_go = 0, sq_error = 0;
  int threatening = 0, harmless = 0, labelled = 0, agreed = 0, labelled_move = 0, agreed_move = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const BallEpisodeResult& r = results[i];
    labelled += r.labelled;
    agreed += r.agreed;
    labelled_move += r.labelled_move;
    agreed_move += r.agreed_move;
    e.success_rate += r.success ? 1.0 : 0.0;
    f2a += r.frame_to_action_ms_sum;
    value += r.values_measured ? r.value_sum : 0.0;
    to_go += r.return_to_go_sum;
    sq_error += r.value_sq_error_sum;
    e.mean_final_distance_m += r.final_distance_m;
    e.mean_max_distance_m += r.max_distance_m;
    if (r.harmless) {
      ++harmless;
      e.stay_rate_harmless += r.max_distance_m < r.stay_radius_m ? 1.0 : 0.0;
      e.mean_return_harmless += r.episode_return;
    } else {
      ++threatening;
      e.hit_rate_threatening += r.hit ? 1.0 : 0.0;
      e.mean_return_threatening += r.episode_return;
    }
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
    e.mean_final_distance_m /= static_cast<double>(n);
    e.mean_max_distance_m /= static_cast<double>(n);
  }
  if (harmless > 0) {
    e.stay_rate_harmless /= harmless;
    e.mean_return_harmless /= harmless;
  }
  if (threatening > 0) {
    e.hit_rate_threatening /= threatening;
    e.mean_return_threatening /= threatening;
  }
  if (labelled > 0) e.teacher_agreement = static_cast<double>(agreed) / labelled;
  if (labelled_move > 0) e.teacher_agreement_move = static_cast<double>(agreed_move) / labelled_move;
  int valued = 0;
  for (std::size_t i = 0; i < n; ++i) valued += results[i].values_measured;
  e.value_measured = valued > 0;
  if (valued > 0) {
    e.mean_value = value / valued;
    e.mean_return_to_go = to_go / valued;
    e.value_rmse = std::sqrt(sq_error / valued);
  }
  if (decisions > 0) {
    e.frame_to_action_ms = f2a / decisions;
    e.mean_decision_ms = ms / decisions;
    e.compute_us_per_decision = us / decisions;
  }
  return e;
}

// One episode's result as bytes for the ranks' gather: the fields raw, in
// a fixed order (doubles stay exact), then the histogram's count and bins.
// Both ends run the same binary.
template <class Result, class Fn>
void ForEachResultField(Result& r, Fn&& fn) {
  fn(r.success);
  fn(r.hit);
  fn(r.harmless);
  fn(r.max_distance_m);
  fn(r.final_distance_m);
  fn(r.stay_radius_m);
  fn(r.frame_to_action_ms_sum);
  fn(r.episode_return);
  fn(r.decisions);
  fn(r.decision_ms_sum);
  fn(r.compute_us);
  fn(r.hidden_active_sum);
  fn(r.value_sum);
  fn(r.values_measured);
  fn(r.return_to_go_sum);
  fn(r.value_sq_error_sum);
  fn(r.duration_ms);
  fn(r.labelled);
  fn(r.agreed);
  fn(r.labelled_move);
  fn(r.agreed_move);
}

std::string EncodeResult(const BallEpisodeResult& r) {
  std::string out;
  const auto put = [&](const auto& v) { out.append(reinterpret_cast<const char*>(&v), sizeof v); };
  ForEachResultField(r, put);
  put(static_cast<std::uint32_t>(r.decision_hist.size()));
  out.append(reinterpret_cast<const char*>(r.decision_hist.data()), r.decision_hist.size() * sizeof(int));
  return out;
}

BallEpisodeResult DecodeResult(const std::string& bytes) {
  BallEpisodeResult r;
  std::size_t at = 0;
  const auto get = [&](auto& v) {
    if (at + sizeof v > bytes.size()) throw std::runtime_error("ball: truncated episode result from another rank");
    std::memcpy(&v, bytes.data() + at, sizeof v);
    at += sizeof v;
  };
  ForEachResultField(r, get);
  std::uint32_t bins = 0;
  get(bins);
  if (at + std::size_t{bins} * sizeof(int) != bytes.size())
    throw std::runtime_error("ball: episode result of the wrong size from another rank");
  r.decision_hist.resize(bins);
  if (bins > 0) std::memcpy(r.decision_hist.data(), bytes.data() + at, std::size_t{bins} * sizeof(int));
  return r;
}

}  // namespace

void Validate(const BallTrainingParams& p) {
  InRange("episodes_per_batch", p.episodes_per_batch, 1, 4096);
  InRange("threads", p.threads, 1, 256);
  Positive("discount_horizon_ms", p.discount_horizon_ms);
  if (!(p.rate_end_scale > 0 && p.rate_end_scale <= 1)) Reject("rate_end_scale", p.rate_end_scale, "must be in (0, 1]");
  NonNegative("temperature_start_ms", p.temperature_start_ms);
  InRange("lambda", p.lambda, 0, 1);
  InRange("decision_slots", p.decision_slots, 2, 4096);
  InRange("eval_episodes", p.eval_episodes, 1, 1000000);
  NonNegative("eval_every", p.eval_every);
  NonNegative("raster_every", p.raster_every);
  NonNegative("validate_every", p.validate_every);
  InRange("validation_episodes", p.validation_episodes, 1, 1000000);
  if (p.keep_best != 0 && p.keep_best != 1) Reject("keep_best", p.keep_best, "must be 0 or 1");
  if (p.reference_levels != 0 && p.reference_levels != 1) Reject("reference_levels", p.reference_levels, "must be 0 or 1");
  NonNegative("curriculum_episodes", static_cast<double>(p.curriculum_episodes));
  NonNegative("imitation_episodes", static_cast<double>(p.imitation_episodes));
  NonNegative("imitation_rate", p.imitation_rate);
  Positive("imitation_temperature_ms", p.imitation_temperature_ms);
  InRange("imitation_oracle_start", p.imitation_oracle_start, 0, 1);
  InRange("imitation_oracle_end", p.imitation_oracle_end, 0, 1);
  if (p.imitation_home != 0 && p.imitation_home != 1) Reject("imitation_home", p.imitation_home, "must be 0 or 1");
  NonNegative("imitation_hover_weight", p.imitation_hover_weight);
  InRange("imitation_margin_m", p.imitation_margin_m, 0, 2);
  if (p.imitation_teacher != "oracle" && p.imitation_teacher != "camera")
    throw ConfigError("imitation_teacher", "must be \"oracle\" or \"camera\" (got \"" + p.imitation_teacher + "\")");
}

BallConfig BallDefaults(const std::string& agent) {
  if (agent != "snn" && agent != "ann")
    throw ConfigError("agent", "must be \"snn\" or \"ann\" (got \"" + agent + "\")");
  BallConfig c;
  c.agent = agent;
  // Ball windows are short: decisions in tens of ms, values decoded over them.
  c.lif.window_ms = 60.0;
  c.lif.tau_v_ms = 20.0;
  // The recipe on the throws that need eyes (docs/results.md): the last two
  // frames with on/off polarity on their own neurons and the UAV's odometry
  // (so that it can fly back), input weights that matter beside the bias
  // (std 1, not 0.3), a policy that anneals to near-greedy (3 -> 0.3 ms, so
  // the first spike flies what training sampled), a 1 s horizon with
  // lambda 0.95 (a dodge pays back over the second after the ball), and
  // frequent validation on 100 throws with early stopping (the greedy
  // policy's return swings between batches).
  c.input.frames = 2;
  c.input.polarity = 1;
  c.input.odometry_bins = 8;
  c.snn.init_in_std = 1.0;
  c.snn.policy_temperature_ms = 0.3;
  c.training.discount_horizon_ms = 1000.0;
  c.training.lambda = 0.95;
  c.training.validate_every = 5;
  c.training.validation_episodes = 100;
  // The conventional agent trains on the exact sparse sum of its active
  // input columns; `eval ball --config '{"ann": {"sparse_input": 0}}'` times
  // the dense product a conventional network does (same decisions).
  c.ann.sparse_input = 1;
  return c;
}

std::int64_t BallDefaultEpisodes(const std::string&) { return 3000; }

nlohmann::json ToJson(const BallConfig& c) {
  nlohmann::json scenario = nlohmann::json::object(), curriculum = nlohmann::json::object();
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { scenario[name] = ToJson(group); });
  VisitGroups(c.curriculum, [&](const char* name, const auto& group) { curriculum[name] = ToJson(group); });
  return {{"agent", c.agent},        {"lif", ToJson(c.lif)},      {"snn", ToJson(c.snn)},
          {"ann", ToJson(c.ann)},    {"input", ToJson(c.input)},  {"scenario", scenario},
          {"curriculum", curriculum}, {"training", ToJson(c.training)}, {"camera_policy", ToJson(c.camera_policy)}};
}

namespace {

// {"ball": {...}, "episode": {...}, ...} onto p; errors name `section.group.field`.
void UpdateScenario(const nlohmann::json& value, scenarios::BallAvoidanceParams& p, const std::string& section) {
  if (!value.is_object()) throw ConfigError(section, "must be a JSON object of groups");
  for (const auto& item : value.items()) {
    // Named, not bound: clang 14 cannot capture structured bindings in a lambda.
    const std::string& group = item.key();
    const auto& fields = item.value();
    bool found = false;
    VisitGroups(p, [&](const char* name, auto& sub) {
      if (group != name) return;
      found = true;
      UpdateFromJson(fields, sub, section + "." + name);
    });
    if (!found)
      throw ConfigError(section + "." + group, "unknown group (known: world, uav, ball, camera, events, episode, reward)");
  }
}

}  // namespace

BallConfig BallConfigFromJson(const nlohmann::json& overrides) {
  if (!overrides.is_null() && !overrides.is_object()) throw ConfigError("", "must be a JSON object");
  std::string agent = "snn";
  if (overrides.contains("agent")) {
    if (!overrides["agent"].is_string()) throw ConfigError("agent", "must be a string (snn, ann)");
    agent = overrides["agent"].get<std::string>();
  }
  BallConfig c = BallDefaults(agent);
  for (const auto& [key, value] : overrides.items()) {
    if (key == "agent") continue;
    if (key == "lif") UpdateFromJson(value, c.lif, "lif");
    else if (key == "snn") UpdateFromJson(value, c.snn, "snn");
    else if (key == "ann") UpdateFromJson(value, c.ann, "ann");
    else if (key == "input") UpdateFromJson(value, c.input, "input");
    else if (key == "training") UpdateFromJson(value, c.training, "training");
    else if (key == "scenario") UpdateScenario(value, c.scenario, "scenario");
    else if (key == "camera_policy") UpdateFromJson(value, c.camera_policy, "camera_policy");
    else if (key == "curriculum") continue;  // below: it starts from the scenario
    else
      throw ConfigError(key,
                        "unknown section (known: agent, lif, snn, ann, input, scenario, curriculum, training, camera_policy)");
  }
  c.curriculum = c.scenario;
  if (overrides.contains("curriculum")) UpdateScenario(overrides["curriculum"], c.curriculum, "curriculum");
  ValidateAs(c.lif, "lif");
  ValidateAs(c.snn, "snn");
  ValidateAs(c.ann, "ann");
  ValidateAs(c.input, "input");
  ValidateAs(c.training, "training");
  ValidateAs(c.camera_policy, "camera_policy");
  if (c.snn.n_actions != 3 && c.snn.n_actions != scenarios::kBallActionCount)
    throw ConfigError("snn.n_actions", "must be 3 (left, right, hover) or 4 (and home: fly back to the start)");
  WithinField("scenario", [&] { scenarios::Validate(c.scenario); });
  WithinField("curriculum", [&] { scenarios::Validate(c.curriculum); });
  if (c.curriculum.camera.width_px != c.scenario.camera.width_px ||
      c.curriculum.camera.height_px != c.scenario.camera.height_px)
    throw ConfigError("curriculum.camera", "must have the scenario's image size (the agent's input)");
  return c;
}

nlohmann::json BallEvaluation::ToJson() const {
  return {{"episodes", episodes},
          {"success_rate", success_rate},
          {"mean_return", mean_return},
          {"mean_decision_ms", mean_decision_ms},
          {"frame_to_action_ms", frame_to_action_ms},
          {"hit_rate_threatening", hit_rate_threatening},
          {"stay_rate_harmless", stay_rate_harmless},
          {"decisions_per_episode", decisions_per_episode},
          {"compute_us_per_decision", compute_us_per_decision},
          {"mean_return_threatening", mean_return_threatening},
          {"mean_return_harmless", mean_return_harmless},
          {"mean_final_distance_m", mean_final_distance_m},
          {"mean_max_distance_m", mean_max_distance_m},
          {"mean_value", value_measured ? nlohmann::json(mean_value) : nlohmann::json(nullptr)},
          {"mean_return_to_go", value_measured ? nlohmann::json(mean_return_to_go) : nlohmann::json(nullptr)},
          {"value_rmse", value_measured ? nlohmann::json(value_rmse) : nlohmann::json(nullptr)},
          {"teacher_agreement", teacher_agreement >= 0 ? nlohmann::json(teacher_agreement) : nlohmann::json(nullptr)},
          {"teacher_agreement_move",
           teacher_agreement_move >= 0 ? nlohmann::json(teacher_agreement_move) : nlohmann::json(nullptr)}};
}

BallEpisodeResult RunBallEpisode(const BallAgent& agent, BallAgentWorker& worker, BallInputEncoder& encoder,
                                 scenarios::BallAvoidance& env, std::uint64_t seed, double discount_horizon_ms,
                                 double lambda, AgentGradient* g, nlohmann::json* raster,
                                 const BallTeacher* teacher) {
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
    int label;  // the teacher's action (-1: none)
  };
  const bool imitate = teacher && teacher->learn && teacher->oracle;
  std::vector<Pending> chunk;
  chunk.reserve(static_cast<std::size_t>(capacity));
  // For the critic's diagnosis: each ms's reward and each decision's (ms, V).
  std::vector<double> rewards;
  rewards.reserve(static_cast<std::size_t>(env.params().episode.time_limit_ms / env.params().world.dt_ms) + 2);
  std::vector<std::pair<std::size_t, double>> values;
  values.reserve(rewards.capacity() / 4);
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
      if (imitate && p.label >= 0)
        worker.Imitate(p.slot, p.label,
                       teacher->weight * (p.label == static_cast<int>(scenarios::BallAction::kHover) ? teacher->hover_weight : 1.0),
                       teacher->temperature_ms, adv, *g);
      else
        worker.Learn(p.slot, p.action, adv, *g);
    }
    if (!terminal) chunk.erase(chunk.begin(), chunk.begin() + static_cast<std::ptrdiff_t>(n - 1));
  };

  scenarios::BallObservation obs = env.Reset(seed);
  if (teacher && teacher->oracle) teacher->oracle->Reset(seed);
  // The teacher's view: the true state now (frame_ready and time of the observation).
  scenarios::BallObservation t_obs = obs;
  scenarios::BallInfo t_info = env.info();
  encoder.Reset();
  const double y0 = env.start_W().y();
  double y_now = env.info().uav.p_W.y() - y0, v_now = env.info().uav.v_W.y();
  encoder.PushFrame(obs.events, obs.frame_time_ms, y_now, v_now);
  // Encoded when read: at a window's opening and (conventional) at a new frame.
  std::span<const std::int32_t> inputs = encoder.Encode(y_now, v_now);
  bool frame_ready = obs.frame_ready;
  r.harmless = env.current_throw().harmless;
  r.stay_radius_m = env.params().episode.stay_radius_m;
  // Capture time of the newest frame; age of the frame the open window read, at its opening.
  double frame_ms = obs.frame_time_ms, now_ms = obs.time_ms, window_age_ms = 0.0;
  int action = static_cast<int>(scenarios::BallAction::kHover);
  int slot = 0;
  worker.SetLearning(learning);  // greedy episodes: the actor alone decides
  worker.Select(slot);
  worker.Open(inputs);
  double compute_s = 0.0;
  const int raster_at = 8;  // the decision whose raster is published
  int teacher_action = -1;
  for (;;) {
    // The oracle acts every ms on the true state (it replans at each frame).
    int label = -1;
    if (teacher && teacher->oracle) {
      teacher_action = static_cast<int>(teacher->oracle->Act(t_obs, t_info));
      label = teacher_action;
      if (teacher->n_actions > static_cast<int>(scenarios::BallAction::kHome) && teacher->home_label &&
          teacher->oracle->returning() && teacher_action != static_cast<int>(scenarios::BallAction::kHover))
        label = static_cast<int>(scenarios::BallAction::kHome);
      if (label >= teacher->n_actions) label = static_cast<int>(scenarios::BallAction::kHover);
    }
    const auto t0 = Clock::now();
    if (frame_ready && worker.decides_on_newest_frame()) inputs = encoder.Encode(y_now, v_now);
    const bool decided = worker.Tick(frame_ready, inputs);
    if (decided) {
      const int ms = worker.window_ms();  // before Finish runs the window on
      const BallDecision& d = worker.Finish(learning);
      const double tick_s = std::chrono::duration<double>(Clock::now() - t0).count();
      compute_s += tick_s;
      // The action takes effect in this step. The conventional agent read
      // the frame that has just arrived: its delay is its compute; the
      // spiking window read the frame of its opening.
      r.frame_to_action_ms_sum += worker.decides_on_newest_frame() ? tick_s * 1e3 : window_age_ms + ms;
      int next = d.greedy;
      if (learning) next = Sample(d.policy, rng);
      else if (next < 0) next = action;  // no actor spiked: the action holds
      r.decision_ms_sum += ms;
      ++r.decision_hist[static_cast<std::size_t>(std::min(ms, kHistBins - 1))];
      ++r.decisions;
      r.hidden_active_sum += d.hidden_active;
      r.value_sum += d.value;
      // The spiking critic's value is complete only when the window ran on (learning).
      if (learning) values.emplace_back(rewards.size(), d.value);
      if (label >= 0) {
        ++r.labelled;
        r.agreed += d.greedy == label ? 1 : 0;
        if (label != static_cast<int>(scenarios::BallAction::kHover)) {
          ++r.labelled_move;
          r.agreed_move += d.greedy == label ? 1 : 0;
        }
      }
      if (raster && r.decisions == raster_at) *raster = worker.Raster();
      if (learning) {
        chunk.push_back({slot, next, d.value, 0.0, 1.0, label});
        if (static_cast<int>(chunk.size()) == capacity) flush(false);
      }
      action = next;
      slot = (slot + 1) % capacity;
      worker.Select(slot);
      inputs = encoder.Encode(y_now, v_now);
      worker.Open(inputs);  // the next window opens on the newest frame
      window_age_ms = now_ms - frame_ms;
    } else {
      compute_s += std::chrono::duration<double>(Clock::now() - t0).count();
    }
    const scenarios::BallStep step =
        env.Step(teacher && teacher->flies && teacher_action >= 0 ? teacher_action : action);
    t_obs = step.observation;
    t_info = step.info;
    rewards.push_back(step.reward);
    if (!chunk.empty()) {
      Pending& p = chunk.back();
      p.reward += p.discount * step.reward;
      p.discount *= gamma_ms;
    }
    frame_ready = step.observation.frame_ready;
    y_now = step.info.uav.p_W.y() - y0;
    v_now = step.info.uav.v_W.y();
    if (frame_ready) encoder.PushFrame(step.observation.events, step.observation.frame_time_ms, y_now, v_now);
    frame_ms = step.observation.frame_time_ms;
    now_ms = step.observation.time_ms;
    if (step.terminated || step.truncated) {
      if (learning && !chunk.empty()) flush(true);
      r.max_distance_m = step.info.max_distance_m;
      r.final_distance_m = step.info.distance_m;
      r.success = step.info.success;
      r.hit = step.info.hit;
      r.episode_return = step.info.episode_return;
      r.duration_ms = step.observation.time_ms;
      break;
    }
  }
  r.compute_us = compute_s * 1e6;
  // The discounted return from each ms on, backwards; each decision's error.
  double to_go = 0.0;
  std::size_t next = values.size();
  for (std::size_t k = rewards.size(); k-- > 0;) {
    to_go = rewards[k] + gamma_ms * to_go;
    while (next > 0 && values[next - 1].first == k) {
      --next;
      r.return_to_go_sum += to_go;
      r.value_sq_error_sum += (values[next].second - to_go) * (values[next].second - to_go);
      ++r.values_measured;
    }
  }
  return r;
}

std::vector<std::uint64_t> BallThrowSeeds(std::uint64_t seed, std::uint64_t stream, int episodes) {
  std::vector<std::uint64_t> seeds;
  for (int e = 0; e < episodes; ++e) seeds.push_back(SeedFor(seed, stream, static_cast<std::uint64_t>(e)));
  return seeds;
}

nlohmann::json BallPolicyResult::ToJson() const {
  nlohmann::json j = {{"policy", policy},
                      {"episodes", episodes},
                      {"success_rate", success_rate},
                      {"mean_return", mean_return},
                      {"hit_rate_threatening", hit_rate_threatening},
                      {"stay_rate_harmless", stay_rate_harmless},
                      {"mean_max_distance_m", mean_max_distance_m}};
  if (!plan.empty()) j["plan"] = plan;
  return j;
}

namespace {

// One reference-policy episode's outcome.
struct PolicyEpisode {
  bool success = false, hit = false, harmless = false;
  double ret = 0.0, max_distance = 0.0;
};

// The blind-best plan searched on `seeds` (the same on every rank: a model
// of the throws, no physics), or none for the other policies (name checked).
std::optional<scenarios::BlindBest> SearchPlan(const std::string& policy_name, const scenarios::BallAvoidanceParams& p,
                                               std::span<const std::uint64_t> seeds,
                                               const scenarios::BallCameraParams& camera = {}) {
  if (policy_name == "blind-best") return scenarios::SearchBlindBest(p, seeds);
  scenarios::MakeBallPolicy(policy_name, p, camera);  // validates the name (and the camera's settings)
  return std::nullopt;
}

// Flies the policy (blind-best: `blind`'s plan) on `seeds` with `threads` workers.
std::vector<PolicyEpisode> FlyPolicy(const std::string& policy_name, const scenarios::BallAvoidanceParams& p,
                                     std::span<const std::uint64_t> seeds, int threads,
                                     const std::optional<scenarios::BlindBest>& blind,
                                     const scenarios::BallCameraParams& camera = {}) {
  auto make = [&]() -> std::unique_ptr<scenarios::BallPolicy> {
    if (!blind) return scenarios::MakeBallPolicy(policy_name, p, camera);
    if (blind->constant) return std::make_unique<scenarios::ConstantPolicy>(blind->constant_action);
    return std::make_unique<scenarios::BlindPolicy>(p, blind->plan);
  };
  std::vector<PolicyEpisode> episodes(seeds.size());
  if (seeds.empty()) return episodes;
  ThreadPool pool(std::min<int>(threads, std::max<int>(1, static_cast<int>(seeds.size()))));
  std::vector<std::unique_ptr<scenarios::BallAvoidance>> envs;
  std::vector<std::unique_ptr<scenarios::BallPolicy>> policies;
  for (int w = 0; w < pool.size(); ++w) {
    envs.push_back(std::make_unique<scenarios::BallAvoidance>(p));
    policies.push_back(make());
  }
  pool.Run(static_cast<int>(seeds.size()), [&](int task, int worker) {
    scenarios::BallAvoidance& env = *envs[static_cast<std::size_t>(worker)];
    scenarios::BallPolicy& policy = *policies[static_cast<std::size_t>(worker)];
    const std::uint64_t s = seeds[static_cast<std::size_t>(task)];
    scenarios::BallObservation obs = env.Reset(s);
    policy.Reset(Mix64(s ^ kPolicySalt));
    scenarios::BallInfo info = env.info();
    scenarios::BallStep step;
    do {
      step = env.Step(policy.Act(obs, info));
      obs = step.observation;
      info = step.info;
    } while (!step.terminated && !step.truncated);
    episodes[static_cast<std::size_t>(task)] = {info.success, info.hit, info.harmless, info.episode_return,
                                                info.max_distance_m};
  });
  return episodes;
}

// The episodes summed in order (the same bits however they were flown).
BallPolicyResult Summarise(const std::string& policy_name, const std::optional<scenarios::BlindBest>& blind,
                           const std::vector<PolicyEpisode>& episodes, double stay) {
  BallPolicyResult out;
  out.policy = policy_name;
  out.episodes = static_cast<int>(episodes.size());
  if (blind) out.plan = blind->Name();
  int harmless = 0, threatening = 0;
  for (const PolicyEpisode& e : episodes) {
    out.success_rate += e.success;
    out.mean_return += e.ret;
    out.mean_max_distance_m += e.max_distance;
    if (e.harmless) {
      ++harmless;
      out.stay_rate_harmless += e.max_distance < stay;
    } else {
      ++threatening;
      out.hit_rate_threatening += e.hit;
    }
  }
  const double n = std::max<double>(1.0, static_cast<double>(episodes.size()));
  out.success_rate /= n;
  out.mean_return /= n;
  out.mean_max_distance_m /= n;
  if (harmless > 0) out.stay_rate_harmless /= harmless;
  if (threatening > 0) out.hit_rate_threatening /= threatening;
  return out;
}

// RunBallPolicy with the episodes split over the reducer's processes (each
// flies its share on `threads`, every process receives every episode):
// the same result on every process, bit for bit that of one process.
BallPolicyResult RunBallPolicySplit(const std::string& policy_name, const scenarios::BallAvoidanceParams& p,
                                    std::span<const std::uint64_t> seeds, int threads, GradientReducer& reducer) {
  const std::optional<scenarios::BlindBest> blind = SearchPlan(policy_name, p, seeds);
  const Share share = reducer.ShareOf(static_cast<int>(seeds.size()));
  const std::vector<PolicyEpisode> mine =
      FlyPolicy(policy_name, p, seeds.subspan(static_cast<std::size_t>(share.begin), static_cast<std::size_t>(share.size())),
                threads, blind);
  std::vector<std::string> local;
  for (const PolicyEpisode& e : mine) {
    const std::vector<std::uint8_t> cbor = nlohmann::json::to_cbor({e.success, e.hit, e.harmless, e.ret, e.max_distance});
    local.emplace_back(cbor.begin(), cbor.end());
  }
  const std::vector<std::string> all = reducer.AllGather(std::move(local));
  if (all.size() != seeds.size())
    throw std::runtime_error("ball: gathered " + std::to_string(all.size()) + " reference episodes, expected " +
                             std::to_string(seeds.size()));
  std::vector<PolicyEpisode> episodes;
  for (const std::string& r : all) {
    const nlohmann::json j = nlohmann::json::from_cbor(r);
    episodes.push_back({j[0].get<bool>(), j[1].get<bool>(), j[2].get<bool>(), j[3].get<double>(), j[4].get<double>()});
  }
  return Summarise(policy_name, blind, episodes, p.episode.stay_radius_m);
}

BallLevels LevelsOf(const BallPolicyResult& oracle, const BallPolicyResult& blind) {
  BallLevels l;
  l.oracle_return = oracle.mean_return;
  l.oracle_success_rate = oracle.success_rate;
  l.blind_best_return = blind.mean_return;
  l.blind_best_plan = blind.plan;
  return l;
}

}  // namespace

BallPolicyResult RunBallPolicy(const std::string& policy_name, const scenarios::BallAvoidanceParams& p,
                               std::span<const std::uint64_t> seeds, int threads,
                               const scenarios::BallCameraParams& camera) {
  InRange("threads", threads, 1, 256);
  // The blind-best plan is searched on these very throws, then flown in the world.
  const std::optional<scenarios::BlindBest> blind = SearchPlan(policy_name, p, seeds, camera);
  return Summarise(policy_name, blind, FlyPolicy(policy_name, p, seeds, threads, blind, camera),
                   p.episode.stay_radius_m);
}

double BallLevels::Score(double mean_return) const {
  const double span = oracle_return - blind_best_return;
  return std::abs(span) < 1e-12 ? 0.0 : (mean_return - blind_best_return) / span;
}

nlohmann::json BallLevels::ToJson() const {
  return {{"oracle_return", oracle_return},
          {"oracle_success_rate", oracle_success_rate},
          {"blind_best_return", blind_best_return},
          {"blind_best_plan", blind_best_plan}};
}

BallLevels MeasureBallLevels(const scenarios::BallAvoidanceParams& p, std::span<const std::uint64_t> seeds,
                             int threads) {
  return LevelsOf(RunBallPolicy("oracle", p, seeds, threads), RunBallPolicy("blind-best", p, seeds, threads));
}

nlohmann::json EvaluateBallPolicy(const std::string& policy_name, const scenarios::BallAvoidanceParams& p,
                                  std::uint64_t seed, int episodes, int threads,
                                  const scenarios::BallCameraParams& camera) {
  InRange("episodes", episodes, 1, 1000000);
  const std::vector<std::uint64_t> seeds = BallThrowSeeds(seed, kEvalStream, episodes);
  const BallPolicyResult r = RunBallPolicy(policy_name, p, seeds, threads, camera);
  const BallLevels l = MeasureBallLevels(p, seeds, threads);
  nlohmann::json j = r.ToJson();
  j["seed"] = seed;
  j["score"] = l.Score(r.mean_return);
  j.update(l.ToJson());
  return j;
}

BallTrainer::BallTrainer(std::uint64_t seed, const BallConfig& config, std::int64_t episodes)
    : seed_(seed), config_(config), episodes_(episodes), agent_(MakeAgent(config)),
      reducer_(std::make_unique<LocalReducer>()) {
  InRange("episodes", static_cast<double>(episodes), 0, 100'000'000);
  std::mt19937_64 rng(SeedFor(seed, kInitStream, 0));
  agent_->InitWeights(rng);
}

void BallTrainer::UseExecutor(Executor* executor) {
  exec_ = executor;
  if (executor) own_pool_.reset();
}

Executor& BallTrainer::Slots() const {
  if (!exec_) {
    if (!own_pool_) own_pool_ = std::make_unique<ThreadPool>(config_.training.threads);
    exec_ = own_pool_.get();
  }
  while (config_.training.curriculum_episodes > 0 && static_cast<int>(curriculum_envs_.size()) < exec_->slots())
    curriculum_envs_.push_back(std::make_unique<scenarios::BallAvoidance>(config_.curriculum));
  while (static_cast<int>(envs_.size()) < exec_->slots()) {
    envs_.push_back(std::make_unique<scenarios::BallAvoidance>(config_.scenario));
    workers_.push_back(agent_->MakeWorker(config_.training.decision_slots));
    encoders_.push_back(std::make_unique<BallInputEncoder>(config_.input, config_.scenario, config_.camera_policy));
    if (config_.training.imitation_episodes > 0) {  // the teacher's set-up (its dodge profiles) only when it teaches
      if (config_.training.imitation_teacher == "camera") {
        teachers_.push_back(std::make_unique<scenarios::CameraPolicy>(config_.scenario, config_.camera_policy));
      } else {
        scenarios::BallOracleParams teacher;
        teacher.margin_m = config_.training.imitation_margin_m;
        teachers_.push_back(std::make_unique<scenarios::OraclePolicy>(config_.scenario, teacher));
      }
    }
  }
  return *exec_;
}

void BallTrainer::EnsureGradients() {
  if (!grads_.empty()) return;
  for (int b = 0; b < config_.training.episodes_per_batch; ++b) grads_.push_back(agent_->MakeGradient());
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
  // This process's episodes of the batch (all of them without MPI),
  // balanced over the ranks by each throw's expected length (the ranks
  // then finish together); the process's task k runs episode mine_[k] with
  // gradient slot k.
  // With a shared counter (MPI ranks on one node) the ranks draw the
  // episodes instead, longest expected first (episode 0, whose flight is
  // the raster, on rank 0): a rank slowed by a busy core then runs fewer.
  rank_of_.assign(static_cast<std::size_t>(n), 0);
  const bool draw = reducer_->size() > 1 && reducer_->can_draw();
  if (reducer_->size() > 1) {
    costs_.resize(static_cast<std::size_t>(n));
    for (int e = 0; e < n; ++e) {
      const bool curriculum = first + e < tp.curriculum_episodes;
      costs_[static_cast<std::size_t>(e)] = scenarios::ExpectedEpisodeMs(
          curriculum ? config_.curriculum : config_.scenario,
          SeedFor(seed_, kTrainStream, static_cast<std::uint64_t>(first + e)));
    }
    if (!draw) rank_of_ = reducer_->AssignByCost(costs_);
  }
  EnsureGradients();
  const int n_actions = config_.agent == "snn" ? config_.snn.n_actions : 3;
  // One process: the batch's ordered sum runs as the episodes end, episode
  // k added to the total once 0..k-1 are (the same additions in the same
  // order as the reducer's, so the same bits), while its gradient is still
  // in cache; its storage then goes to the next episode to start (the most
  // recently freed first: on one thread every episode writes into the same
  // warm storage, which grows once, not 16 times).
  const bool streaming = !draw && reducer_->size() == 1;
  std::mutex sum_mu, free_mu;
  std::vector<int> free_grads, grad_of, ended;
  int next_sum = 0;
  if (streaming) {
    for (int b = n; b-- > 0;) free_grads.push_back(b);
    grad_of.assign(static_cast<std::size_t>(n), -1);
    ended.assign(static_cast<std::size_t>(n), 0);
    total_.Clear();
  }
  const auto run_episode = [&](int task, int worker) {
    int slot = task;
    if (streaming) {
      const std::lock_guard<std::mutex> lock(free_mu);
      slot = free_grads.back();
      free_grads.pop_back();
      grad_of[static_cast<std::size_t>(task)] = slot;
    }
    AgentGradient& g = grads_[static_cast<std::size_t>(slot)];
    g.Clear();
    const int episode = mine_[static_cast<std::size_t>(task)];
    const std::int64_t index = first + episode;
    const std::uint64_t s = SeedFor(seed_, kTrainStream, static_cast<std::uint64_t>(index));
    const bool curriculum = index < tp.curriculum_episodes;
    scenarios::BallAvoidance& env =
        curriculum ? *curriculum_envs_[static_cast<std::size_t>(worker)] : *envs_[static_cast<std::size_t>(worker)];
    // Imitation: the oracle labels every decision; it flies a share of the
    // throws (decided by the throw's seed: the same for any thread count).
    BallTeacher teacher;
    const bool imitation = index < tp.imitation_episodes;
    if (imitation) {
      const double u = static_cast<double>(index) / static_cast<double>(tp.imitation_episodes);
      const double share_oracle = tp.imitation_oracle_start + (tp.imitation_oracle_end - tp.imitation_oracle_start) * u;
      std::mt19937_64 coin(Mix64(s ^ kTeacherSalt));
      teacher.oracle = teachers_[static_cast<std::size_t>(worker)].get();
      teacher.flies = std::uniform_real_distribution<double>(0.0, 1.0)(coin) < share_oracle;
      teacher.learn = true;
      teacher.weight = tp.imitation_rate;
      teacher.temperature_ms = tp.imitation_temperature_ms;
      teacher.n_actions = n_actions;
      teacher.home_label = tp.imitation_home != 0;
      teacher.hover_weight = tp.imitation_hover_weight;
    }
    results_[static_cast<std::size_t>(episode)] =
        RunBallEpisode(*agent_, *workers_[static_cast<std::size_t>(worker)], *encoders_[static_cast<std::size_t>(worker)],
                       env, s, tp.discount_horizon_ms, tp.lambda, &g, want_raster && episode == 0 ? &raster : nullptr,
                       imitation ? &teacher : nullptr);
    if (streaming) {
      const std::lock_guard<std::mutex> lock(sum_mu);
      ended[static_cast<std::size_t>(task)] = 1;
      while (next_sum < n && ended[static_cast<std::size_t>(next_sum)]) {
        const int done = grad_of[static_cast<std::size_t>(next_sum)];
        total_.Add(grads_[static_cast<std::size_t>(done)]);
        {
          const std::lock_guard<std::mutex> free_lock(free_mu);
          free_grads.push_back(done);
        }
        ++next_sum;
      }
    }
  };
  std::vector<const AgentGradient*> parts;
  if (draw) {
    RunDrawn(n, run_episode, parts);
  } else {
    mine_ = reducer_->MineOf(rank_of_);
    Slots().Run(static_cast<int>(mine_.size()), run_episode);
    for (std::size_t i = 0; i < mine_.size(); ++i) parts.push_back(&grads_[i]);
  }
  if (streaming) {
    if (next_sum != n) throw std::logic_error("BallTrainer::Advance: an episode's gradient was not summed");
  } else {
    reducer_->Reduce(parts, rank_of_, total_);
  }
  GatherResults(rank_of_, results_);
  double scale = std::pow(tp.rate_end_scale, progress) / n;
  const double norm = std::sqrt(total_.SquaredNorm()) * scale;
  if (agent_->max_grad_norm() > 0 && norm > agent_->max_grad_norm()) scale *= agent_->max_grad_norm() / norm;
  agent_->Apply(total_, scale);
  episodes_done_ += n;
  ++batches_;

  const BallEvaluation train = Aggregate(results_, results_.size());
  double hidden = 0, value = 0, hits = 0, sq_error = 0;
  int decisions = 0;
  for (const BallEpisodeResult& r : results_) {
    hidden += r.hidden_active_sum;
    value += r.value_sum;
    sq_error += r.value_sq_error_sum;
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
  double validation = -1, validation_return = 0, validation_score = 0, validation_agreement = -1,
         validation_agreement_move = -1;
  bool validated = false;
  if (tp.validate_every > 0 && (batches_ % tp.validate_every == 0 || episodes_done_ >= episodes_)) {
    const BallEvaluation v = EvaluateStream(seed_, kValidationStream, tp.validation_episodes, tp.imitation_episodes > 0);
    validation_agreement = v.teacher_agreement;
    validation_agreement_move = v.teacher_agreement_move;
    validated = true;
    validation = v.success_rate;
    sink.Publish({"episode_record", RecordBallEpisode(*agent_, config_.scenario, config_.input, SeedFor(seed_, kValidationStream, 0), {},
                                                            config_.camera_policy)});
    validation_return = v.mean_return;
    // The latest of the best return (a hit cancels an episode's reward, so
    // it weighs success and staying near the start): ties go to the later
    // weights, so early stopping only guards against a late collapse.
    const double score = v.mean_return;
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
  // Validation (early stopping) is part of training; the learning-curve
  // evaluation and the reference levels (oracle, blind-best) are not.
  wall_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t_validate).count();
  const bool levels = validated && tp.reference_levels;
  if (levels) validation_score = ValidationLevels().Score(validation_return);
  nlohmann::json row = {{"batch", batches_},
                        {"episodes", episodes_done_},
                        {"return", train.mean_return},
                        {"success_rate", train.success_rate},
                        {"hit_rate", hits / n},
                        {"mean_decision_ms", train.mean_decision_ms},
                        {"decisions_per_episode", train.decisions_per_episode},
                        {"hidden_active", decisions ? hidden / decisions : 0.0},
                        {"mean_value", decisions ? value / decisions : 0.0},
                        {"value_rmse", decisions ? std::sqrt(sq_error / decisions) : 0.0},
                        {"return_threatening", train.mean_return_threatening},
                        {"return_harmless", train.mean_return_harmless},
                        {"final_distance_m", train.mean_final_distance_m},
                        {"update_norm", norm},
                        {"eval_success_rate", eval_success},
                        {"eval_mean_decision_ms", eval_ms},
                        {"validation_success_rate", validation},
                        {"validation_return", validated ? nlohmann::json(validation_return) : nlohmann::json(nullptr)},
                        {"validation_score", levels ? nlohmann::json(validation_score) : nlohmann::json(nullptr)},
                        {"oracle_return", levels ? nlohmann::json(ValidationLevels().oracle_return) : nlohmann::json(nullptr)},
                        {"blind_best_return",
                         levels ? nlohmann::json(ValidationLevels().blind_best_return) : nlohmann::json(nullptr)},
                        {"best_batch", best_batch_},
                        {"train_agreement", train.teacher_agreement >= 0 ? nlohmann::json(train.teacher_agreement)
                                                                         : nlohmann::json(nullptr)},
                        {"validation_agreement",
                         validation_agreement >= 0 ? nlohmann::json(validation_agreement) : nlohmann::json(nullptr)},
                        {"train_agreement_move", train.teacher_agreement_move >= 0
                                                     ? nlohmann::json(train.teacher_agreement_move)
                                                     : nlohmann::json(nullptr)},
                        {"validation_agreement_move", validation_agreement_move >= 0
                                                          ? nlohmann::json(validation_agreement_move)
                                                          : nlohmann::json(nullptr)},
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

BallEvaluation BallTrainer::EvaluateStream(std::uint64_t seed, std::uint64_t stream, int episodes,
                                           bool with_teacher) const {
  std::vector<BallEpisodeResult> results(static_cast<std::size_t>(episodes));
  const Share share = reducer_->ShareOf(episodes);
  const std::vector<int> rank_of = reducer_->RanksOfShares(episodes);
  const int n_actions = config_.agent == "snn" ? config_.snn.n_actions : 3;
  Slots().Run(share.size(), [&](int task, int worker) {
    const int episode = share.begin + task;
    const std::uint64_t s = SeedFor(seed, stream, static_cast<std::uint64_t>(episode));
    BallTeacher teacher;
    if (with_teacher) teacher.oracle = teachers_.at(static_cast<std::size_t>(worker)).get();
    teacher.n_actions = n_actions;
    teacher.home_label = config_.training.imitation_home != 0;
    results[static_cast<std::size_t>(episode)] =
        RunBallEpisode(*agent_, *workers_[static_cast<std::size_t>(worker)], *encoders_[static_cast<std::size_t>(worker)],
                       *envs_[static_cast<std::size_t>(worker)], s, config_.training.discount_horizon_ms,
                       config_.training.lambda, nullptr, nullptr, with_teacher ? &teacher : nullptr);
  });
  GatherResults(rank_of, results);
  return Aggregate(results, results.size());
}

void BallTrainer::RunDrawn(int n, const std::function<void(int task, int worker)>& run_episode,
                           std::vector<const AgentGradient*>& parts) {
  // The drawing order: every episode but 0 by expected length, longest
  // first (the same on every rank: the costs are exact functions of the
  // throws' seeds).
  order_.clear();
  for (int e = 1; e < n; ++e) order_.push_back(e);
  std::stable_sort(order_.begin(), order_.end(), [&](int a, int b) {
    return costs_[static_cast<std::size_t>(a)] > costs_[static_cast<std::size_t>(b)];
  });
  mine_.assign(static_cast<std::size_t>(n), -1);
  std::atomic<int> slots{0};
  std::atomic<bool> first_taken{reducer_->rank() != 0};
  std::atomic<std::int64_t> draws{0};
  const int workers = Slots().slots();
  Slots().Run(workers, [&](int, int worker) {
    for (;;) {
      int episode = -1;
      if (!first_taken.exchange(true)) {
        episode = 0;
      } else {
        const std::int64_t k = reducer_->Draw();
        draws.fetch_add(1);
        if (k < 0 || k >= static_cast<std::int64_t>(order_.size())) return;
        episode = order_[static_cast<std::size_t>(k)];
      }
      const int task = slots.fetch_add(1);
      mine_[static_cast<std::size_t>(task)] = episode;
      run_episode(task, worker);
    }
  });
  mine_.resize(static_cast<std::size_t>(slots.load()));
  // Every rank's episodes (and draws), so that every rank knows who ran
  // which: the reduce and the results go by rank_of.
  std::string mine(sizeof(std::int64_t) + mine_.size() * sizeof(std::int32_t), '\0');
  const std::int64_t my_draws = draws.load();
  std::memcpy(mine.data(), &my_draws, sizeof my_draws);
  for (std::size_t k = 0; k < mine_.size(); ++k) {
    const auto e = static_cast<std::int32_t>(mine_[k]);
    std::memcpy(mine.data() + sizeof my_draws + k * sizeof e, &e, sizeof e);
  }
  const std::vector<std::string> all = reducer_->AllGather({std::move(mine)});
  if (all.size() != static_cast<std::size_t>(reducer_->size()))
    throw std::runtime_error("ball: drawn episodes from " + std::to_string(all.size()) + " ranks, expected " +
                             std::to_string(reducer_->size()));
  rank_of_.assign(static_cast<std::size_t>(n), -1);
  std::int64_t total_draws = 0;
  for (std::size_t r = 0; r < all.size(); ++r) {
    const std::string& b = all[r];
    if (b.size() < sizeof(std::int64_t) || (b.size() - sizeof(std::int64_t)) % sizeof(std::int32_t) != 0)
      throw std::runtime_error("ball: a malformed list of drawn episodes from rank " + std::to_string(r));
    std::int64_t d = 0;
    std::memcpy(&d, b.data(), sizeof d);
    total_draws += d;
    for (std::size_t at = sizeof d; at < b.size(); at += sizeof(std::int32_t)) {
      std::int32_t e = 0;
      std::memcpy(&e, b.data() + at, sizeof e);
      if (e < 0 || e >= n || rank_of_[static_cast<std::size_t>(e)] != -1)
        throw std::runtime_error("ball: episode " + std::to_string(e) + " drawn twice or out of range");
      rank_of_[static_cast<std::size_t>(e)] = static_cast<int>(r);
    }
  }
  for (int e = 0; e < n; ++e)
    if (rank_of_[static_cast<std::size_t>(e)] < 0) throw std::runtime_error("ball: episode " + std::to_string(e) + " drawn by no rank");
  reducer_->EndRound(total_draws);
  // The reduce takes this rank's gradients in episode order.
  std::vector<int> slot_of(static_cast<std::size_t>(n), -1);
  for (std::size_t k = 0; k < mine_.size(); ++k) slot_of[static_cast<std::size_t>(mine_[k])] = static_cast<int>(k);
  std::sort(mine_.begin(), mine_.end());
  for (const int e : mine_) parts.push_back(&grads_[static_cast<std::size_t>(slot_of[static_cast<std::size_t>(e)])]);
}

// Over MPI, every rank receives every episode's result of the batch (the
// metrics row and the validation score are then the same on every rank).
void BallTrainer::GatherResults(std::span<const int> rank_of, std::vector<BallEpisodeResult>& results) const {
  if (reducer_->size() == 1) return;
  std::vector<std::string> local;
  for (const int e : reducer_->MineOf(rank_of)) local.push_back(EncodeResult(results[static_cast<std::size_t>(e)]));
  const std::vector<std::string> all = reducer_->AllGather(std::move(local));
  if (all.size() != results.size() || rank_of.size() != results.size())
    throw std::runtime_error("ball: gathered " + std::to_string(all.size()) + " episode results, expected " +
                             std::to_string(results.size()));
  // `all` is every rank's episodes in rank order, each rank's in index
  // order: rank r's k-th record is its k-th episode.
  std::vector<std::size_t> start(static_cast<std::size_t>(reducer_->size()) + 1, 0);
  for (const int r : rank_of) ++start[static_cast<std::size_t>(r) + 1];
  for (std::size_t r = 1; r < start.size(); ++r) start[r] += start[r - 1];
  for (std::size_t e = 0; e < results.size(); ++e) results[e] = DecodeResult(all[start[static_cast<std::size_t>(rank_of[e])]++]);
}

// Over MPI the reference episodes are split across the ranks like the
// agent's (each rank flies its share, all receive every episode): the
// levels cost 1 / ranks of them on each rank, not all of them on every rank.
namespace {

BallLevels MeasureLevels(const BallConfig& c, std::span<const std::uint64_t> seeds, GradientReducer& reducer) {
  const int threads = c.training.threads;
  if (reducer.size() == 1) return MeasureBallLevels(c.scenario, seeds, threads);
  return LevelsOf(RunBallPolicySplit("oracle", c.scenario, seeds, threads, reducer),
                  RunBallPolicySplit("blind-best", c.scenario, seeds, threads, reducer));
}

}  // namespace

const BallLevels& BallTrainer::ValidationLevels() const {
  if (!validation_levels_)
    validation_levels_ =
        MeasureLevels(config_, BallThrowSeeds(seed_, kValidationStream, config_.training.validation_episodes), *reducer_);
  return *validation_levels_;
}

const BallLevels& BallTrainer::EvaluationLevels(std::uint64_t seed, int episodes) const {
  auto& l = eval_levels_[{seed, episodes}];
  if (!l) l = MeasureLevels(config_, BallThrowSeeds(seed, kEvalStream, episodes), *reducer_);
  return *l;
}

nlohmann::json BallTrainer::Scored(const BallEvaluation& e, std::uint64_t seed) const {
  nlohmann::json j = e.ToJson();
  const BallLevels& l = EvaluationLevels(seed, e.episodes);
  j["score"] = l.Score(e.mean_return);
  j.update(l.ToJson());
  return j;
}

nlohmann::json BallTrainer::Summary() const {
  // With imitation the oracle also labels the evaluation's decisions (teacher_agreement).
  const BallEvaluation e =
      EvaluateStream(seed_, kEvalStream, config_.training.eval_episodes, config_.training.imitation_episodes > 0);
  nlohmann::json s = Scored(e, seed_);
  s["scenario"] = "ball";
  s["agent"] = config_.agent;
  s["seed"] = seed_;
  s["eval_episodes"] = e.episodes;
  s["episodes"] = episodes_done_;
  s["threads"] = exec_ ? exec_->slots() : config_.training.threads;
  s["wall_s"] = wall_s_;
  s["best_batch"] = best_batch_;
  return s;
}

nlohmann::json BallTrainer::Evaluate(std::uint64_t seed) const {
  const BallEvaluation e = EvaluateAgent(seed, config_.training.eval_episodes);
  nlohmann::json j = Scored(e, seed);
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

// A checkpoint holds what resuming needs and no more: magic, then three
// length-prefixed parts (8-byte little-endian lengths): the counters as a
// small JSON object, the current weights and the best weights (empty unless
// keep_best found some) as float32 safetensors. The first format wrote the
// weights as JSON text, twice, about 20 bytes a float: 63.5 MB for what is
// 6 MB of floats; LoadCheckpoint still reads it.
namespace {

constexpr std::string_view kCheckpointMagic = "SFBALL02";

void PutPart(std::string& out, std::string_view part) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((part.size() >> (8 * i)) & 0xffu));
  out += part;
}

std::string_view TakePart(std::string_view& in) {
  if (in.size() < 8) throw std::invalid_argument("checkpoint: truncated ball checkpoint");
  std::uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= std::uint64_t{static_cast<unsigned char>(in[static_cast<std::size_t>(i)])} << (8 * i);
  in.remove_prefix(8);
  if (n > in.size()) throw std::invalid_argument("checkpoint: truncated ball checkpoint");
  const std::string_view part = in.substr(0, static_cast<std::size_t>(n));
  in.remove_prefix(static_cast<std::size_t>(n));
  return part;
}

}  // namespace

std::string BallTrainer::SaveCheckpoint() const {
  const nlohmann::json counters = {{"episodes_done", episodes_done_}, {"batches", batches_}, {"wall_s", wall_s_},
                                   {"best_batch", best_batch_}, {"best_score", best_score_}};
  WeightsExport current;
  current.tensors = agent_->Tensors();
  std::string out(kCheckpointMagic);
  PutPart(out, counters.dump());
  PutPart(out, WriteSafetensors(current));
  WeightsExport best;
  best.tensors = best_;
  PutPart(out, best_.empty() ? std::string() : WriteSafetensors(best));
  return out;
}

void BallTrainer::LoadCheckpoint(std::string_view bytes) {
  if (!bytes.empty() && bytes.front() == '{') return LoadJsonCheckpoint(bytes);
  if (!bytes.starts_with(kCheckpointMagic)) throw std::invalid_argument("checkpoint: not a ball checkpoint");
  std::string_view in = bytes.substr(kCheckpointMagic.size());
  const nlohmann::json j = nlohmann::json::parse(TakePart(in), nullptr, false);
  if (!j.is_object() || !j.contains("episodes_done") || !j["episodes_done"].is_number_integer())
    throw std::invalid_argument("checkpoint: not a ball checkpoint");
  const WeightsExport current = ReadSafetensors(TakePart(in));
  const std::string_view best = TakePart(in);
  ImportWeights(current);
  episodes_done_ = j["episodes_done"].get<std::int64_t>();
  batches_ = j.value("batches", std::int64_t{0});
  wall_s_ = j.value("wall_s", 0.0);
  best_batch_ = j.value("best_batch", std::int64_t{0});
  best_score_ = j.value("best_score", -1e300);
  best_.clear();
  if (!best.empty()) best_ = ReadSafetensors(best).tensors;
}

void BallTrainer::LoadJsonCheckpoint(std::string_view bytes) {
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
