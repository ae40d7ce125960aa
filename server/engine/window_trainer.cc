#include "server/engine/window_trainer.h"

#include <stdexcept>

#include "server/engine/config_json.h"
#include "server/engine/seeding.h"

namespace spikefly::engine {
namespace {

constexpr std::uint64_t kEvalStream = 2;

GridworldConfig CentreGridworld(const nlohmann::json& overrides) {
  nlohmann::json o = overrides.is_null() ? nlohmann::json::object() : overrides;
  if (!o.is_object()) throw ConfigError("gridworld", "must be a JSON object");
  o["gridworld"]["dest_row"] = 2;
  o["gridworld"]["dest_col"] = 2;
  GridworldConfig c;
  WithinField("gridworld", [&] { c = GridworldConfigFromJson(o); });
  return c;
}

}  // namespace

nlohmann::json ToJson(const WindowConfig& c) {
  nlohmann::json scenario = nlohmann::json::object();
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { scenario[name] = ToJson(group); });
  return {{"gridworld", ToJson(c.gridworld)}, {"scenario", scenario}, {"placements", c.placements}};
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
    } else if (key == "scenario") {
      if (!value.is_object()) throw ConfigError("scenario", "must be a JSON object of groups");
      for (const auto& [group, fields] : value.items()) {
        bool found = false;
        VisitGroups(c.scenario, [&](const char* name, auto& sub) {
          if (group != name) return;
          found = true;
          UpdateFromJson(fields, sub, std::string("scenario.") + name);
        });
        if (!found)
          throw ConfigError("scenario." + group, "unknown group (known: world, uav, wall, camera, perception, episode)");
      }
    } else {
      throw ConfigError(key, "unknown section (known: gridworld, scenario, placements)");
    }
  }
  WithinField("scenario", [&] { scenarios::Validate(c.scenario); });
  return c;
}

nlohmann::json EvaluateWindow(const snn::ActorCritic& agent, const scenarios::Gridworld& grid,
                              const scenarios::WindowCrossingParams& p, std::uint64_t seed, int placements) {
  scenarios::WindowCrossing env(p);
  snn::NetworkState st = agent.MakeState();
  snn::Decision d = agent.MakeDecision();
  int success = 0, optimal = 0, lost = 0, decisions = 0, wrong_state = 0, looks = 0, moves_total = 0;
  double decision_ms = 0;
  for (int e = 0; e < placements; ++e) {
    scenarios::WindowObservation obs = env.Reset(SeedFor(seed, kEvalStream, static_cast<std::uint64_t>(e)));
    scenarios::WindowStep step;
    bool ended = false;
    while (!ended) {
      if (!obs.window_seen) {
        ++lost;
        break;
      }
      int action = static_cast<int>(scenarios::WindowAction::kForward);
      if (!(obs.state == physics::GridState{2, 2})) {
        const int s = obs.state.index();
        const auto allowed = grid.Allowed(s);
        const int input[1] = {s};
        agent.Decide(st, input, allowed, d);
        // The greedy move: the first allowed actor to spike (the policy's mode).
        action = 0;
        for (int a = 1; a < scenarios::kNumMoves; ++a)
          if (d.policy[static_cast<std::size_t>(a)] > d.policy[static_cast<std::size_t>(action)]) action = a;
        if (d.decision_step >= 0) decision_ms += d.decision_step * agent.model().params().dt_ms;
        ++decisions;
      }
      try {
        step = env.Step(action);
      } catch (const std::invalid_argument&) {
        break;  // a move the environment refuses (altitude limits): a failure
      }
      if (!step.terminated && !step.truncated) {
        ++looks;
        wrong_state += step.info.perception_correct ? 0 : 1;
      }
      obs = step.observation;
      ended = step.terminated || step.truncated;
    }
    if (ended && step.info.success) {
      ++success;
      if (step.info.moves == step.info.optimal_moves) ++optimal;
    }
    moves_total += step.info.moves;
  }
  const double n = placements;
  return {{"scenario", "window"},
          {"placements", placements},
          {"success_rate", success / n},
          {"mean_moves", moves_total / n},
          {"optimal_moves_rate", optimal / n},
          {"window_lost", lost},
          {"perception_error_rate", looks ? static_cast<double>(wrong_state) / looks : 0.0},
          {"mean_decision_ms", decisions ? decision_ms / decisions : 0.0}};
}

WindowTrainer::WindowTrainer(std::uint64_t seed, const WindowConfig& config, std::int64_t iterations)
    : seed_(seed), config_(config), grid_(seed, config.gridworld, iterations) {}

nlohmann::json WindowTrainer::config() const {
  nlohmann::json c = ToJson(config_);
  c["seed"] = seed_;
  c["iterations"] = grid_.units_total();
  return c;
}

nlohmann::json WindowTrainer::Summary() const {
  nlohmann::json s = EvaluateWindow(grid_.agent(), grid_.env(), config_.scenario, seed_, config_.placements);
  const nlohmann::json g = grid_.Summary();
  s["seed"] = seed_;
  s["iterations"] = g["iterations"];
  s["gridworld_sigma_v"] = g["sigma_v"];
  s["gridworld_optimal_states"] = g["optimal_states"];
  s["wall_s"] = g["wall_s"];
  return s;
}

nlohmann::json WindowTrainer::Evaluate(std::uint64_t seed) const {
  return EvaluateWindow(grid_.agent(), grid_.env(), config_.scenario, seed, config_.placements);
}

WeightsExport WindowTrainer::ExportWeights() const {
  WeightsExport w = grid_.ExportWeights();
  w.metadata["trained_on"] = "gridworld";
  w.metadata["scenario"] = "window";
  return w;
}

}  // namespace spikefly::engine
