// The training engine's face to its drivers (the CLI and the HTTP server):
// a Trainer advances one run of one scenario a unit at a time (a gridworld
// sweep, a batch of Bullet episodes), reports metrics and stream events,
// checkpoints, exports and evaluates its weights. It knows nothing of HTTP
// or sockets; nlohmann::json is its exchange format.
#ifndef SPIKEFLY_SERVER_ENGINE_TRAINER_H_
#define SPIKEFLY_SERVER_ENGINE_TRAINER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace spikefly::engine {

class Executor;

// One named tensor of exported weights: float32, row-major.
struct Tensor {
  std::string name;             // e.g. "critic.layer0.weight"
  std::vector<std::int64_t> shape;  // e.g. {10, 25} = (n_out x n_in)
  std::vector<float> data;      // row-major, size = product of shape
};

// Trained weights with what a reader needs to rebuild the network: the
// timing semantics (tau0_ms, theta, v_reset, tau_r_ms, i_dc, window_ms,
// tau_v_ms, dt_ms), the scenario, the layer shapes and the decoding.
struct WeightsExport {
  nlohmann::json metadata;  // flat-ish JSON object, stored as safetensors __metadata__
  std::vector<Tensor> tensors;
};

// A message for the run's live stream. `type` is one of "iteration",
// "episode", "curve", "raster", "value_map", ...; `data` its JSON payload.
struct Event {
  std::string type;
  nlohmann::json data;
};

// Receives stream events while a trainer advances. Publish must not block
// (the server queues with a bound and drops for slow clients).
class EventSink {
 public:
  virtual ~EventSink() = default;
  virtual void Publish(Event event) = 0;
};

// One training run. Not thread-safe: one caller advances it at a time; it may
// use the engine's worker pool inside Advance.
class Trainer {
 public:
  virtual ~Trainer() = default;

  // Scenario name ("gridworld", "ball", "window").
  virtual std::string scenario() const = 0;
  // The fully resolved configuration (defaults + overrides + seed + budget).
  virtual nlohmann::json config() const = 0;
  // Units done and planned (iterations or episodes).
  virtual std::int64_t units_done() const = 0;
  virtual std::int64_t units_total() const = 0;
  bool finished() const { return units_done() >= units_total(); }

  // Runs one unit; returns its metrics row (a flat JSON object of numbers,
  // the same columns every unit) and publishes stream events to sink.
  virtual nlohmann::json Advance(EventSink& sink) = 0;

  // The final summary (what `spikefly train` prints on its last line).
  virtual nlohmann::json Summary() const = 0;

  // Complete state to resume from (weights, counters, RNG positions);
  // LoadCheckpoint(SaveCheckpoint()) continues exactly where it left off.
  virtual std::string SaveCheckpoint() const = 0;
  virtual void LoadCheckpoint(std::string_view bytes) = 0;

  virtual WeightsExport ExportWeights() const = 0;
  // Evaluates the current weights (held-out episodes for `seed`).
  virtual nlohmann::json Evaluate(std::uint64_t seed) const = 0;

  // Runs the trainer's parallel work on `executor` (a server's one pool,
  // which outlives the trainer) instead of threads of its own; nullptr goes
  // back to its own. Results do not change. Trainers without parallel work
  // ignore it.
  virtual void UseExecutor(Executor* executor) { (void)executor; }
};

// A scenario the engine can train, with its complete default configuration.
struct ScenarioInfo {
  std::string name;
  std::string description;
  nlohmann::json default_config;  // every parameter struct, with defaults
  nlohmann::json default_budget;  // e.g. {"iterations": 200}
  // The fields a form offers first (paths into default_config, e.g. "snn.alpha").
  std::vector<std::string> key_fields;
  // The allowed values of string fields, {path: [values]}.
  nlohmann::json choices;
  // Every field's one-line description (from its VisitFields comment), {path: text}.
  nlohmann::json field_help;
};

// Every scenario the engine can train.
std::vector<ScenarioInfo> Scenarios();

// Creates a run. `config` holds overrides of default_config, `budget`
// overrides default_budget; `init` optionally starts from exported weights.
// Unknown fields and bad values throw engine::ConfigError (config_error.h)
// whose field is a path in these arguments: "config.lif.tau0_ms",
// "budget.episodes", "init_weights" or "scenario".
std::unique_ptr<Trainer> MakeTrainer(const std::string& scenario, std::uint64_t seed,
                                     const nlohmann::json& config, const nlohmann::json& budget,
                                     const WeightsExport* init = nullptr);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_TRAINER_H_
