#include "server/engine/window_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "physics/png.h"
#include "server/engine/config_json.h"
#include "server/engine/seeding.h"
#include "server/engine/weights_json.h"
#include "snn/param_checks.h"

namespace spikefly::engine {
namespace {

constexpr std::uint64_t kInitStream = 1;
constexpr std::uint64_t kEvalStream = 2;
constexpr std::uint64_t kTrainStream = 3;
constexpr std::uint64_t kExploreStream = 4;
constexpr int kMoves = 4;
constexpr int kCells = 25;
constexpr const char* kWeightsName = "output.weight";

class NullSink final : public EventSink {
 public:
  void Publish(Event) override {}
};

GridworldConfig CentreGridworld(const nlohmann::json& overrides) {
  nlohmann::json o = overrides.is_null() ? nlohmann::json::object() : overrides;
  if (!o.is_object()) throw ConfigError("gridworld", "must be a JSON object");
  o["gridworld"]["dest_row"] = 2;
  o["gridworld"]["dest_col"] = 2;
  GridworldConfig c;
  WithinField("gridworld", [&] { c = GridworldConfigFromJson(o); });
  return c;
}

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

int Greedy(const std::vector<double>& policy) {
  int best = -1;
  for (std::size_t a = 0; a < policy.size(); ++a)
    if (policy[a] > 0.0 && (best < 0 || policy[a] > policy[static_cast<std::size_t>(best)])) best = static_cast<int>(a);
  return best;
}

// The input neurons driven by an observation (see WindowTrainingParams::input_code).
int Encode(const scenarios::WindowObservation& obs, const WindowTrainingParams& tp, bool gridworld, int* out) {
  if (!obs.window_seen) {
    if (gridworld) return 0;
    out[0] = kCells;
    return 1;
  }
  int n = 0;
  out[n++] = obs.state.index();
  if (gridworld || tp.input_code == 0) return n;
  // Where the window sits inside its cell (offsets from the nearest cell centre).
  const double fx = obs.offset_cells.x() - std::round(obs.offset_cells.x());
  const double fy = obs.offset_cells.y() - std::round(obs.offset_cells.y());
  const double th = tp.offset_threshold_cells;
  if (fx > th) out[n++] = kCells + 1;
  if (fx < -th) out[n++] = kCells + 2;
  if (fy > th) out[n++] = kCells + 3;
  if (fy < -th) out[n++] = kCells + 4;
  if (obs.confidence < tp.low_confidence) out[n++] = kCells + 5;
  return n;
}

nlohmann::json RasterOf(const snn::ActorCritic& net, const snn::NetworkState& st) {
  nlohmann::json spikes = nlohmann::json::array();
  for (const snn::Spike& sp : st.input.spikes) spikes.push_back({0, sp.neuron, sp.time_ms});
  for (const snn::Spike& sp : st.layers[0].spikes) spikes.push_back({1, sp.neuron, sp.time_ms});
  return {{"layers", {"input", "output"}},
          {"layer_sizes", {net.n_inputs(), net.params().n_critic + net.n_actions()}},
          {"critic_neurons", net.params().n_critic},
          {"window_ms", net.model().params().window_ms},
          {"spikes", spikes}};
}

nlohmann::json DecisionJson(const scenarios::WindowObservation& obs, const scenarios::WindowInfo& info,
                            const char* action, bool with_camera) {
  nlohmann::json d = {{"t_ms", info.time_ms},
                      {"state", obs.window_seen ? nlohmann::json{obs.state.row, obs.state.col} : nlohmann::json()},
                      {"true_state", {info.true_state.row, info.true_state.col}},
                      {"action", action},
                      {"confidence", obs.confidence}};
  if (with_camera) {
    d["camera"] = {{"width", obs.image.cols},
                   {"height", obs.image.rows},
                   {"png_base64", physics::Base64(physics::EncodePng(obs.image))}};
    if (obs.sighting) {
      nlohmann::json c = nlohmann::json::array();
      for (const Eigen::Vector2d& p : obs.sighting->corners_px) c.push_back({p.x(), p.y()});
      d["detected"] = c;
    } else {
      d["detected"] = nullptr;
    }
  }
  return d;
}

// The flight agent: the gridworld actor's parameters with the flight's prior.
snn::ActorCriticParams FlightAgent(const WindowConfig& c) {
  snn::ActorCriticParams p = c.gridworld.agent;
  p.uniform_prior = c.training.uniform_prior;
  return p;
}

}  // namespace

void Validate(const WindowTrainingParams& p) {
  using snn::check::Reject;
  if (p.episodes_per_batch < 1 || p.episodes_per_batch > 4096)
    Reject("episodes_per_batch", p.episodes_per_batch, "must be in [1, 4096]");
  if (p.threads < 1 || p.threads > 256) Reject("threads", p.threads, "must be in [1, 256]");
  if (p.input_code != 0 && p.input_code != 1) Reject("input_code", p.input_code, "must be 0 or 1");
  if (!(p.offset_threshold_cells > 0 && p.offset_threshold_cells < 0.5))
    Reject("offset_threshold_cells", p.offset_threshold_cells, "must be in (0, 0.5)");
  if (!(p.low_confidence >= 0 && p.low_confidence <= 1)) Reject("low_confidence", p.low_confidence, "must be in [0, 1]");
  if (p.init_gridworld != 0 && p.init_gridworld != 1) Reject("init_gridworld", p.init_gridworld, "must be 0 or 1");
  if (p.gridworld_sweeps < 0 || p.gridworld_sweeps > 10'000'000)
    Reject("gridworld_sweeps", p.gridworld_sweeps, "must be in [0, 10000000]");
  if (!(p.rate_end_scale > 0 && p.rate_end_scale <= 1)) Reject("rate_end_scale", p.rate_end_scale, "must be in (0, 1]");
  if (!(p.policy_temperature_ms > 0 && p.policy_temperature_ms < 1e6))
    Reject("policy_temperature_ms", p.policy_temperature_ms, "must be in (0, 1e6)");
  if (!(p.temperature_start_ms >= 0 && p.temperature_start_ms < 1e6))
    Reject("temperature_start_ms", p.temperature_start_ms, "must be in [0, 1e6)");
  if (!(p.uniform_prior >= 0 && p.uniform_prior < 10)) Reject("uniform_prior", p.uniform_prior, "must be in [0, 10)");
  if (!(p.update_scale > 0 && p.update_scale < 1e3)) Reject("update_scale", p.update_scale, "must be in (0, 1000)");
  if (!(p.max_update_norm >= 0 && p.max_update_norm < 1e6)) Reject("max_update_norm", p.max_update_norm, "must be in [0, 1e6)");
  if (p.raster_every < 0) Reject("raster_every", p.raster_every, "must be >= 0");
  if (p.eval_every < 0) Reject("eval_every", p.eval_every, "must be >= 0");
}

int WindowInputs(int input_code) { return input_code == 0 ? kCells + 1 : kCells + 6; }

std::int64_t WindowDefaultEpisodes() { return 1600; }

nlohmann::json ToJson(const WindowConfig& c) {
  nlohmann::json scenario = nlohmann::json::object();
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { scenario[name] = ToJson(group); });
  return {{"gridworld", ToJson(c.gridworld)},
          {"scenario", scenario},
          {"training", ToJson(c.training)},
          {"scripted", ToJson(c.scripted)},
          {"placements", c.placements}};
}

