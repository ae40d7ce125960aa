// The scenarios the engine can train and the factory of their trainers.
#include <stdexcept>

#include "server/engine/config_json.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/trainer.h"

namespace spikefly::engine {
namespace {

std::int64_t BudgetIterations(const nlohmann::json& budget, std::int64_t fallback) {
  if (budget.is_null()) return fallback;
  if (!budget.is_object()) throw std::invalid_argument("budget: must be a JSON object");
  for (const auto& [key, value] : budget.items())
    if (key != "iterations") throw std::invalid_argument("budget." + key + ": unknown field (known: iterations)");
  if (!budget.contains("iterations")) return fallback;
  const auto& it = budget["iterations"];
  if (!it.is_number_integer() || it.get<std::int64_t>() < 0)
    throw std::invalid_argument("budget.iterations: must be a non-negative integer (got " + it.dump() + ")");
  return it.get<std::int64_t>();
}

}  // namespace

std::vector<ScenarioInfo> Scenarios() {
  return {{"gridworld",
           "5x5 gridworld (paper 4.1): reach the destination; spiking actor-critic, one input neuron per state",
           ToJson(GridworldPreset("spikefly")),
           {{"iterations", GridworldDefaultIterations("spikefly")}}}};
}

std::unique_ptr<Trainer> MakeTrainer(const std::string& scenario, std::uint64_t seed, const nlohmann::json& config,
                                     const nlohmann::json& budget, const WeightsExport* init) {
  if (scenario == "gridworld") {
    const GridworldConfig c = GridworldConfigFromJson(config);
    auto t = std::make_unique<GridworldTrainer>(seed, c, BudgetIterations(budget, GridworldDefaultIterations(c.method)));
    if (init) t->ImportWeights(*init);
    return t;
  }
  throw std::invalid_argument("scenario: unknown scenario \"" + scenario + "\" (known: gridworld)");
}

}  // namespace spikefly::engine
