#include "server/runs/sweeps.h"

#include <chrono>
#include <iostream>
#include <random>
#include <stdexcept>

#include "server/engine/config_error.h"
#include "server/runs/utc_time.h"

namespace spikefly::server {
namespace {

using nlohmann::json;

std::string NewSweepId() {
  const std::string stamp = NowStamp();
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  char buf[64];
  std::snprintf(buf, sizeof buf, "sweep-%s-%06llx", stamp.c_str(), static_cast<unsigned long long>(rng() & 0xffffffu));
  return buf;
}

// "grid.snn.alpha: value 2: ..." -> "grid.snn.alpha".
std::string FieldOf(const std::string& message) {
  const auto colon = message.find(": ");
  if (colon == std::string::npos || colon == 0 || message.find(' ') < colon) return {};
  return message.substr(0, colon);
}

}  // namespace

SweepService::SweepService(RunManager& manager) : manager_(manager), dir_(manager.options().data_dir / "sweeps") {
  Load();
  thread_ = std::thread([this] { TopUpLoop(); });
}

SweepService::~SweepService() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void SweepService::Load() {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
    if (!entry.is_directory()) continue;
    try {
      const auto text = ReadFile(entry.path() / "sweep.json");
      if (!text) continue;
      Sweep s;
      s.record = json::parse(*text);
      s.spec = engine::SweepSpecFromRecord(s.record);
      s.points = engine::ExpandSweep(s.spec);
      for (const json& r : s.record.value("runs", json::array())) s.runs.push_back(r.get<std::string>());
      s.csv_written = std::filesystem::exists(entry.path() / "sweep.csv");
      const std::string id = s.record.value("id", entry.path().filename().string());
      sweeps_.emplace(id, std::move(s));
    } catch (const std::exception& e) {
      std::cerr << "spikefly: skipping sweep folder " << entry.path() << ": " << e.what() << "\n";
    }
  }
}

json SweepService::Create(const json& request) {
  engine::SweepSpec spec;
  std::vector<engine::SweepPoint> points;
  try {
    spec = engine::SweepSpecFromJson(request);
    points = engine::ExpandSweep(spec);
  } catch (const engine::ConfigError& e) {
    const std::string& field = e.field();
    throw RunError(field == "scenario" ? RunErrorKind::kUnknownScenario : RunErrorKind::kInvalidSweep, e.what(),
                   field.empty() ? "body" : field);
  } catch (const std::invalid_argument& e) {
    const std::string field = FieldOf(e.what());
    throw RunError(field == "scenario" ? RunErrorKind::kUnknownScenario : RunErrorKind::kInvalidSweep, e.what(),
                   field.empty() ? "body" : field);
  }
  Sweep s;
  s.spec = spec;
  s.points = std::move(points);
  std::string id;
  {
    std::lock_guard lock(mu_);
    do {
      id = NewSweepId();
    } while (sweeps_.count(id) != 0);
  }
  s.record = engine::SweepRecordJson(id, spec, {}, NowIso());
  std::filesystem::create_directories(Dir(id));
  Persist(s);
  std::lock_guard lock(mu_);
  auto& kept = sweeps_.emplace(id, std::move(s)).first->second;
  TopUp(kept);
  json out = kept.record;
  const json st = Status(kept, nullptr);
  out["status"] = st["state"];
  out["counts"] = st["counts"];
  out["points"] = kept.points.size();
  return out;
}

void SweepService::TopUp(Sweep& s) {
  while (s.runs.size() < s.points.size() && manager_.HasRoom()) {
    const engine::SweepPoint& p = s.points[s.runs.size()];
    RunManager::CreateRequest c;
    c.scenario = s.spec.scenario;
    c.seed = p.seed;
    c.config = p.config;
    c.budget = s.spec.budget;
    c.sweep = s.record["id"].get<std::string>();
    try {
      s.runs.push_back(manager_.Create(c).id);
    } catch (const RunError& e) {
      if (e.kind() == RunErrorKind::kTooManyRuns) break;  // the limit filled up meanwhile: later
      s.record["error"] = e.what();
      s.runs.push_back("");  // the point is skipped, the rest go on
    }
    s.record["runs"] = s.runs;
    Persist(s);
  }
}