WindowConfig WindowConfigFromJson(const nlohmann::json& overrides) {
  if (!overrides.is_null() && !overrides.is_object()) throw ConfigError("", "must be a JSON object");
  WindowConfig c;
  c.gridworld = CentreGridworld(overrides.is_object() && overrides.contains("gridworld") ? overrides["gridworld"]
                                                                                         : nlohmann::json::object());
  for (const auto& [key, value] : overrides.items()) {
    if (key == "gridworld") continue;
    if (key == "placements") {
      if (!value.is_number_integer() || (value.is_number_unsigned() && value.get<std::uint64_t>() > 1000000) ||
          value.get<std::int64_t>() < 1 || value.get<std::int64_t>() > 1000000)
        throw ConfigError("placements", "must be an integer in [1, 1000000] (got " + value.dump() + ")");
      c.placements = value.get<int>();
    } else if (key == "training") {
      UpdateFromJson(value, c.training, "training");
    } else if (key == "scripted") {
      UpdateFromJson(value, c.scripted, "scripted");
    } else if (key == "scenario") {
      if (!value.is_object()) throw ConfigError("scenario", "must be a JSON object of groups");
      // "clean": true starts from the paper's clean task instead of the default one.
      if (value.contains("clean")) {
        if (!value["clean"].is_boolean()) throw ConfigError("scenario.clean", "must be true or false");
        if (value["clean"].get<bool>()) c.scenario = scenarios::CleanWindowTask();
      }
      for (const auto& item : value.items()) {
        // Named, not bound: clang 14 cannot capture structured bindings in a lambda.
        const std::string& group = item.key();
        const auto& fields = item.value();
        if (group == "clean") continue;
        bool found = false;
        VisitGroups(c.scenario, [&](const char* name, auto& sub) {
          if (group != name) return;
          found = true;
          UpdateFromJson(fields, sub, std::string("scenario.") + name);
        });
        if (!found)
          throw ConfigError("scenario." + group,
                            "unknown group (known: clean, world, uav, wall, camera, perception, wind, sensor, episode)");
      }
    } else {
      throw ConfigError(key, "unknown section (known: gridworld, scenario, training, scripted, placements)");
    }
  }
  ValidateAs(c.training, "training");
  ValidateAs(c.scripted, "scripted");
  WithinField("scenario", [&] { scenarios::Validate(c.scenario); });
  return c;
}

