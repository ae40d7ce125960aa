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
  if (!it.is_number_integer() || it.get<std::int64_t>() < 0)
    throw std::invalid_argument(std::string("budget.") + name + ": must be a non-negative integer (got " + it.dump() + ")");
  return it.get<std::int64_t>();
}

std::int64_t BudgetIterations(const nlohmann::json& budget, std::int64_t fallback) {
  return BudgetField(budget, "iterations", fallback);
}

}  // namespace

std::vector<ScenarioInfo> Scenarios() {
  return {{"gridworld",
           "5x5 gridworld (paper 4.1): reach the destination; spiking actor-critic, one input neuron per state",
           ToJson(GridworldPreset("spikefly")),
           {{"iterations", GridworldDefaultIterations("spikefly")}}},
          {"ball",
           "Ball avoidance (paper 4.3): dodge a thrown basketball seen by an event camera; spiking hidden-layer "
           "actor-critic (agent snn) or a conventional MLP actor-critic (agent ann), parallel Bullet episodes",
           ToJson(BallDefaults("snn")),
           {{"episodes", BallDefaultEpisodes("snn")}}},
          {"window",
           "Window crossing (paper 4.2): the spiking actor-critic learns from parallel Bullet flights (wind, varied "
           "windows and walls, noisy images; Canny + contours perception) to centre on a window and fly through; "
           "it starts from the gridworld-trained actor (training.init_gridworld)",
           ToJson(WindowConfigFromJson(nlohmann::json::object())),
           {{"episodes", WindowDefaultEpisodes()}}}};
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
    auto t = std::make_unique<WindowTrainer>(seed, c, BudgetField(budget, "episodes", WindowDefaultEpisodes()));
    if (init) t->ImportWeights(*init);
    return t;
  }
  throw std::invalid_argument("scenario: unknown scenario \"" + scenario + "\" (known: gridworld, ball, window)");
}

}  // namespace spikefly::engine
