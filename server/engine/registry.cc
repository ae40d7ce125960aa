// The scenarios the engine can train and the factory of their trainers.
#include <stdexcept>

#include "server/engine/ball_trainer.h"
#include "server/engine/config_json.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/trainer.h"
#include "server/engine/window_trainer.h"

namespace spikefly::engine {
namespace {

// The budget's one field `name` (iterations or episodes), or fallback.
std::int64_t BudgetField(const nlohmann::json& budget, const char* name, std::int64_t fallback) {
  if (budget.is_null()) return fallback;
  if (!budget.is_object()) throw std::invalid_argument("budget: must be a JSON object");
  for (const auto& [key, value] : budget.items())
    if (key != name) throw std::invalid_argument("budget." + key + ": unknown field (known: " + name + ")");
  if (!budget.contains(name)) return fallback;
  const auto& it = budget[name];
  // A run of nothing would "succeed" with nothing learnt: the smallest budget is one unit.
  if (!it.is_number_integer() || it.get<std::int64_t>() < 1)
    throw std::invalid_argument(std::string("budget.") + name + ": must be a positive integer (got " + it.dump() + ")");
  return it.get<std::int64_t>();
}

std::int64_t BudgetIterations(const nlohmann::json& budget, std::int64_t fallback) {
  return BudgetField(budget, "iterations", fallback);
}

// Describe(p) of every group, its names prefixed: {"lif.tau0_ms": "...", ...}.
void AddHelp(nlohmann::json& out, const std::string& prefix, const nlohmann::json& described) {
  for (const auto& [k, v] : described.items()) out[prefix + k] = v;
}

nlohmann::json GridworldHelp(const GridworldConfig& c, const std::string& prefix) {
  nlohmann::json h = nlohmann::json::object();
  h[prefix + "method"] = "the preset the other fields start from (spikefly: this project's recipe; reference: the paper's)";
  AddHelp(h, prefix + "lif.", Describe(c.lif));
  AddHelp(h, prefix + "agent.", Describe(c.agent));
  AddHelp(h, prefix + "gridworld.", Describe(c.gridworld));
  AddHelp(h, prefix + "training.", Describe(c.training));
  return h;
}

nlohmann::json BallHelp(const BallConfig& c) {
  nlohmann::json h = nlohmann::json::object();
  h["agent"] = "snn: the spiking hidden-layer actor-critic; ann: the conventional MLP actor-critic";
  AddHelp(h, "lif.", Describe(c.lif));
  AddHelp(h, "snn.", Describe(c.snn));
  AddHelp(h, "ann.", Describe(c.ann));
  AddHelp(h, "training.", Describe(c.training));
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { AddHelp(h, std::string("scenario.") + name + ".", Describe(group)); });
  return h;
}

nlohmann::json WindowHelp(const WindowConfig& c) {
  nlohmann::json h = GridworldHelp(c.gridworld, "gridworld.");
  h["placements"] = "window placements of an evaluation";
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { AddHelp(h, std::string("scenario.") + name + ".", Describe(group)); });
  return h;
}

}  // namespace

std::vector<ScenarioInfo> Scenarios() {
  const GridworldConfig grid = GridworldPreset("spikefly");
  const BallConfig ball = BallDefaults("snn");
  const WindowConfig window = WindowConfigFromJson(nlohmann::json::object());
  const nlohmann::json methods = {"spikefly", "reference"};
  return {{"gridworld",
           "5x5 gridworld (paper 4.1): reach the destination; spiking actor-critic, one input neuron per state",
           ToJson(grid),
           {{"iterations", GridworldDefaultIterations("spikefly")}},
           {"method", "agent.gamma", "agent.alpha", "agent.beta", "lif.tau0_ms", "lif.window_ms", "training.episodes_per_iteration"},
           {{"method", methods}},
           GridworldHelp(grid, "")},
          {"ball",
           "Ball avoidance (paper 4.3): dodge a thrown basketball seen by an event camera; spiking hidden-layer "
           "actor-critic (agent snn) or a conventional MLP actor-critic (agent ann), parallel Bullet episodes",
           ToJson(ball),
           {{"episodes", BallDefaultEpisodes("snn")}},
           {"agent", "snn.alpha", "snn.beta", "snn.n_hidden", "lif.tau0_ms", "training.episodes_per_batch",
            "training.validate_every", "training.validation_episodes"},
           {{"agent", {"snn", "ann"}}},
           BallHelp(ball)},
          {"window",
           "Window crossing (paper 4.2): the gridworld-trained spiking actor (destination the centre) flies the UAV "
           "through a window found by OpenCV edge detection in the camera image",
           ToJson(window),
           {{"iterations", GridworldDefaultIterations("spikefly")}},
           {"gridworld.method", "gridworld.agent.gamma", "gridworld.agent.alpha", "gridworld.agent.beta", "placements"},
           {{"gridworld.method", methods}},
           WindowHelp(window)}};
}

std::unique_ptr<Trainer> MakeTrainer(const std::string& scenario, std::uint64_t seed, const nlohmann::json& config,
                                     const nlohmann::json& budget, const WeightsExport* init) {
  if (scenario == "gridworld") {
    const GridworldConfig c = GridworldConfigFromJson(config);
    auto t = std::make_unique<GridworldTrainer>(seed, c, BudgetIterations(budget, GridworldDefaultIterations(c.method)));
    if (init) t->ImportWeights(*init);
    return t;
  }
  if (scenario == "ball") {
    const BallConfig c = BallConfigFromJson(config);
    auto t = std::make_unique<BallTrainer>(seed, c, BudgetField(budget, "episodes", BallDefaultEpisodes(c.agent)));
    if (init) t->ImportWeights(*init);
    return t;
  }
  if (scenario == "window") {
    const WindowConfig c = WindowConfigFromJson(config);
    auto t = std::make_unique<WindowTrainer>(seed, c, BudgetIterations(budget, GridworldDefaultIterations(c.gridworld.method)));
    if (init) t->ImportWeights(*init);
    return t;
  }
  throw std::invalid_argument("scenario: unknown scenario \"" + scenario + "\" (known: gridworld, ball, window)");
}

}  // namespace spikefly::engine