nlohmann::json WindowEvaluation::ToJson() const {
  return {{"episodes", episodes},
          {"success_rate", success_rate},
          {"contact_rate", contact_rate},
          {"lost_rate", lost_rate},
          {"moves_ratio", moves_ratio},
          {"mean_moves", mean_moves},
          {"mean_optimal_moves", mean_optimal_moves},
          {"perception_error_rate", perception_error_rate},
          {"mean_return", mean_return},
          {"mean_duration_ms", mean_duration_ms},
          {"mean_decision_ms", mean_decision_ms}};
}

WindowEvaluation Aggregate(std::span<const WindowFlight> flights) {
  WindowEvaluation e;
  e.episodes = static_cast<int>(flights.size());
  if (flights.empty()) return e;
  double moves = 0, optimal = 0, looks = 0, errors = 0, decisions = 0, decision_ms = 0;
  for (const WindowFlight& f : flights) {
    e.success_rate += f.success;
    e.contact_rate += f.contact;
    e.lost_rate += f.lost;
    moves += f.moves;
    optimal += f.optimal_moves;
    looks += f.looks;
    errors += f.perception_errors;
    decisions += f.decisions;
    decision_ms += f.decision_ms_sum;
    e.mean_return += f.episode_return;
    e.mean_duration_ms += f.duration_ms;
  }
  const double n = static_cast<double>(flights.size());
  e.success_rate /= n;
  e.contact_rate /= n;
  e.lost_rate /= n;
  e.mean_moves = moves / n;
  e.mean_optimal_moves = optimal / n;
  // Over all flights: moves flown per optimal move (from the true start cell).
  e.moves_ratio = optimal > 0 ? moves / optimal : 0.0;
  e.perception_error_rate = looks > 0 ? errors / looks : 0.0;
  e.mean_return /= n;
  e.mean_duration_ms /= n;
  e.mean_decision_ms = decisions > 0 ? decision_ms / decisions : 0.0;
  return e;
}

