// The scenarios the engine can train and the factory of their trainers.
#include <stdexcept>

#include "server/engine/ball_trainer.h"
#include "server/engine/config_error.h"
#include "server/engine/config_json.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/trainer.h"
#include "server/engine/window_trainer.h"

namespace spikefly::engine {
namespace {

// BallTrainer's own limit on its episode budget.
constexpr std::int64_t kBallMaxEpisodes = 100'000'000;

// The budget's one field `name` (iterations or episodes) in [0, max], or
// fallback. Errors name "budget.<field>".
std::int64_t BudgetField(const nlohmann::json& budget, const char* name, std::int64_t fallback, std::int64_t max) {
  if (budget.is_null()) return fallback;
  if (!budget.is_object()) throw ConfigError("budget", "must be a JSON object");
  for (const auto& [key, value] : budget.items())
    if (key != name) throw ConfigError("budget." + key, std::string("unknown field (known: ") + name + ")");
  if (!budget.contains(name)) return fallback;
  const auto& it = budget[name];
  const std::string field = std::string("budget.") + name;
  const std::string range = "must be an integer in [0, " + std::to_string(max) + "] (got " + it.dump() + ")";
  if (!it.is_number_integer()) throw ConfigError(field, range);
  if (it.is_number_unsigned() ? it.get<std::uint64_t>() > static_cast<std::uint64_t>(max)
                              : it.get<std::int64_t>() < 0 || it.get<std::int64_t>() > max)
    throw ConfigError(field, range);
  return it.get<std::int64_t>();
}

std::int64_t BudgetIterations(const nlohmann::json& budget, std::int64_t fallback) {
  return BudgetField(budget, "iterations", fallback, kGridworldMaxIterations);
}

// Parses the config overrides; errors name "config.<field>".
template <class Config, class Parse>
Config ParseConfig(const nlohmann::json& config, Parse parse) {
  Config c;
  WithinField("config", [&] { c = parse(config); });
  return c;
}

// Starts a trainer from exported weights; errors name "init_weights".
template <class T>
void Import(T& trainer, const WeightsExport* init) {
  if (init == nullptr) return;
  try {
    trainer.ImportWeights(*init);
  } catch (const std::invalid_argument& e) {
    throw ConfigError("init_weights", e.what());
  }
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
           "Window crossing (paper 4.2): the gridworld-trained spiking actor (destination the centre) flies the UAV "
           "through a window found by OpenCV edge detection in the camera image",
           ToJson(WindowConfigFromJson(nlohmann::json::object())),
           {{"iterations", GridworldDefaultIterations("spikefly")}}}};
}

std::unique_ptr<Trainer> MakeTrainer(const std::string& scenario, std::uint64_t seed, const nlohmann::json& config,
                                     const nlohmann::json& budget, const WeightsExport* init) {
  if (scenario == "gridworld") {
    const auto c = ParseConfig<GridworldConfig>(config, GridworldConfigFromJson);
    auto t = std::make_unique<GridworldTrainer>(seed, c, BudgetIterations(budget, GridworldDefaultIterations(c.method)));
    Import(*t, init);
    return t;
  }
  if (scenario == "ball") {
    const auto c = ParseConfig<BallConfig>(config, BallConfigFromJson);
    auto t = std::make_unique<BallTrainer>(seed, c,
                                           BudgetField(budget, "episodes", BallDefaultEpisodes(c.agent), kBallMaxEpisodes));
    Import(*t, init);
    return t;
  }
  if (scenario == "window") {
    const auto c = ParseConfig<WindowConfig>(config, WindowConfigFromJson);
    auto t = std::make_unique<WindowTrainer>(seed, c,
                                             BudgetIterations(budget, GridworldDefaultIterations(c.gridworld.method)));
    Import(*t, init);
    return t;
  }
  throw ConfigError("scenario", "unknown scenario \"" + scenario + "\" (known: gridworld, ball, window)");
}

}  // namespace spikefly::engine
