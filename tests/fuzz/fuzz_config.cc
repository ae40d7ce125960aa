// Fuzz target: run-config JSON -> trainer, the path every POST /runs takes.
// The first byte picks the scenario; the rest is a JSON object, either
// {"config": ..., "budget": ..., "seed": n} or the config itself. The engine
// must refuse bad input with engine::ConfigError only (the server turns it
// into 422 naming the field); anything it accepts must checkpoint and
// restore to the same state.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <nlohmann/json.hpp>

#include "server/engine/config_error.h"
#include "server/engine/trainer.h"
#include "tests/fuzz/cheap_config.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace spikefly::engine;
  if (size < 1) return 0;
  static const char* kScenarios[] = {"gridworld", "ball", "window"};
  const std::string scenario = kScenarios[data[0] % 3];
  const auto j = nlohmann::json::parse(data + 1, data + size, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return 0;
  nlohmann::json config = j, budget = nlohmann::json::object();
  std::uint64_t seed = 1;
  if (j.contains("config") || j.contains("budget")) {
    config = j.value("config", nlohmann::json::object());
    budget = j.value("budget", nlohmann::json::object());
    if (j.contains("seed") && j["seed"].is_number_unsigned()) seed = j["seed"].get<std::uint64_t>();
  }
  config = spikefly::fuzz::CheapConfig(scenario, config);
  std::unique_ptr<Trainer> t;
  try {
    t = MakeTrainer(scenario, seed, config, budget);
  } catch (const ConfigError& e) {
    if (std::string(e.what()).empty()) std::abort();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "untyped error from MakeTrainer: %s\n", e.what());
    std::abort();
  }
  const std::string ckpt = t->SaveCheckpoint();
  auto again = MakeTrainer(scenario, seed, config, budget);
  again->LoadCheckpoint(ckpt);
  if (again->units_done() != t->units_done() || again->SaveCheckpoint() != ckpt) std::abort();
  if (again->config() != t->config()) std::abort();
  return 0;
}
