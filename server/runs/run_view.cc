#include "server/runs/run_view.h"

namespace spikefly::server {

std::string_view ToString(RunStatus s) {
  switch (s) {
    case RunStatus::kQueued: return "queued";
    case RunStatus::kRunning: return "running";
    case RunStatus::kStopping: return "stopping";
    case RunStatus::kStopped: return "stopped";
    case RunStatus::kSucceeded: return "succeeded";
    case RunStatus::kFailed: return "failed";
    case RunStatus::kInterrupted: return "interrupted";
  }
  return "unknown";
}

std::optional<RunStatus> StatusFromString(std::string_view s) {
  for (const RunStatus st : kAllStatuses)
    if (ToString(st) == s) return st;
  return std::nullopt;
}

bool IsActive(RunStatus s) {
  return s == RunStatus::kQueued || s == RunStatus::kRunning || s == RunStatus::kStopping;
}

nlohmann::json RunViewJson(const RunView& v) {
  using nlohmann::json;
  json eta = nullptr;
  if (v.status == RunStatus::kRunning && v.units_per_s > 0)
    eta = static_cast<double>(v.units_total - v.units_done) / v.units_per_s;
  return {{"id", v.id},
          {"scenario", v.scenario},
          {"seed", v.seed},
          {"status", ToString(v.status)},
          {"created_at", v.created_at},
          {"updated_at", v.updated_at},
          {"config_hash", v.config_hash},
          {"init_weights", v.init_weights.empty() ? json(nullptr) : json(v.init_weights)},
          {"progress",
           {{"units_done", v.units_done},
            {"units_total", v.units_total},
            {"fraction", v.units_total > 0 ? static_cast<double>(v.units_done) / static_cast<double>(v.units_total) : 0.0}}},
          {"checkpoint_units", v.checkpoint_units},
          {"units_per_s", v.units_per_s},
          {"eta_s", eta},
          {"latest_metrics", v.latest},
          {"summary", v.summary},
          {"error", v.error.empty() ? json(nullptr) : json(v.error)},
          {"sweep", v.sweep.empty() ? json(nullptr) : json(v.sweep)},
          {"request", {{"config", v.request_config}}},
          {"external", v.external}};
}

}  // namespace spikefly::server
