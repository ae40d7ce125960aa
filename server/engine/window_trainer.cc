#include "server/engine/window_trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string_view>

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
constexpr std::uint64_t kValidStream = 5;
constexpr int kMoves = 4;
constexpr int kDiagonals = 4;   // the flight agent's optional diagonal moves, after the grid moves
constexpr int kMaxActions = 9;
// Grid cells of each move (d_row, d_col): up, down, left, right, up-left, up-right, down-left, down-right.
constexpr int kMoveRow[kMoves + kDiagonals] = {-1, 1, 0, 0, -1, -1, 1, 1};
constexpr int kMoveCol[kMoves + kDiagonals] = {0, 0, -1, 1, -1, 1, -1, 1};
constexpr const char* kMoveName[kMoves + kDiagonals] = {"up",      "down",     "left",      "right",
                                                        "up-left", "up-right", "down-left", "down-right"};
int MoveActions(const WindowTrainingParams& p) { return kMoves + (p.diagonal_moves ? kDiagonals : 0); }
// The move with the given cell offsets (-1: none).
int MoveWith(int d_row, int d_col) {
  for (int a = 0; a < kMoves + kDiagonals; ++a)
    if (kMoveRow[a] == d_row && kMoveCol[a] == d_col) return a;
  return -1;
}
// A move reversed (up <-> down, left <-> right, up-left <-> down-right, ...); anything else is itself.
int Reversed(int a) { return a >= 0 && a < kMoves + kDiagonals ? MoveWith(-kMoveRow[a], -kMoveCol[a]) : a; }
// A move seen in the left-right mirror (left <-> right, up-left <-> up-right, ...); anything else is itself.
int Mirrored(int a) { return a >= 0 && a < kMoves + kDiagonals ? MoveWith(kMoveRow[a], -kMoveCol[a]) : a; }
constexpr int kCentreCell = 12;  // (2, 2)
constexpr int kCells = 25;
// Code 3: the window not found and never seen in this flight (nothing to dead-reckon from): one of
// kSearch neurons fires, the k-th after k such looks (the last one for k >= kSearch - 1).
constexpr int kSearch = 3;
// An input seen in the left-right mirror: cell (r, c) <-> (r, 4 - c); code 1's window right <-> left of the cell
// centre; the others are themselves.
int MirroredInput(int c, int input_code) {
  if (c < kCells) return (c / 5) * 5 + 4 - c % 5;
  if (input_code == 1 && (c == kCells + 1 || c == kCells + 2)) return c == kCells + 1 ? kCells + 2 : kCells + 1;
  return c;
}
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
// `remembered`: code 2's dead-reckoned cell (the last perceived cell moved by
// the moves flown since), nullptr when there is none.
// `misses`: code 3's count of looks so far without any sighting.
int Encode(const scenarios::WindowObservation& obs, const WindowTrainingParams& tp, bool gridworld,
           const physics::GridState* remembered, int misses, int* out) {
  if (!obs.window_seen) {
    if (gridworld) return 0;
    int n = 0;
    if (tp.input_code == 3 && !remembered) {
      out[n++] = kCells + 1 + std::min(misses, kSearch - 1);
      return n;
    }
    out[n++] = kCells;
    if (tp.input_code >= 2 && remembered) out[n++] = remembered->index();
    return n;
  }
  int n = 0;
  out[n++] = obs.state.index();
  if (gridworld || tp.input_code != 1) return n;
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

nlohmann::json RasterOf(const snn::ActorCritic& net, const snn::NetworkState& st, int moves) {
  nlohmann::json actions = nlohmann::json::array();
  for (int a = 0; a < net.n_actions(); ++a) actions.push_back(a < moves ? kMoveName[a] : "look again");
  nlohmann::json spikes = nlohmann::json::array();
  for (const snn::Spike& sp : st.input.spikes) spikes.push_back({0, sp.neuron, sp.time_ms});
  for (const snn::Spike& sp : st.layers[0].spikes) spikes.push_back({1, sp.neuron, sp.time_ms});
  return {{"layers", {"input", "output"}},
          {"layer_sizes", {net.n_inputs(), net.params().n_critic + net.n_actions()}},
          {"critic_neurons", net.params().n_critic},
          {"window_ms", net.model().params().window_ms},
          {"actions", actions},
          {"spikes", spikes}};
}

nlohmann::json DecisionJson(const scenarios::WindowObservation& obs, const scenarios::WindowInfo& info,
                            const char* action, bool with_camera) {
  nlohmann::json d = {{"t_ms", info.time_ms},
                      {"state", obs.window_seen ? nlohmann::json{obs.state.row, obs.state.col} : nlohmann::json()},
                      {"true_state", {info.true_state.row, info.true_state.col}},
                      {"action", action},
                      {"confidence", obs.confidence}};
  if (!with_camera) {  // a flight log: where perception put the window, and whether it was wholly in view
    d["offset_cells"] = {obs.offset_cells.x(), obs.offset_cells.y()};
    d["true_visible"] = info.true_visible;
    d["moves"] = info.moves;
  }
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
  p.recruit = c.training.recruit;
  p.alpha *= c.training.critic_rate_scale;
  p.learn_saturated = c.training.learn_saturated != 0;
  p.silent_actor_slope = c.training.silent_actor_slope;
  p.silent_critic_slope = c.training.silent_critic_slope;
  p.per_neuron_td = c.training.per_neuron_td != 0;
  return p;
}

}  // namespace