WindowTrainer::WindowTrainer(std::uint64_t seed, const WindowConfig& config, std::int64_t episodes)
    : seed_(seed),
      config_(config),
      episodes_(episodes),
      grid_(seed, config.gridworld,
            config.training.gridworld_sweeps > 0 ? config.training.gridworld_sweeps
                                                 : GridworldDefaultIterations(config.gridworld.method)),
      agent_(config.gridworld.lif, FlightAgent(config), WindowInputs(config.training.input_code), kMoves),
      pool_(config.training.threads),
      reducer_(std::make_unique<LocalReducer>()) {
  if (episodes < 0 || episodes > 100'000'000)
    throw std::invalid_argument("episodes: must be in [0, 100000000] (got " + std::to_string(episodes) + ")");
  const auto t0 = std::chrono::steady_clock::now();
  NullSink sink;
  while (!grid_.finished()) grid_.Advance(sink);
  grid_wall_s_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::mt19937_64 rng(SeedFor(seed, kInitStream, 0));
  agent_.InitWeights(rng);
  if (config.training.init_gridworld) InitFromGridworld();
  for (int w = 0; w < pool_.size(); ++w) {
    envs_.push_back(std::make_unique<scenarios::WindowCrossing>(config.scenario));
    states_.push_back({agent_.MakeState(), agent_.MakeState()});
  }
  const auto make_grad = [&] {
    AgentGradient g;
    g.blocks.push_back(snn::Weights::Zero(agent_.weights().rows(), agent_.weights().cols()));
    g.touched.assign(static_cast<std::size_t>(agent_.n_inputs()), 0);
    return g;
  };
  for (int b = 0; b < config.training.episodes_per_batch; ++b) grads_.push_back(make_grad());
  total_ = make_grad();
}

void WindowTrainer::InitFromGridworld() {
  // The 25 cell columns from the gridworld actor; the extra inputs start at
  // the lower clips (critic 0, every actor alike), so the transferred policy
  // is what the network does at first.
  snn::Weights w = agent_.weights();
  const snn::Weights& g = grid_.agent().weights();
  const auto& ap = agent_.params();
  w.leftCols(kCells) = g;
  for (int c = kCells; c < w.cols(); ++c) {
    w.col(c).head(ap.n_critic).setConstant(static_cast<snn::Scalar>(ap.critic_w_min));
    w.col(c).tail(kMoves).setConstant(static_cast<snn::Scalar>(ap.actor_w_min));
  }
  agent_.SetWeights(w);
}

nlohmann::json WindowTrainer::config() const {
  nlohmann::json c = ToJson(config_);
  c["seed"] = seed_;
  c["episodes"] = episodes_;
  return c;
}

