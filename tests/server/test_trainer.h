// A trainer for server mechanisms that no real scenario triggers
// deterministically: units of a chosen duration (stop and shutdown while a
// unit is in flight) and stream events of a chosen size (a stalled client's
// queue fills in well under a second). Product code never sees it; the
// REST flows are tested against the real scenarios.
#ifndef SPIKEFLY_TESTS_SERVER_TEST_TRAINER_H_
#define SPIKEFLY_TESTS_SERVER_TEST_TRAINER_H_

#include <chrono>
#include <stdexcept>
#include <string>
#include <thread>

#include "server/engine/config_error.h"
#include "server/engine/trainer.h"
#include "server/runs/run_manager.h"

namespace spikefly::testing {

class MechanismTrainer : public engine::Trainer {
 public:
  MechanismTrainer(std::uint64_t seed, const nlohmann::json& config, const nlohmann::json& budget) : seed_(seed) {
    for (const auto& [k, v] : config.items()) {
      if (k == "unit_ms") unit_ms_ = v.get<double>();
      else if (k == "event_bytes") event_bytes_ = v.get<int>();
      else if (k == "checkpoint_ms") checkpoint_ms_ = v.get<double>();
      else throw engine::ConfigError("config." + k, "unknown field");
    }
    if (unit_ms_ < 0) throw engine::ConfigError("config.unit_ms", "must be >= 0");
    for (const auto& [k, v] : budget.items()) {
      if (k == "units") total_ = v.get<std::int64_t>();
      else throw engine::ConfigError("budget." + k, "unknown field");
    }
    if (total_ < 1) throw engine::ConfigError("budget.units", "must be >= 1");
  }
  std::string scenario() const override { return "mechanism"; }
  nlohmann::json config() const override {
    return {{"unit_ms", unit_ms_}, {"event_bytes", event_bytes_}, {"seed", seed_}, {"budget", {{"units", total_}}}};
  }
  std::int64_t units_done() const override { return done_; }
  std::int64_t units_total() const override { return total_; }
  nlohmann::json Advance(engine::EventSink& sink) override {
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(unit_ms_));
    ++done_;
    sink.Publish({"episode", {{"unit", done_}, {"payload", std::string(static_cast<std::size_t>(event_bytes_), 'x')}}});
    return {{"loss", 1.0 / static_cast<double>(done_)}, {"reward", static_cast<double>(done_ % 7)}};
  }
  nlohmann::json Summary() const override { return {{"units", done_}}; }
  std::string SaveCheckpoint() const override {
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(checkpoint_ms_));
    return std::to_string(done_);
  }
  void LoadCheckpoint(std::string_view bytes) override { done_ = std::stoll(std::string(bytes)); }
  engine::WeightsExport ExportWeights() const override {
    engine::WeightsExport w;
    w.metadata = {{"scenario", "mechanism"}, {"tau0_ms", 150.0}, {"units_done", done_}};
    w.tensors.push_back({"layer0.weight", {2, 3}, {0.f, 1.f, 2.f, 3.f, 4.f, static_cast<float>(done_)}});
    return w;
  }
  nlohmann::json Evaluate(std::uint64_t seed) const override { return {{"seed", seed}, {"units", done_}}; }

 private:
  std::uint64_t seed_;
  double unit_ms_ = 5.0;
  double checkpoint_ms_ = 0.0;  // how long a checkpoint takes to make
  int event_bytes_ = 100;
  std::int64_t total_ = 50;
  std::int64_t done_ = 0;
};

inline server::EngineHooks MechanismEngine() {
  server::EngineHooks h;
  h.scenarios = [] {
    engine::ScenarioInfo info;
    info.name = "mechanism";
    info.description = "test-only: timed units, sized events";
    info.default_config = {{"unit_ms", 5.0}, {"event_bytes", 100}};
    info.default_budget = {{"units", 50}};
    return std::vector<engine::ScenarioInfo>{info};
  };
  h.make_trainer = [](const std::string& scenario, std::uint64_t seed, const nlohmann::json& config,
                      const nlohmann::json& budget, const engine::WeightsExport*) -> std::unique_ptr<engine::Trainer> {
    if (scenario != "mechanism") throw engine::ConfigError("scenario", "unknown");
    return std::make_unique<MechanismTrainer>(seed, config, budget);
  };
  return h;
}

}  // namespace spikefly::testing

#endif  // SPIKEFLY_TESTS_SERVER_TEST_TRAINER_H_