void Validate(const WindowTrainingParams& p) {
  using snn::check::Reject;
  if (p.episodes_per_batch < 1 || p.episodes_per_batch > 4096)
    Reject("episodes_per_batch", p.episodes_per_batch, "must be in [1, 4096]");
  if (p.threads < 1 || p.threads > 256) Reject("threads", p.threads, "must be in [1, 256]");
  if (p.input_code < 0 || p.input_code > 3) Reject("input_code", p.input_code, "must be 0, 1, 2 or 3");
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
  if (!(p.recruit >= 0 && p.recruit < 1)) Reject("recruit", p.recruit, "must be in [0, 1)");
  if (!(p.silent_actor_slope >= 0 && p.silent_actor_slope < 100))
    Reject("silent_actor_slope", p.silent_actor_slope, "must be in [0, 100)");
  if (!(p.silent_critic_slope >= 0 && p.silent_critic_slope < 100))
    Reject("silent_critic_slope", p.silent_critic_slope, "must be in [0, 100)");
  if (p.bootstrap_truncated != 0 && p.bootstrap_truncated != 1)
    Reject("bootstrap_truncated", p.bootstrap_truncated, "must be 0 or 1");
  if (p.per_neuron_td != 0 && p.per_neuron_td != 1) Reject("per_neuron_td", p.per_neuron_td, "must be 0 or 1");
  if (!(p.td_baseline_rate >= 0 && p.td_baseline_rate <= 1))
    Reject("td_baseline_rate", p.td_baseline_rate, "must be in [0, 1]");
  if (!(p.update_scale > 0 && p.update_scale < 1e3)) Reject("update_scale", p.update_scale, "must be in (0, 1000)");
  if (!(p.max_update_norm >= 0 && p.max_update_norm < 1e6)) Reject("max_update_norm", p.max_update_norm, "must be in [0, 1e6)");
  if (!(p.max_weight_step >= 0 && p.max_weight_step < 1e6))
    Reject("max_weight_step", p.max_weight_step, "must be in [0, 1e6)");
  if (!(p.critic_rate_scale > 0 && p.critic_rate_scale < 1e4))
    Reject("critic_rate_scale", p.critic_rate_scale, "must be in (0, 10000)");
  if (p.learn_saturated != 0 && p.learn_saturated != 1) Reject("learn_saturated", p.learn_saturated, "must be 0 or 1");
  if (p.look_action != 0 && p.look_action != 1) Reject("look_action", p.look_action, "must be 0 or 1");
  if (p.diagonal_moves != 0 && p.diagonal_moves != 1) Reject("diagonal_moves", p.diagonal_moves, "must be 0 or 1");
  if (p.centring_moves != 0 && p.centring_moves != 1) Reject("centring_moves", p.centring_moves, "must be 0 or 1");
  if (p.freeze_transferred != 0 && p.freeze_transferred != 1)
    Reject("freeze_transferred", p.freeze_transferred, "must be 0 or 1");
  if (p.forward_on_memory != 0 && p.forward_on_memory != 1)
    Reject("forward_on_memory", p.forward_on_memory, "must be 0 or 1");
  if (p.search_looks < 0 || p.search_looks > kSearch - 1)
    Reject("search_looks", p.search_looks, "must be in [0, 2]");
  if (p.search_move < -1 || p.search_move >= kMoves + kDiagonals)
    Reject("search_move", p.search_move, "must be in [-1, 7]");
  if (p.search_move >= kMoves && !p.diagonal_moves)
    Reject("search_move", p.search_move, "is a diagonal: needs diagonal_moves 1");
  if (p.search_move < 0 && !p.look_action) Reject("search_move", p.search_move, "-1 (look again) needs look_action 1");
  if (p.search_sweep != 0 && p.search_sweep != 1) Reject("search_sweep", p.search_sweep, "must be 0 or 1");
  if (p.search_give_up != 0 && p.search_give_up != 1) Reject("search_give_up", p.search_give_up, "must be 0 or 1");
  if (p.mirror_updates != 0 && p.mirror_updates != 1) Reject("mirror_updates", p.mirror_updates, "must be 0 or 1");
  if (p.raster_every < 0) Reject("raster_every", p.raster_every, "must be >= 0");
  if (p.eval_every < 0) Reject("eval_every", p.eval_every, "must be >= 0");
  if (p.validate_every < 0) Reject("validate_every", p.validate_every, "must be >= 0");
  if (p.validation_placements < 1 || p.validation_placements > 100000)
    Reject("validation_placements", p.validation_placements, "must be in [1, 100000]");
  if (p.keep_best != 0 && p.keep_best != 1) Reject("keep_best", p.keep_best, "must be 0 or 1");
}