WindowFlight WindowTrainer::Fly(WindowPilot pilot, int worker, std::uint64_t seed, std::mt19937_64* explore,
                                AgentGradient* g, WindowSample* sample) const {
  scenarios::WindowCrossing& env = *envs_[static_cast<std::size_t>(worker)];
  env.set_record_trajectory(sample != nullptr);
  env.set_oracle(pilot == WindowPilot::kOracle);
  scenarios::WindowObservation obs = env.Reset(seed);
  scenarios::WindowInfo info = env.info();
  WindowFlight f;
  f.optimal_moves = info.optimal_moves;
  const bool gridworld = pilot == WindowPilot::kGridworld;
  const snn::ActorCritic* net = gridworld ? &grid_.agent() : &agent_;
  std::array<snn::NetworkState, 2> local;
  std::array<snn::NetworkState, 2>* st = &states_[static_cast<std::size_t>(worker)];
  if (gridworld) {
    local = {net->MakeState(), net->MakeState()};
    st = &local;
  }
  const double gamma = net->params().gamma;
  const WindowTrainingParams& tp = config_.training;
  // The decision awaiting its TD update (its state stays in (*st)[pending_slot]).
  struct Pending {
    bool live = false;
    int slot = 0;
    snn::Decision d;
    std::array<std::uint8_t, kMoves> allowed{};
    int action = 0;
    double reward = 0;
  } pending;
  int slot = 0;
  std::vector<double> critic_deltas;
  const auto close = [&](double v_next) {
    if (!pending.live || !g) return;
    // One TD error of the mean value for every critic neuron (the flights' rule).
    critic_deltas.assign(static_cast<std::size_t>(net->params().n_critic),
                         pending.reward + gamma * v_next - pending.d.value);
    net->AccumulateUpdate((*st)[static_cast<std::size_t>(pending.slot)], pending.d, pending.allowed, pending.action,
                          critic_deltas, g->blocks);
    pending.live = false;
  };
  scenarios::WindowStep step;
  bool ended = false;
  int relooks = 0;
  while (!ended) {
    ++f.looks;
    if (!obs.window_seen || !(obs.state == info.true_state)) ++f.perception_errors;
    const bool centred = obs.window_seen && obs.state == physics::GridState{2, 2};
    const char* action_name = "forward";
    if (pilot == WindowPilot::kScripted) {
      if (!obs.window_seen) {
        if (relooks >= config_.scripted.relooks) {
          f.lost = true;
          break;
        }
        ++relooks;
        action_name = "look again";
        step = env.StepOffset(Eigen::Vector2d::Zero());
        if (sample) sample->decisions.push_back(DecisionJson(obs, info, action_name, true));
        f.episode_return += step.reward;
        ended = step.terminated || step.truncated;
        obs = step.observation;
        info = step.info;
        continue;
      }
      const bool forward = centred && std::abs(obs.offset_cells.x()) <= config_.scripted.centred_cells &&
                           std::abs(obs.offset_cells.y()) <= config_.scripted.centred_cells;
      if (!forward) action_name = "offset";
      step = scenarios::ScriptedWindowStep(config_.scripted, obs, env);
    } else if (pilot == WindowPilot::kOracle) {
      const scenarios::WindowAction a = scenarios::OracleWindowAction(info);
      action_name = scenarios::WindowActionName(a);
      if (!info.allowed[static_cast<std::size_t>(a)]) {
        f.truncated = true;  // the oracle's move is off the altitude limits
        break;
      }
      step = env.Step(a);
    } else if (centred) {
      step = env.Step(scenarios::WindowAction::kForward);
      if (pending.live) pending.reward += step.reward;
    } else {
      if (!obs.window_seen && gridworld) {
        f.lost = true;
        break;
      }
      int inputs[8];
      const int n_in = Encode(obs, tp, gridworld, inputs);
      std::array<std::uint8_t, kMoves> allowed{};
      bool any = false;
      for (int a = 0; a < kMoves; ++a) {
        allowed[static_cast<std::size_t>(a)] = info.allowed[static_cast<std::size_t>(a)] ? 1 : 0;
        any = any || allowed[static_cast<std::size_t>(a)];
      }
      if (!any) {
        f.truncated = true;
        break;
      }
      snn::NetworkState& s = (*st)[static_cast<std::size_t>(slot)];
      snn::Decision d = net->MakeDecision();
      net->Decide(s, std::span<const int>(inputs, static_cast<std::size_t>(n_in)), allowed, d);
      ++f.decisions;
      if (d.decision_step >= 0) f.decision_ms_sum += d.decision_step * net->model().params().dt_ms;
      close(d.value);
      int a = explore ? SampleAction(d.policy, *explore) : Greedy(d.policy);
      if (a < 0) a = 0;
      while (!allowed[static_cast<std::size_t>(a)]) a = (a + 1) % kMoves;
      if (sample && sample->raster.is_null()) sample->raster = RasterOf(*net, s);
      action_name = scenarios::WindowActionName(static_cast<scenarios::WindowAction>(a));
      if (sample) sample->decisions.push_back(DecisionJson(obs, info, action_name, true));
      step = env.Step(a);
      pending = {true, slot, std::move(d), allowed, a, step.reward};
      slot = 1 - slot;
    }
    if (sample && (pilot != WindowPilot::kSpiking && pilot != WindowPilot::kGridworld ? true : centred))
      sample->decisions.push_back(DecisionJson(obs, info, action_name, true));
    f.episode_return += step.reward;
    ended = step.terminated || step.truncated;
    obs = step.observation;
    info = step.info;
  }
  close(0.0);  // the end of a flight: crossed, touched, lost or out of moves (V = 0)
  info = env.info();
  f.success = info.success;
  f.contact = info.wall_contact;
  f.truncated = f.truncated || (!f.success && !f.contact && !f.lost);
  f.moves = info.moves;
  f.duration_ms = info.time_ms;
  if (sample) {
    for (const auto& p : env.trajectory()) sample->trajectory.push_back({p[0], p[1], p[2], p[3]});
    const Eigen::Vector3d c = physics::WindowCentreW(env.wall(), env.window_yz());
    sample->window = {{"center", {c.x(), c.y(), c.z()}},
                      {"side_m", env.wall().window_side_m},
                      {"wall_x_m", env.wall().distance_m - 0.5 * env.wall().thickness_m}};
  }
  return f;
}

