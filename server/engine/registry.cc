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
constexpr std::int64_t kWindowMaxEpisodes = 100'000'000;

// The budget's one field `name` (iterations or episodes) in [1, max], or
// fallback. Errors name "budget.<field>".
std::int64_t BudgetField(const nlohmann::json& budget, const char* name, std::int64_t fallback, std::int64_t max,
                         std::int64_t min = 1) {
  if (budget.is_null()) return fallback;
  if (!budget.is_object()) throw ConfigError("budget", "must be a JSON object");
  for (const auto& [key, value] : budget.items())
    if (key != name) throw ConfigError("budget." + key, std::string("unknown field (known: ") + name + ")");
  if (!budget.contains(name)) return fallback;
  const auto& it = budget[name];
  const std::string field = std::string("budget.") + name;
  // A run of nothing would "succeed" with nothing learnt: the smallest budget is one unit.
  const std::string range =
      "must be an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "] (got " + it.dump() + ")";
  if (!it.is_number_integer()) throw ConfigError(field, range);
  if (it.is_number_unsigned() ? it.get<std::uint64_t>() > static_cast<std::uint64_t>(max)
                              : it.get<std::int64_t>() < min || it.get<std::int64_t>() > max)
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
  AddHelp(h, "input.", Describe(c.input));
  AddHelp(h, "training.", Describe(c.training));
  AddHelp(h, "camera_policy.", Describe(c.camera_policy));
  VisitGroups(c.scenario, [&](const char* name, const auto& group) { AddHelp(h, std::string("scenario.") + name + ".", Describe(group)); });
  VisitGroups(c.curriculum, [&](const char* name, const auto& group) {
    AddHelp(h, std::string("curriculum.") + name + ".", Describe(group));
  });
  return h;
}

nlohmann::json WindowHelp(const WindowConfig& c) {
  nlohmann::json h = GridworldHelp(c.gridworld, "gridworld.");
  h["placements"] = "window placements of an evaluation";
  AddHelp(h, "training.", Describe(c.training));
  AddHelp(h, "scripted.", Describe(c.scripted));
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
           "Window crossing (paper 4.2): the spiking actor-critic learns from parallel Bullet flights (wind, varied "
           "windows and walls, noisy images; Canny + contours perception) to centre on a window and fly through; "
           "it starts from the gridworld-trained actor (training.init_gridworld)",
           ToJson(window),
           {{"episodes", WindowDefaultEpisodes()}},
           {"gridworld.agent.gamma", "gridworld.agent.alpha", "gridworld.agent.beta", "placements"},
           nlohmann::json::object(),
           WindowHelp(window)}};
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
    auto t = std::make_unique<WindowTrainer>(seed, c, BudgetField(budget, "episodes", WindowDefaultEpisodes(), kWindowMaxEpisodes,
                                                                /*min=*/0));  // 0: fly the gridworld-started actor untrained
    Import(*t, init);
    return t;
  }
  throw ConfigError("scenario", "unknown scenario \"" + scenario + "\" (known: gridworld, ball, window)");
}

}  // namespace spikefly::engine