int WindowInputs(int input_code) {
  return input_code == 1 ? kCells + 6 : input_code == 3 ? kCells + 1 + kSearch : kCells + 1;
}

int WindowActions(const WindowTrainingParams& p) { return MoveActions(p) + p.look_action; }

// 640: the third wave's 1600 flights drifted to more moves than 640; with the search inputs and keep-best the
// validation score is flat from 320 flights on and 1600 flights end with the same weights' results
// (docs/results.md, fourth wave).
std::int64_t WindowDefaultEpisodes() { return 640; }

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
          {"moves_ratio_all", moves_ratio_all},
          {"moves_ratio_diagonal", moves_ratio_diagonal},
          {"mean_optimal_moves_diagonal", mean_optimal_moves_diagonal},
          {"mean_moves", mean_moves},
          {"mean_moves_success", mean_moves_success},
          {"mean_progress_moves", mean_progress_moves},
          {"mean_wasted_relook", mean_wasted_relook},
          {"mean_wasted_not_found", mean_wasted_not_found},
          {"mean_wasted_wrong_state", mean_wasted_wrong_state},
          {"mean_wasted_flight", mean_wasted_flight},
          {"mean_optimal_moves", mean_optimal_moves},
          {"perception_error_rate", perception_error_rate},
          {"mean_return", mean_return},
          {"mean_duration_ms", mean_duration_ms},
          {"mean_duration_success_ms", mean_duration_success_ms},
          {"mean_decision_ms", mean_decision_ms},
          {"mean_reversals", mean_reversals},
          {"mean_not_found_decisions", mean_not_found_decisions},
          {"mean_relooks", mean_relooks},
          {"value_rmse", value_rmse},
          {"success_first_value", success_first_value},
          {"success_first_return", success_first_return},
          {"success_last_td", success_last_td},
          {"failure_first_value", failure_first_value},
          {"failure_first_return", failure_first_return},
          {"failure_last_td", failure_last_td}};
}

