// A run's status and the plain view of it that the run manager hands out:
// what GET /runs/{id} shows, without the HTTP layer's links.
#ifndef SPIKEFLY_SERVER_RUNS_RUN_VIEW_H_
#define SPIKEFLY_SERVER_RUNS_RUN_VIEW_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace spikefly::server {

enum class RunStatus { kQueued, kRunning, kStopping, kStopped, kSucceeded, kFailed, kInterrupted };
inline constexpr RunStatus kAllStatuses[] = {RunStatus::kQueued,    RunStatus::kRunning,   RunStatus::kStopping,
                                             RunStatus::kStopped,   RunStatus::kSucceeded, RunStatus::kFailed,
                                             RunStatus::kInterrupted};
std::string_view ToString(RunStatus s);
std::optional<RunStatus> StatusFromString(std::string_view s);
// True while the run holds a training slot (queued, running, stopping).
bool IsActive(RunStatus s);

// One run at one moment.
struct RunView {
  std::string id;
  std::string scenario;
  std::uint64_t seed = 0;
  RunStatus status = RunStatus::kQueued;
  std::string created_at;        // ISO 8601 UTC
  std::string updated_at;        // ISO 8601 UTC, last status change
  std::string config_hash;       // FNV-1a of the resolved config
  std::string init_weights;      // id of the run it started from, or ""
  std::int64_t units_done = 0;
  std::int64_t units_total = 0;
  std::int64_t checkpoint_units = -1;  // units the last checkpoint covers; -1: none
  double units_per_s = 0.0;      // while running
  nlohmann::json latest = nullptr;   // the last metrics row
  nlohmann::json summary = nullptr;  // the trainer's summary once succeeded
  std::string error;             // why it failed or was interrupted, or ""
  std::string sweep;             // the sweep it belongs to, or ""
  nlohmann::json request_config = nlohmann::json::object();  // the config overrides asked for
  bool external = false;         // trained by another process (`spikefly train/sweep --out`):
                                 // followed from its files, not stoppable here
};

// The view as JSON, the shape of the API's run resource minus its links.
nlohmann::json RunViewJson(const RunView& v);

// How runs are rendered into stream messages (the API layer adds its links).
using RunRenderer = std::function<nlohmann::json(const RunView&)>;

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_RUN_VIEW_H_