nlohmann::json WindowTrainer::Advance(EventSink& sink) {
  const auto t0 = std::chrono::steady_clock::now();
  const WindowTrainingParams& tp = config_.training;
  const int n = static_cast<int>(std::min<std::int64_t>(tp.episodes_per_batch, episodes_ - episodes_done_));
  if (n <= 0) throw std::logic_error("WindowTrainer::Advance: the run is finished");
  const double progress = episodes_ > 1 ? static_cast<double>(episodes_done_) / static_cast<double>(episodes_) : 1.0;
  const double t_end = tp.policy_temperature_ms;
  const double temperature =
      tp.temperature_start_ms > 0 ? tp.temperature_start_ms * std::pow(t_end / tp.temperature_start_ms, progress) : t_end;
  agent_.SetSchedule(std::pow(tp.rate_end_scale, progress), temperature);
  results_.resize(static_cast<std::size_t>(n));
  const bool want_sample = tp.raster_every > 0 && batches_ % tp.raster_every == 0;
  WindowSample sample;
  const std::int64_t first = episodes_done_;
  pool_.Run(n, [&](int task, int worker) {
    AgentGradient& g = grads_[static_cast<std::size_t>(task)];
    g.Clear();
    std::fill(g.touched.begin(), g.touched.end(), 1);
    const auto index = static_cast<std::uint64_t>(first + task);
    std::mt19937_64 explore(SeedFor(seed_, kExploreStream, index));
    results_[static_cast<std::size_t>(task)] = Fly(WindowPilot::kSpiking, worker, SeedFor(seed_, kTrainStream, index),
                                                   &explore, &g, want_sample && task == 0 ? &sample : nullptr);
  });
  std::vector<const AgentGradient*> parts;
  for (int i = 0; i < n; ++i) parts.push_back(&grads_[static_cast<std::size_t>(i)]);
  reducer_->Reduce(parts, total_);
  const double scale = tp.update_scale * 16.0 / tp.episodes_per_batch;
  total_.blocks[0] *= static_cast<snn::Scalar>(scale);
  const double norm = std::sqrt(total_.SquaredNorm());
  if (tp.max_update_norm > 0 && norm > tp.max_update_norm)
    total_.blocks[0] *= static_cast<snn::Scalar>(tp.max_update_norm / norm);
  agent_.ApplyUpdate(total_.blocks);
  episodes_done_ += n;
  ++batches_;
  wall_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  const WindowEvaluation train = Aggregate(results_);
  for (const WindowFlight& f : results_) {
    nlohmann::json e = {{"episode", first + (&f - results_.data())},
                        {"success", f.success},
                        {"contact", f.contact},
                        {"moves", f.moves},
                        {"optimal_moves", f.optimal_moves},
                        {"return", f.episode_return},
                        {"duration_ms", f.duration_ms}};
    if (want_sample && &f == results_.data()) {
      e["trajectory"] = sample.trajectory;
      e["window"] = sample.window;
    }
    sink.Publish({"episode", e});
  }
  if (want_sample) {
    for (const nlohmann::json& d : sample.decisions) {
      nlohmann::json dd = d;
      dd["episode"] = first;
      sink.Publish({"decision", dd});
    }
    if (!sample.raster.is_null()) {
      sample.raster["batch"] = batches_;
      sample.raster["episode"] = first;
      if (!sample.decisions.empty()) sample.raster["frame"] = sample.decisions[0]["camera"];
      sink.Publish({"raster", sample.raster});
    }
  }
  double eval_success = -1;
  if (tp.eval_every > 0 && batches_ % tp.eval_every == 0) {
    const WindowEvaluation e = EvaluatePilot(WindowPilot::kSpiking, seed_, config_.placements);
    eval_success = e.success_rate;
    last_eval_ = e.ToJson();
  }
  nlohmann::json row = {{"batch", batches_},
                        {"episodes", episodes_done_},
                        {"return", train.mean_return},
                        {"success_rate", train.success_rate},
                        {"contact_rate", train.contact_rate},
                        {"lost_rate", train.lost_rate},
                        {"moves_ratio", train.moves_ratio},
                        {"mean_moves", train.mean_moves},
                        {"perception_error_rate", train.perception_error_rate},
                        {"mean_decision_ms", train.mean_decision_ms},
                        {"mean_duration_ms", train.mean_duration_ms},
                        {"update_norm", norm},
                        {"eval_success_rate", eval_success},
                        {"wall_s", wall_s_}};
  sink.Publish({"iteration", row});
  return row;
}