WindowEvaluation Aggregate(std::span<const WindowFlight> flights) {
  WindowEvaluation e;
  e.episodes = static_cast<int>(flights.size());
  if (flights.empty()) return e;
  double moves = 0, optimal = 0, looks = 0, errors = 0, decisions = 0, decision_ms = 0, closed = 0;
  double n_success = 0, n_failure = 0, success_moves = 0, success_optimal = 0, successes = 0,
         success_optimal_diagonal = 0;
  for (const WindowFlight& f : flights) {
    if (f.success) {
      ++successes;
      success_moves += f.moves;
      success_optimal += f.optimal_moves;
      success_optimal_diagonal += f.optimal_moves_diagonal;
      e.mean_duration_success_ms += f.duration_ms;
    }
    e.mean_optimal_moves_diagonal += f.optimal_moves_diagonal;
    e.mean_progress_moves += f.progress_moves;
    e.mean_wasted_relook += f.wasted_relook;
    e.mean_wasted_not_found += f.wasted_not_found;
    e.mean_wasted_wrong_state += f.wasted_wrong_state;
    e.mean_wasted_flight += f.wasted_flight;
    e.mean_reversals += f.reversals;
    e.mean_not_found_decisions += f.not_found_decisions;
    e.mean_relooks += f.relooks;
    e.value_rmse += f.value_error_sq;
    closed += f.decisions;
    if (f.decisions > 0) {
      (f.success ? n_success : n_failure) += 1;
      (f.success ? e.success_first_value : e.failure_first_value) += f.first_value;
      (f.success ? e.success_first_return : e.failure_first_return) += f.first_return;
      (f.success ? e.success_last_td : e.failure_last_td) += f.last_td;
    }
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
  // Moves flown per optimal move (from the true start cell): over the
  // successful flights, and over all flights.
  e.moves_ratio = success_optimal > 0 ? success_moves / success_optimal : 0.0;
  e.moves_ratio_all = optimal > 0 ? moves / optimal : 0.0;
  e.mean_moves_success = successes > 0 ? success_moves / successes : 0.0;
  e.mean_duration_success_ms = successes > 0 ? e.mean_duration_success_ms / successes : 0.0;
  e.moves_ratio_diagonal = success_optimal_diagonal > 0 ? success_moves / success_optimal_diagonal : 0.0;
  e.mean_optimal_moves_diagonal /= n;
  for (double* x : {&e.mean_progress_moves, &e.mean_wasted_relook, &e.mean_wasted_not_found,
                    &e.mean_wasted_wrong_state, &e.mean_wasted_flight})
    *x /= n;
  e.perception_error_rate = looks > 0 ? errors / looks : 0.0;
  e.mean_return /= n;
  e.mean_duration_ms /= n;
  e.mean_decision_ms = decisions > 0 ? decision_ms / decisions : 0.0;
  e.mean_reversals /= n;
  e.mean_not_found_decisions /= n;
  e.mean_relooks /= n;
  e.value_rmse = closed > 0 ? std::sqrt(e.value_rmse / closed) : 0.0;
  const auto mean = [](double& x, double k) { x = k > 0 ? x / k : 0.0; };
  for (double* x : {&e.success_first_value, &e.success_first_return, &e.success_last_td}) mean(*x, n_success);
  for (double* x : {&e.failure_first_value, &e.failure_first_return, &e.failure_last_td}) mean(*x, n_failure);
  return e;
}

WindowTrainer::WindowTrainer(std::uint64_t seed, const WindowConfig& config, std::int64_t episodes)
    : seed_(seed),
      config_(config),
      episodes_(episodes),
      grid_(seed, config.gridworld,
            config.training.gridworld_sweeps > 0 ? config.training.gridworld_sweeps
                                                 : GridworldDefaultIterations(config.gridworld.method)),
      agent_(config.gridworld.lif, FlightAgent(config), WindowInputs(config.training.input_code),
             WindowActions(config.training)),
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
  w.topLeftCorner(g.rows(), kCells) = g;
  for (int c = kCells; c < w.cols(); ++c) {
    w.col(c).head(ap.n_critic).setConstant(static_cast<snn::Scalar>(ap.critic_w_min));
    w.col(c).segment(ap.n_critic, kMoves).setConstant(static_cast<snn::Scalar>(ap.actor_w_min));
  }
  const int moves = MoveActions(config_.training);
  if (config_.training.diagonal_moves) {
    // The diagonals are new: on a cell, as good as the worse of their two
    // components (a diagonal is worth taking where both are), so that they
    // compete with the best grid move there and flights decide; at the lower
    // clip on the other inputs.
    for (int k = 0; k < kDiagonals; ++k) {
      const int row = ap.n_critic + kMoves + k;
      const int up_down = ap.n_critic + (kMoveRow[kMoves + k] < 0 ? 0 : 1);
      const int left_right = ap.n_critic + (kMoveCol[kMoves + k] < 0 ? 2 : 3);
      w.row(row).setConstant(static_cast<snn::Scalar>(ap.actor_w_min));
      for (int c = 0; c < kCells; ++c) w(row, c) = std::min(g(up_down, c), g(left_right, c));
    }
  }
  if (config_.training.look_action) {
    // "Look again" is new: at the lower clip on every input but the centre
    // cell, where the gridworld actor was never trained (its destination is
    // terminal; a flight decides there only when the window is lost after
    // reaching it). There it starts as a competitor (the initial range's top).
    w.row(ap.n_critic + moves).setConstant(static_cast<snn::Scalar>(ap.actor_w_min));
    w(ap.n_critic + moves, kCentreCell) = static_cast<snn::Scalar>(ap.actor_init_max);
  }
  if (config_.training.input_code == 3) {
    // Code 3: the window never seen yet in the flight (the start is drawn
    // with it wholly in view, so the perception missed it). First look again
    // (a competitor there, as on the centre cell); after search_looks misses
    // the search move is the favourite (the upper clip) with "look again" the
    // runner-up: a miss that repeats from the same place is the view's, not
    // the noise's (docs/results.md). Flights refine both.
    const WindowTrainingParams& tp = config_.training;
    for (int k = 0; k < kSearch; ++k) {
      const int c = kCells + 1 + k;
      if (tp.look_action) w(ap.n_critic + moves, c) = static_cast<snn::Scalar>(ap.actor_init_max);
      if (k >= tp.search_looks && tp.search_move >= 0)
        w(ap.n_critic + tp.search_move, c) = static_cast<snn::Scalar>(ap.actor_w_max);
    }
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
  env.set_record_trajectory(sample != nullptr && sample->full);
  env.set_oracle(pilot == WindowPilot::kOracle || pilot == WindowPilot::kOracleDiagonal);
  scenarios::WindowObservation obs = env.Reset(seed);
  scenarios::WindowInfo info = env.info();
  WindowFlight f;
  f.optimal_moves = info.optimal_moves;
  f.optimal_moves_diagonal = std::max(std::abs(info.true_state.row - 2), std::abs(info.true_state.col - 2));
  const bool gridworld = pilot == WindowPilot::kGridworld;
  const snn::ActorCritic* net = gridworld ? &grid_.agent() : &agent_;
  std::array<snn::NetworkState, 2> local;
  std::array<snn::NetworkState, 2>* st = &states_[static_cast<std::size_t>(worker)];
  if (gridworld) {
    local = {net->MakeState(), net->MakeState()};
    st = &local;
  }
  const double gamma = net->params().gamma;
  const int n_act = net->n_actions();
  const WindowTrainingParams& tp = config_.training;
  const int moves = gridworld ? kMoves : MoveActions(tp);
  const int look = moves;  // look again, when n_act > moves
  // The decision awaiting its TD update (its state stays in (*st)[pending_slot]).
  struct Pending {
    bool live = false;
    int slot = 0;
    snn::Decision d;
    std::array<std::uint8_t, kMaxActions> allowed{};
    int action = 0;
    double reward = 0;
  } pending;
  int slot = 0;
  std::vector<double> critic_deltas;
  // (V(s_i), r_i) of every closed transition, for the critic's diagnostics.
  std::vector<std::pair<double, double>> trace;
  // Closes the pending transition on the next decision (nullptr: the end of the flight, V = 0).
  const auto close = [&](const snn::Decision* next) {
    if (!pending.live) return;
    f.last_td = pending.reward + gamma * (next ? next->value : 0.0) - pending.d.value;
    f.td_sum += f.last_td;
    ++f.transitions;
    trace.emplace_back(pending.d.value, pending.reward);
    pending.live = false;
    if (!g) return;
    critic_deltas.resize(static_cast<std::size_t>(net->params().n_critic));
    net->TdErrors(pending.d, pending.reward, next, critic_deltas);
    net->AccumulateUpdate((*st)[static_cast<std::size_t>(pending.slot)], pending.d, pending.allowed, pending.action,
                          critic_deltas, g->blocks, {}, tp.td_baseline_rate > 0 ? td_baseline_ : 0.0);
  };
  scenarios::WindowStep step;
  // Where a move went: progress (the true state's distance to the centre fell) or wasted, by cause.
  const auto account = [&f](const scenarios::WindowObservation& o, const scenarios::WindowInfo& before,
                            const scenarios::WindowStep& moved, bool relook) {
    if (moved.info.moves <= before.moves) return;  // the final pass, not a move
    const auto dist = [](const physics::GridState& s) { return std::abs(s.row - 2) + std::abs(s.col - 2); };
    if (dist(moved.info.true_state) < dist(before.true_state)) ++f.progress_moves;
    else if (relook) ++f.wasted_relook;
    else if (!o.window_seen) ++f.wasted_not_found;
    else if (!(o.state == before.true_state)) ++f.wasted_wrong_state;
    else ++f.wasted_flight;
  };
  bool ended = false;
  int relooks = 0;
  int previous_move = -1;
  std::optional<physics::GridState> remembered;  // code 2: the dead-reckoned cell
  int misses = 0;  // code 3: looks so far without any sighting in this flight
  bool search_turned = false;  // code 3 (search_sweep): the search move was blocked; its decisions are flown reversed
  while (!ended) {
    if (obs.window_seen) remembered = obs.state;
    ++f.looks;
    if (!obs.window_seen || !(obs.state == info.true_state)) ++f.perception_errors;
    const bool centred = obs.window_seen && obs.state == physics::GridState{2, 2};
    // Lost with the dead-reckoned cell the centre: the centre is terminal there too.
    const bool centred_on_memory = pilot == WindowPilot::kSpiking && tp.forward_on_memory && tp.input_code >= 2 &&
                                   !obs.window_seen && remembered && *remembered == physics::GridState{2, 2} &&
                                   env.remembers_window();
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
        account(obs, info, step, true);
        if (sample) sample->decisions.push_back(DecisionJson(obs, info, action_name, sample->full));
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
    } else if (pilot == WindowPilot::kOracleDiagonal) {
      const physics::GridState& t = info.true_state;
      if (t == physics::GridState{2, 2}) {
        step = env.Step(scenarios::WindowAction::kForward);
      } else {
        int dr = t.row < 2 ? 1 : t.row > 2 ? -1 : 0;
        const int dc = t.col < 2 ? 1 : t.col > 2 ? -1 : 0;
        if (dr != 0 && !info.allowed[static_cast<std::size_t>(dr < 0 ? 0 : 1)]) dr = 0;  // off the altitude limits
        if (dr == 0 && dc == 0) {
          f.truncated = true;
          break;
        }
        action_name = kMoveName[dr == 0 ? (dc < 0 ? 2 : 3) : dc == 0 ? (dr < 0 ? 0 : 1)
                                                             : kMoves + (dr < 0 ? 0 : 2) + (dc < 0 ? 0 : 1)];
        step = env.StepCells(dr, dc, true);
      }
    } else if (centred || centred_on_memory) {
      step = centred ? env.Step(scenarios::WindowAction::kForward) : env.StepForwardOnMemory();
      if (centred_on_memory) action_name = "forward on memory";
      if (pending.live) pending.reward += step.reward;
    } else {
      if (!obs.window_seen && gridworld) {
        f.lost = true;
        break;
      }
      int inputs[8];
      const int n_in = Encode(obs, tp, gridworld, remembered ? &*remembered : nullptr, misses, inputs);
      std::array<std::uint8_t, kMaxActions> allowed{};
      bool any = false;
      for (int a = 0; a < kMoves; ++a) {
        allowed[static_cast<std::size_t>(a)] = info.allowed[static_cast<std::size_t>(a)] ? 1 : 0;
        any = any || allowed[static_cast<std::size_t>(a)];
      }
      // A diagonal where both its components are allowed.
      for (int a = kMoves; a < moves; ++a)
        allowed[static_cast<std::size_t>(a)] = allowed[kMoveRow[a] < 0 ? 0 : 1] && allowed[kMoveCol[a] < 0 ? 2 : 3];
      if (n_act > moves) allowed[static_cast<std::size_t>(look)] = 1;
      if (!any) {
        f.truncated = true;
        break;
      }
      // Code 3's search (the window never seen in this flight): blocked at a limit, it turns (search_sweep) and
      // its decisions are flown reversed; blocked with nowhere left to sweep, the flight is given up.
      const bool searching = pilot == WindowPilot::kSpiking && tp.input_code == 3 && !obs.window_seen && !remembered &&
                             tp.search_move >= 0;
      const auto search_blocked = [&] {
        return !allowed[static_cast<std::size_t>(search_turned ? Reversed(tp.search_move) : tp.search_move)];
      };
      if (searching && tp.search_sweep && !search_turned && search_blocked()) search_turned = true;
      if (searching && tp.search_give_up && search_blocked()) {
        f.lost = true;
        break;
      }
      const bool reversed = searching && search_turned;
      if (reversed) {  // the network decides in the reversed frame
        std::array<std::uint8_t, kMaxActions> flown = allowed;
        for (int b = 0; b < moves; ++b)
          allowed[static_cast<std::size_t>(b)] = flown[static_cast<std::size_t>(Reversed(b))];
      }
      snn::NetworkState& s = (*st)[static_cast<std::size_t>(slot)];
      snn::Decision d = net->MakeDecision();
      net->Decide(s, std::span<const int>(inputs, static_cast<std::size_t>(n_in)),
                  std::span<const std::uint8_t>(allowed.data(), static_cast<std::size_t>(n_act)), d);
      ++f.decisions;
      if (d.decision_step >= 0) f.decision_ms_sum += d.decision_step * net->model().params().dt_ms;
      close(&d);
      int a = explore ? SampleAction(d.policy, *explore) : Greedy(d.policy);
      if (a < 0) a = 0;
      while (!allowed[static_cast<std::size_t>(a)]) a = (a + 1) % n_act;
      if (!obs.window_seen) ++f.not_found_decisions;
      const bool is_look = n_act > moves && a == look;
      const int m = reversed && !is_look ? Reversed(a) : a;  // the move flown
      // A reversal: the move undoes the previous one (both cell offsets opposite).
      if (!is_look && previous_move >= 0 && kMoveRow[m] == -kMoveRow[previous_move] &&
          kMoveCol[m] == -kMoveCol[previous_move])
        ++f.reversals;
      if (!is_look) previous_move = m;
      if (is_look) ++f.relooks;
      if (remembered && !is_look) {
        // Dead reckoning: the cell the move should lead to (up = row - 1, left = col - 1).
        remembered->row = std::clamp(remembered->row + kMoveRow[m], 0, 4);
        remembered->col = std::clamp(remembered->col + kMoveCol[m], 0, 4);
      }
      if (sample && sample->full && sample->raster.is_null()) sample->raster = RasterOf(*net, s, moves);
      action_name = is_look ? "look again" : kMoveName[m];
      if (sample) sample->decisions.push_back(DecisionJson(obs, info, action_name, sample->full));
      if (is_look) step = env.StepOffset(Eigen::Vector2d::Zero());
      else if (gridworld) step = env.Step(m);
      else step = env.StepCells(kMoveRow[m], kMoveCol[m], tp.centring_moves != 0);
      pending = {true, slot, std::move(d), allowed, a, step.reward};
      slot = 1 - slot;
    }
    if (sample && (pilot != WindowPilot::kSpiking && pilot != WindowPilot::kGridworld ? true : centred || centred_on_memory))
      sample->decisions.push_back(DecisionJson(obs, info, action_name, sample->full));
    account(obs, info, step, std::string_view(action_name) == "look again");
    if (!obs.window_seen && !remembered) ++misses;
    f.episode_return += step.reward;
    ended = step.terminated || step.truncated;
    obs = step.observation;
    info = step.info;
  }
  if (pending.live && step.truncated && !step.terminated && tp.bootstrap_truncated) {
    // Out of moves: the flight did not end in the world, so the last move's
    // target is r + gamma V(s'), not r (a truncation is not a terminal state).
    snn::NetworkState& s = (*st)[static_cast<std::size_t>(slot)];
    snn::Decision d = net->MakeDecision();
    int inputs[8];
    const int n_in = Encode(obs, tp, gridworld, remembered ? &*remembered : nullptr, misses, inputs);
    std::array<std::uint8_t, kMaxActions> allowed{};
    allowed.fill(1);
    net->Decide(s, std::span<const int>(inputs, static_cast<std::size_t>(n_in)),
                std::span<const std::uint8_t>(allowed.data(), static_cast<std::size_t>(n_act)), d);
    close(&d);
  }
  close(nullptr);  // the end of a flight: crossed, touched or lost (V = 0)
  double ret = 0;
  for (auto it = trace.rbegin(); it != trace.rend(); ++it) {
    ret = it->second + gamma * ret;
    f.value_error_sq += (it->first - ret) * (it->first - ret);
  }
  if (!trace.empty()) {
    f.first_value = trace.front().first;
    f.first_return = ret;
  }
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
    {
      const Eigen::Vector3d w = env.steady_wind();
      sample->window["yaw_deg"] = env.yaw_deg();
      sample->window["steady_wind_mps"] = {w.x(), w.y(), w.z()};
      sample->window["start_cell"] = {env.start_cell().row, env.start_cell().col};
    }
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
  // (A run shorter than validate_every batches is not validated: nothing to keep the best of.)
  const bool validating =
      tp.validate_every > 0 && episodes_ >= static_cast<std::int64_t>(tp.validate_every) * tp.episodes_per_batch;
  nlohmann::json validation;
  if (validating && best_batch_ < 0) validation = ValidateAndKeep();  // the start weights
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
  if (tp.freeze_transferred && tp.init_gridworld) {
    // The moves keep the transferred policy on every input (the extra inputs
    // are shared by many states: their weights would random-walk up from the
    // lower clip) but the centre cell, the gridworld's terminal state, where
    // its actor never learned; the critic and "look again" learn everywhere.
    snn::Weights& u = total_.blocks[0];
    const int n_critic = agent_.params().n_critic;
    // (The diagonals are new and learn everywhere.)
    // (Code 3's search inputs are new too: the moves learn there.)
    const int first_free = config_.training.input_code == 3 ? kCells + 1 : u.cols();
    snn::Scalar keep[kMoves];
    for (int a = 0; a < kMoves; ++a) keep[a] = u(n_critic + a, kCentreCell);
    u.block(n_critic, 0, kMoves, first_free).setZero();
    for (int a = 0; a < kMoves; ++a) u(n_critic + a, kCentreCell) = keep[a];
  }
  if (tp.mirror_updates) {
    // The task is left-right symmetric: a weight learns the mean of its own update and its mirror image's
    // (cell (r, c) <-> (r, 4 - c), left <-> right), which halves the noise of what flights teach.
    const snn::Weights& u = total_.blocks[0];
    snn::Weights mirrored(u.rows(), u.cols());
    const int n_critic = agent_.params().n_critic;
    for (int r = 0; r < u.rows(); ++r) {
      const int act = r - n_critic;  // look again (after the moves) is itself
      const int mr = act < 0 || act >= MoveActions(tp) ? r : n_critic + Mirrored(act);
      for (int c = 0; c < u.cols(); ++c)
        mirrored(r, c) = static_cast<snn::Scalar>(0.5) * (u(r, c) + u(mr, MirroredInput(c, tp.input_code)));
    }
    total_.blocks[0] = mirrored;
  }
  const double scale = tp.update_scale * 16.0 / tp.episodes_per_batch;
  total_.blocks[0] *= static_cast<snn::Scalar>(scale);
  const double norm = std::sqrt(total_.SquaredNorm());
  if (tp.max_update_norm > 0 && norm > tp.max_update_norm)
    total_.blocks[0] *= static_cast<snn::Scalar>(tp.max_update_norm / norm);
  if (tp.max_weight_step > 0) {  // the actor's rows
    const auto m = static_cast<snn::Scalar>(tp.max_weight_step);
    auto actor = total_.blocks[0].bottomRows(agent_.n_actions());
    actor = actor.cwiseMax(-m).cwiseMin(m);
  }
  agent_.ApplyUpdate(total_.blocks);
  double td_sum = 0, transitions = 0;
  for (const WindowFlight& f : results_) {
    td_sum += f.td_sum;
    transitions += f.transitions;
  }
  const double batch_td = transitions > 0 ? td_sum / transitions : 0.0;
  if (tp.td_baseline_rate > 0 && transitions > 0)
    td_baseline_ += std::min(1.0, tp.td_baseline_rate) * (batch_td - td_baseline_);
  episodes_done_ += n;
  ++batches_;
  if (validating && (batches_ % tp.validate_every == 0 || episodes_done_ >= episodes_)) {
    validation = ValidateAndKeep();
    if (episodes_done_ >= episodes_ && tp.keep_best && best_batch_ != batches_) {
      agent_.SetWeights(best_weights_);  // the run ends with its best validated weights
      validation["restored_batch"] = best_batch_;
    }
  }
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
                        {"mean_reversals", train.mean_reversals},
                        {"mean_not_found_decisions", train.mean_not_found_decisions},
                        {"mean_relooks", train.mean_relooks},
                        {"value_rmse", train.value_rmse},
                        {"success_first_value", train.success_first_value},
                        {"success_first_return", train.success_first_return},
                        {"success_last_td", train.success_last_td},
                        {"failure_first_value", train.failure_first_value},
                        {"failure_first_return", train.failure_first_return},
                        {"failure_last_td", train.failure_last_td},
                        {"mean_td", batch_td},
                        {"td_baseline", td_baseline_},
                        {"update_norm", norm},
                        {"eval_success_rate", eval_success},
                        {"wall_s", wall_s_}};
  // Every row has the validation's columns (-1: not validated at this batch).
  nlohmann::json v = {{"validation_score", -1.0}, {"validation_success_rate", -1.0}, {"validation_mean_moves", -1.0},
                      {"validation_moves_ratio_diagonal", -1.0}, {"best_validation_score", best_score_},
                      {"best_batch", best_batch_}, {"restored_batch", -1}};
  if (!validation.is_null()) v.update(validation);
  row.update(v);
  sink.Publish({"iteration", row});
  return row;
}