void SweepService::TopUpLoop() {
  std::unique_lock lock(mu_);
  while (!stopping_) {
    cv_.wait_for(lock, std::chrono::milliseconds(250));
    if (stopping_) break;
    for (auto& [id, s] : sweeps_) {
      TopUp(s);
      if (s.csv_written || s.runs.size() < s.points.size()) continue;
      // Every run has ended: sweep.csv with their summaries.
      std::vector<json> summaries;
      bool ended = true;
      for (const std::string& r : s.runs) {
        json summary = nullptr;
        try {
          if (!r.empty()) {
            const RunDetail d = manager_.Get(r);
            if (IsActive(d.view.status)) ended = false;
            summary = d.view.summary;
          }
        } catch (const RunError&) {
        }
        summaries.push_back(summary);
      }
      if (!ended) continue;
      try {
        WriteFileAtomic(Dir(id) / "sweep.csv", engine::SweepCsv(s.spec, s.points, s.runs, summaries));
        s.csv_written = true;
      } catch (const std::exception& e) {
        std::cerr << "spikefly: " << e.what() << "\n";
        s.csv_written = true;  // not retried every 250 ms
      }
    }
  }
}

void SweepService::Persist(const Sweep& s) const {
  WriteFileAtomic(Dir(s.record["id"].get<std::string>()) / "sweep.json", s.record.dump(2));
}

json SweepService::Status(const Sweep& s, json* table) const {
  std::map<std::string, int> counts;
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    const engine::SweepPoint& p = s.points[i];
    std::string status = "waiting";
    json summary = nullptr;
    const std::string run = i < s.runs.size() ? s.runs[i] : "";
    if (i < s.runs.size()) {
      status = "failed";  // its run could not be created
      try {
        if (!run.empty()) {
          const RunDetail d = manager_.Get(run);
          status = std::string(ToString(d.view.status));
          summary = d.view.summary.is_object() ? d.view.summary : d.view.latest;
        }
      } catch (const RunError&) {
        status = "deleted";
      }
    }
    ++counts[status];
    if (table)
      table->push_back({{"run", run.empty() ? json(nullptr) : json(run)}, {"seed", p.seed}, {"point", p.varied},
                        {"status", status}, {"summary", summary}});
  }
  const int active = counts["queued"] + counts["running"] + counts["stopping"] + counts["waiting"];
  const std::string overall = active > 0 ? "running" : counts["succeeded"] == static_cast<int>(s.points.size()) ? "succeeded" : "ended";
  json c = json::object();
  for (const auto& [k, v] : counts)
    if (v > 0) c[k] = v;
  return {{"state", overall}, {"counts", c}};
}

json SweepService::List() const {
  std::lock_guard lock(mu_);
  json out = json::array();
  for (const auto& [id, s] : sweeps_) {
    const json st = Status(s, nullptr);
    out.push_back({{"id", id}, {"scenario", s.spec.scenario}, {"created_at", s.record.value("created_at", "")},
                   {"runs", s.runs}, {"points", s.points.size()}, {"status", st["state"]}, {"counts", st["counts"]}});
  }
  return out;
}

json SweepService::Get(const std::string& id) const {
  std::lock_guard lock(mu_);
  const auto it = sweeps_.find(id);
  if (it == sweeps_.end()) throw RunError(RunErrorKind::kSweepNotFound, "no sweep " + id, "id");
  json table = json::array();
  const json st = Status(it->second, &table);
  json out = it->second.record;
  out["points"] = it->second.points.size();
  out["status"] = st["state"];
  out["counts"] = st["counts"];
  out["table"] = std::move(table);
  return out;
}

void SweepService::Delete(const std::string& id) {
  std::vector<std::string> runs;
  {
    std::lock_guard lock(mu_);
    const auto it = sweeps_.find(id);
    if (it == sweeps_.end()) throw RunError(RunErrorKind::kSweepNotFound, "no sweep " + id, "id");
    runs = it->second.runs;
    sweeps_.erase(it);
  }
  for (const std::string& r : runs) {
    if (r.empty()) continue;
    try {
      manager_.Delete(r);
    } catch (const RunError&) {
    }
  }
  std::error_code ec;
  std::filesystem::remove_all(Dir(id), ec);
}

}  // namespace spikefly::server