WindowEvaluation WindowTrainer::EvaluatePilot(WindowPilot pilot, std::uint64_t seed, int episodes) const {
  std::vector<WindowFlight> flights(static_cast<std::size_t>(episodes));
  pool_.Run(episodes, [&](int task, int worker) {
    flights[static_cast<std::size_t>(task)] =
        Fly(pilot, worker, SeedFor(seed, kEvalStream, static_cast<std::uint64_t>(task)), nullptr, nullptr, nullptr);
  });
  return Aggregate(flights);
}

nlohmann::json WindowTrainer::Evaluate(std::uint64_t seed) const {
  nlohmann::json j = EvaluatePilot(WindowPilot::kSpiking, seed, config_.placements).ToJson();
  j["scenario"] = "window";
  j["placements"] = config_.placements;
  j["input_code"] = config_.training.input_code;
  return j;
}

nlohmann::json WindowTrainer::EvaluateWithBaselines(std::uint64_t seed) const {
  nlohmann::json j = Evaluate(seed);
  j["baselines"] = {
      {"gridworld", EvaluatePilot(WindowPilot::kGridworld, seed, config_.placements).ToJson()},
      {"scripted", EvaluatePilot(WindowPilot::kScripted, seed, config_.placements).ToJson()},
      {"oracle", EvaluatePilot(WindowPilot::kOracle, seed, config_.placements).ToJson()}};
  return j;
}

nlohmann::json WindowTrainer::Summary() const {
  nlohmann::json s = Evaluate(seed_);
  s["seed"] = seed_;
  s["episodes"] = episodes_done_;
  s["init"] = config_.training.init_gridworld ? "gridworld" : "scratch";
  s["wall_s"] = wall_s_;
  s["gridworld_wall_s"] = grid_wall_s_;
  const nlohmann::json g = grid_.Summary();
  s["gridworld_sigma_v"] = g["sigma_v"];
  s["gridworld_optimal_states"] = g["optimal_states"];
  return s;
}