WindowEvaluation WindowTrainer::EvaluatePilot(WindowPilot pilot, std::uint64_t seed, int episodes) const {
  return EvaluateOn(pilot, seed, kEvalStream, episodes, nullptr, false);
}

WindowEvaluation WindowTrainer::EvaluatePilot(WindowPilot pilot, std::uint64_t seed, int episodes,
                                              std::vector<nlohmann::json>* log, bool camera) const {
  return EvaluateOn(pilot, seed, kEvalStream, episodes, log, camera);
}

WindowEvaluation WindowTrainer::Validate() const {
  return EvaluateOn(WindowPilot::kSpiking, seed_, kValidStream, config_.training.validation_placements, nullptr, false);
}

double WindowTrainer::ValidationScore(const WindowEvaluation& e) const {
  return e.success_rate * e.mean_moves_success + (1.0 - e.success_rate) * config_.scenario.episode.max_moves;
}

nlohmann::json WindowTrainer::ValidateAndKeep() {
  const WindowEvaluation e = Validate();
  const double score = ValidationScore(e);
  if (best_batch_ < 0 || score < best_score_) {
    best_score_ = score;
    best_batch_ = batches_;
    best_weights_ = agent_.weights();
  }
  return {{"validation_score", score},
          {"validation_success_rate", e.success_rate},
          {"validation_mean_moves", e.mean_moves},
          {"validation_moves_ratio_diagonal", e.moves_ratio_diagonal},
          {"best_validation_score", best_score_},
          {"best_batch", best_batch_}};
}

