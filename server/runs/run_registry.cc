#include "server/runs/run_registry.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <random>

#include "server/runs/run_error.h"
#include "server/runs/utc_time.h"

namespace spikefly::server {

Run::Run(RunRecord r, const StreamOptions& stream_options, StreamCounters& counters)
    : record(std::move(r)),
      config_text(record.resolved_config.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace)),
      stream(record.id, stream_options, counters) {}

RunView Run::ViewLocked() const {
  RunView v;
  v.id = record.id;
  v.scenario = record.scenario;
  v.seed = record.seed;
  v.status = status;
  v.created_at = record.created_at;
  v.updated_at = updated_at;
  v.config_hash = record.config_hash;
  v.init_weights = record.init_weights;
  v.units_done = units_done;
  v.units_total = units_total;
  v.checkpoint_units = checkpoint_units;
  v.units_per_s = units_per_s;
  v.latest = latest;
  v.summary = summary;
  v.error = error;
  v.sweep = record.sweep;
  v.request_config = record.config;
  v.external = external;
  return v;
}

bool ValidRunId(std::string_view id) {
  if (id.empty() || id.size() > 64) return false;
  return std::all_of(id.begin(), id.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_';
  });
}

std::shared_ptr<Run> RunRegistry::TryFind(const std::string& id) const {
  if (!ValidRunId(id)) return nullptr;
  std::lock_guard lock(mu_);
  const auto it = runs_.find(id);
  return it == runs_.end() ? nullptr : it->second;
}

std::shared_ptr<Run> RunRegistry::Find(const std::string& id) const {
  auto run = TryFind(id);
  if (!run) throw RunError(RunErrorKind::kRunNotFound, "no run with id '" + id + "'", "id");
  return run;
}

std::vector<std::shared_ptr<Run>> RunRegistry::All() const {
  std::lock_guard lock(mu_);
  std::vector<std::shared_ptr<Run>> out;
  out.reserve(runs_.size());
  for (const auto& [id, run] : runs_) out.push_back(run);
  return out;
}

void RunRegistry::CheckRoomLocked() const {
  int n = 0;
  for (const auto& [id, run] : runs_) {
    std::lock_guard lock(run->mu);
    n += IsActive(run->status) ? 1 : 0;
  }
  if (n >= max_active_)
    throw RunError(RunErrorKind::kTooManyRuns,
                   "at most " + std::to_string(max_active_) + " runs may be queued or running");
}

void RunRegistry::CheckRoom() const {
  std::lock_guard lock(mu_);
  CheckRoomLocked();
}

void RunRegistry::Add(std::shared_ptr<Run> run) {
  std::lock_guard lock(mu_);
  runs_.emplace(run->record.id, std::move(run));
}

void RunRegistry::AddActive(std::shared_ptr<Run> run) {
  std::lock_guard lock(mu_);
  CheckRoomLocked();
  runs_.emplace(run->record.id, std::move(run));
}

std::shared_ptr<Run> RunRegistry::Remove(const std::string& id) {
  std::lock_guard lock(mu_);
  const auto it = runs_.find(id);
  if (it == runs_.end()) return nullptr;
  auto run = std::move(it->second);
  runs_.erase(it);
  claimed_.insert(id);
  return run;
}

bool RunRegistry::Known(const std::string& id) const {
  std::lock_guard lock(mu_);
  return runs_.count(id) != 0 || claimed_.count(id) != 0;
}

void RunRegistry::Release(const std::string& id) {
  std::lock_guard lock(mu_);
  claimed_.erase(id);
}

std::string RunRegistry::NewId() {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  for (;;) {
    const std::string stamp = NowStamp();
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s-%04llx%04llx", stamp.c_str(),
                  static_cast<unsigned long long>(counter_.fetch_add(1) & 0xffffu),
                  static_cast<unsigned long long>(rng() & 0xffffu));
    std::lock_guard lock(mu_);
    if (runs_.count(buf) == 0 && claimed_.insert(buf).second) return buf;
  }
}

}  // namespace spikefly::server