WeightsExport WindowTrainer::ExportWeights() const {
  WeightsExport w;
  const snn::Weights& m = agent_.weights();
  Tensor t{kWeightsName, {m.rows(), m.cols()}, {}};
  t.data.reserve(static_cast<std::size_t>(m.size()));
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) t.data.push_back(m(r, c));
  w.tensors.push_back(std::move(t));
  const GridworldConfig& gc = config_.gridworld;
  w.metadata = {{"format", "spikefly.weights.v1"},
                {"scenario", "window"},
                {"trained_on", "window flights"},
                {"method", gc.method},
                {"lif", ToJson(gc.lif)},
                {"agent", ToJson(gc.agent)},
                {"gridworld", ToJson(gc.gridworld)},
                {"window_training", ToJson(config_.training)},
                {"layers", {{{"name", kWeightsName}, {"shape", {m.rows(), m.cols()}},
                             {"inputs", config_.training.input_code == 0
                                            ? "25 perceived cells (row * 5 + col), then not-found"
                                            : "25 perceived cells, not-found, window right/left/below/above of the "
                                              "cell centre, low confidence"},
                             {"outputs", "rows [0, n_critic): critic; then moves up, down, left, right"}}}},
                {"decoding", {{"value", "min(1, exp(-(t - value_one_ms)/tau_v_ms)), mean over the critic rows"},
                              {"value_one_ms", agent_.params().value_one_ms},
                              {"policy_temperature_ms", agent_.temperature_ms()},
                              {"policy", "softmax of -t_a/T over allowed moves that fired"}}},
                {"config", ToJson(config_)},
                {"episodes", episodes_done_},
                {"seed", seed_}};
  return w;
}

void WindowTrainer::ImportWeights(const WeightsExport& w) {
  const std::string scenario = w.metadata.value("scenario", std::string("?"));
  if (scenario == "gridworld") {
    grid_.ImportWeights(w);
    if (config_.training.init_gridworld) InitFromGridworld();
    return;
  }
  if (scenario != "window")
    throw std::invalid_argument("init_weights: metadata.scenario must be gridworld or window (got " + scenario + ")");
  const Tensor& t = FindTensor(w, kWeightsName);
  const snn::Weights& cur = agent_.weights();
  if (t.shape.size() != 2 || t.shape[0] != cur.rows() || t.shape[1] != cur.cols()) {
    std::ostringstream msg;
    msg << "tensors." << kWeightsName << ".shape: expected [" << cur.rows() << ", " << cur.cols()
        << "] (training.input_code " << config_.training.input_code << ")";
    throw std::invalid_argument(msg.str());
  }
  snn::Weights m(cur.rows(), cur.cols());
  for (int r = 0; r < m.rows(); ++r)
    for (int c = 0; c < m.cols(); ++c) m(r, c) = t.data[static_cast<std::size_t>(r * m.cols() + c)];
  agent_.SetWeights(m);
}

std::string WindowTrainer::SaveCheckpoint() const {
  nlohmann::json j = {{"episodes_done", episodes_done_},
                      {"batches", batches_},
                      {"wall_s", wall_s_},
                      {"weights", WeightsToJson(ExportWeights())},
                      {"gridworld", grid_.SaveCheckpoint()}};
  return j.dump();
}

void WindowTrainer::LoadCheckpoint(std::string_view bytes) {
  const nlohmann::json j = nlohmann::json::parse(bytes, nullptr, false);
  if (j.is_discarded() || !j.contains("episodes_done") || !j.contains("weights") || !j.contains("gridworld"))
    throw std::invalid_argument("checkpoint: not a window checkpoint");
  grid_.LoadCheckpoint(j["gridworld"].get<std::string>());
  ImportWeights(WeightsFromJson(j["weights"]));
  episodes_done_ = j["episodes_done"].get<std::int64_t>();
  batches_ = j.value("batches", std::int64_t{0});
  wall_s_ = j.value("wall_s", 0.0);
}

}  // namespace spikefly::engine