WindowEvaluation WindowTrainer::EvaluateOn(WindowPilot pilot, std::uint64_t seed, std::uint64_t stream, int episodes,
                                           std::vector<nlohmann::json>* log, bool camera) const {
  std::vector<WindowFlight> flights(static_cast<std::size_t>(episodes));
  std::vector<WindowSample> samples(log ? static_cast<std::size_t>(episodes) : 0);
  pool_.Run(episodes, [&](int task, int worker) {
    WindowSample* sample = nullptr;
    if (log) {
      sample = &samples[static_cast<std::size_t>(task)];
      sample->full = camera;
    }
    flights[static_cast<std::size_t>(task)] =
        Fly(pilot, worker, SeedFor(seed, stream, static_cast<std::uint64_t>(task)), nullptr, nullptr, sample);
  });
  if (log) {
    for (int i = 0; i < episodes; ++i) {
      const WindowFlight& f = flights[static_cast<std::size_t>(i)];
      WindowSample& s = samples[static_cast<std::size_t>(i)];
      log->push_back({{"placement", i},
                      {"success", f.success},
                      {"contact", f.contact},
                      {"lost", f.lost},
                      {"truncated", f.truncated},
                      {"moves", f.moves},
                      {"optimal_moves", f.optimal_moves},
                      {"optimal_moves_diagonal", f.optimal_moves_diagonal},
                      {"duration_ms", f.duration_ms},
                      {"not_found_decisions", f.not_found_decisions},
                      {"relooks", f.relooks},
                      {"placement_info", std::move(s.window)},
                      {"decisions", std::move(s.decisions)}});
    }
  }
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
      {"oracle", EvaluatePilot(WindowPilot::kOracle, seed, config_.placements).ToJson()},
      {"oracle_diagonal", EvaluatePilot(WindowPilot::kOracleDiagonal, seed, config_.placements).ToJson()}};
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
                                            : config_.training.input_code == 2
                                                  ? "25 cells (row * 5 + col), then not-found; when not found the "
                                                    "dead-reckoned cell (last perceived cell moved by the moves since) "
                                                    "fires with not-found"
                                                  : config_.training.input_code == 3
                                                        ? "code 2's 26, then 3 search inputs: the window not found and "
                                                          "never seen in the flight, after 0, 1, 2+ such looks"
                                                        : "25 perceived cells, not-found, window right/left/below/above "
                                                          "of the cell centre, low confidence"},
                             {"outputs", std::string("rows [0, n_critic): critic; then moves up, down, left, right") +
                                             (config_.training.diagonal_moves
                                                  ? ", up-left, up-right, down-left, down-right"
                                                  : "") +
                                             (config_.training.look_action ? ", look again" : "")}}}},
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
    // Only an actor trained to reach the centre transfers (the window is centred at (2, 2)).
    const nlohmann::json grid = w.metadata.value("gridworld", nlohmann::json::object());
    if (!grid.is_object() || grid.value("dest_row", -1) != 2 || grid.value("dest_col", -1) != 2)
      throw std::invalid_argument("init_weights: the gridworld actor must be trained with destination (2, 2) (got " +
                                  (grid.is_object() ? nlohmann::json{grid.value("dest_row", -1),
                                                                     grid.value("dest_col", -1)}.dump()
                                                    : std::string("no metadata.gridworld")) +
                                  ")");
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
                      {"td_baseline", td_baseline_},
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
  td_baseline_ = j.value("td_baseline", 0.0);
}

}  // namespace spikefly::engine
