// Window crossing end to end (paper §4.2): the spiking actor trained on the
// gridworld with destination (2, 2) (the GridworldTrainer and its preset)
// drives the UAV from the camera image: OpenCV perception gives the grid
// state, the actor's first spike picks the move, the UAV flies it, and once
// centred it flies forward through the window.
#ifndef SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_
#define SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "scenarios/window_crossing.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/trainer.h"

namespace spikefly::engine {

struct WindowConfig {
  GridworldConfig gridworld;              // the actor's training; destination forced to (2, 2)
  scenarios::WindowCrossingParams scenario;
  int placements = 200;                   // window placements of an evaluation
};
nlohmann::json ToJson(const WindowConfig& c);
// Defaults overridden by {"gridworld": {gridworld config}, "scenario": {groups}, "placements": N}.
WindowConfig WindowConfigFromJson(const nlohmann::json& overrides);

// Flies `placements` placements drawn from `seed` with the actor's greedy
// move (its first spike). JSON: success_rate, mean_moves, optimal_moves_rate
// (of all placements: crossed with the Manhattan-optimal number of moves),
// perception_error_rate (decisions whose perceived state was not the
// geometric one), window_lost (placements where perception found nothing).
nlohmann::json EvaluateWindow(const snn::ActorCritic& agent, const scenarios::Gridworld& grid,
                              const scenarios::WindowCrossingParams& p, std::uint64_t seed, int placements);

class WindowTrainer final : public Trainer {
 public:
  WindowTrainer(std::uint64_t seed, const WindowConfig& config, std::int64_t iterations);

  std::string scenario() const override { return "window"; }
  nlohmann::json config() const override;
  std::int64_t units_done() const override { return grid_.units_done(); }
  std::int64_t units_total() const override { return grid_.units_total(); }
  nlohmann::json Advance(EventSink& sink) override { return grid_.Advance(sink); }
  nlohmann::json Summary() const override;
  std::string SaveCheckpoint() const override { return grid_.SaveCheckpoint(); }
  void LoadCheckpoint(std::string_view bytes) override { grid_.LoadCheckpoint(bytes); }
  WeightsExport ExportWeights() const override;
  nlohmann::json Evaluate(std::uint64_t seed) const override;
  void ImportWeights(const WeightsExport& w) { grid_.ImportWeights(w); }

 private:
  std::uint64_t seed_;
  WindowConfig config_;
  GridworldTrainer grid_;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_WINDOW_TRAINER_H_
