#include "server/http/run_manager.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <ctime>
#include <iostream>
#include <random>
#include <stdexcept>
#include <utility>

#include "server/engine/safetensors.h"
#include "server/http/problem.h"

namespace spikefly::server {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

std::string NowIso() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string NewRunId(std::uint64_t counter) {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &tm);
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s-%04llx%04llx", stamp,
                static_cast<unsigned long long>(counter & 0xffffu),
                static_cast<unsigned long long>(rng() & 0xffffu));
  return buf;
}

// Run ids are folder names: letters, digits, '-' and '_' only.
bool ValidRunId(std::string_view id) {
  if (id.empty() || id.size() > 64) return false;
  return std::all_of(id.begin(), id.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_';
  });
}

std::optional<RunStatus> StatusFromString(std::string_view s) {
  for (const RunStatus st : kAllStatuses)
    if (ToString(st) == s) return st;
  return std::nullopt;
}

// "field: reason" from the engine -> the field.
std::string FieldOf(const std::string& message) {
  const auto colon = message.find(": ");
  if (colon == std::string::npos || colon == 0 || message.find(' ') < colon) return {};
  return message.substr(0, colon);
}

struct Bucket {
  double tokens = 0.0;
  Clock::time_point last{};
  std::int64_t dropped = 0;
};

}  // namespace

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

bool IsActive(RunStatus s) {
  return s == RunStatus::kQueued || s == RunStatus::kRunning || s == RunStatus::kStopping;
}

struct RunManager::Run {
  RunRecord record;
  std::string config_text;  // record.resolved_config serialised once

  // State seen by the network side; short critical sections only.
  mutable std::mutex mu;
  RunStatus status = RunStatus::kQueued;
  std::int64_t units_done = 0;
  std::int64_t units_total = 0;
  std::int64_t checkpoint_units = -1;
  json latest = nullptr;
  json summary = nullptr;
  std::string error;
  std::string updated_at;
  bool stop_requested = false;
  bool deleted = false;
  // Every curve_stride-th metrics row as (unit, JSON text), bounded by
  // options.curve_points; kept serialised so a snapshot is a concatenation.
  std::vector<std::pair<std::int64_t, std::string>> curve;
  std::int64_t curve_stride = 1;
  std::vector<json> pending_rows;  // rows not yet streamed
  Clock::time_point last_metrics_flush{};
  std::map<std::string, Bucket> buckets;
  std::vector<std::shared_ptr<StreamClient>> clients;
  Clock::time_point rate_start{};
  std::int64_t rate_units_start = 0;
  double units_per_s = 0.0;

  // The trainer and its files; held for a whole unit by the worker.
  std::mutex trainer_mu;
  std::unique_ptr<engine::Trainer> trainer;
  MetricsLog log;
  Clock::time_point last_checkpoint{};
  Clock::time_point last_log_flush{};
};

// Forwards a trainer's events to the run's stream clients, rate-limited per
// event type. Called on training threads; never blocks on a socket.
class RunManager::Sink : public engine::EventSink {
 public:
  Sink(RunManager& manager, Run& run) : manager_(manager), run_(run) {}

  void Publish(engine::Event event) override {
    manager_.events_total_.fetch_add(1, std::memory_order_relaxed);
    if (event.type == "episode") manager_.episodes_total_.fetch_add(1, std::memory_order_relaxed);
    std::lock_guard lock(run_.mu);
    Bucket& b = run_.buckets[event.type];
    const auto now = Clock::now();
    const double rate = manager_.options_.stream_events_per_s;
    const double burst = manager_.options_.stream_event_burst;
    b.tokens = b.last == Clock::time_point{}
                   ? burst
                   : std::min(burst, b.tokens + rate * std::chrono::duration<double>(now - b.last).count());
    b.last = now;
    if (b.tokens < 1.0) {
      ++b.dropped;
      manager_.events_dropped_.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    b.tokens -= 1.0;
    if (run_.clients.empty()) return;
    json msg{{"type", event.type}, {"run", run_.record.id}, {"data", std::move(event.data)}};
    if (b.dropped > 0) msg["dropped_before"] = b.dropped;
    b.dropped = 0;
    manager_.Broadcast(run_, msg);
  }

 private:
  RunManager& manager_;
  Run& run_;
};

RunManager::RunManager(RunManagerOptions options, EngineHooks engine)
    : options_(std::move(options)), engine_(std::move(engine)), store_(options_.data_dir) {
  if (options_.workers < 1) throw std::invalid_argument("workers: must be at least 1");
  episode_pool_ = std::make_unique<engine::TaskPool>(options_.workers);
  scenarios_ = engine_.scenarios();
  for (StoredRun& s : store_.LoadAll()) {
    auto run = std::make_shared<Run>();
    run->record = std::move(s.record);
    run->config_text = run->record.resolved_config.dump(-1, ' ', false, json::error_handler_t::replace);
    const json& st = s.status;
    RunStatus status = RunStatus::kInterrupted;
    if (st.contains("status") && st["status"].is_string())
      status = StatusFromString(st["status"].get<std::string>()).value_or(RunStatus::kInterrupted);
    run->units_total = st.value("units_total", std::int64_t{0});
    run->checkpoint_units = s.checkpoint_units.value_or(-1);
    run->units_done = std::max<std::int64_t>(0, run->checkpoint_units);
    run->summary = st.value("summary", json(nullptr));
    run->error = st.value("error", "");
    run->updated_at = st.value("updated_at", "");
    const auto rows = store_.ReadMetrics(run->record.id, run->units_done);
    for (const json& row : rows) AddCurveRow(*run, row);
    if (!rows.empty()) run->latest = rows.back();
    run->status = status;
    if (IsActive(status)) {
      // The server went away while this run trained: it resumes from its last checkpoint.
      run->status = RunStatus::kInterrupted;
      run->error = {};
      PersistStatus(*run);
    }
    runs_.emplace(run->record.id, std::move(run));
  }
  workers_running_ = options_.workers;
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

RunManager::~RunManager() { Shutdown(std::chrono::seconds(10)); }

bool RunManager::Submit(std::function<void()> job) {
  {
    std::lock_guard lock(queue_mu_);
    if (stopping_) return false;
    jobs_.push_back(std::move(job));
  }
  queue_cv_.notify_one();
  return true;
}

void RunManager::Enqueue(std::shared_ptr<Run> run) {
  {
    std::lock_guard lock(queue_mu_);
    ready_.push_back(std::move(run));
  }
  queue_cv_.notify_one();
}

void RunManager::WorkerLoop() {
  for (;;) {
    std::function<void()> job;
    std::shared_ptr<Run> run;
    {
      std::unique_lock lock(queue_mu_);
      queue_cv_.wait(lock, [&] { return stopping_ || !jobs_.empty() || !ready_.empty(); });
      if (stopping_) break;
      if (!jobs_.empty()) {
        job = std::move(jobs_.front());
        jobs_.pop_front();
      } else {
        run = std::move(ready_.front());
        ready_.pop_front();
      }
    }
    if (job) {
      job();  // jobs catch their own errors and answer their requester
    } else {
      Step(run);
    }
  }
  std::lock_guard lock(exit_mu_);
  --workers_running_;
  exit_cv_.notify_all();
}

std::shared_ptr<RunManager::Run> RunManager::Find(const std::string& id) const {
  if (ValidRunId(id)) {
    std::lock_guard lock(runs_mu_);
    const auto it = runs_.find(id);
    if (it != runs_.end()) return it->second;
  }
  throw ApiError(404, "run_not_found", "no run with id '" + id + "'", "id");
}

int RunManager::ActiveRuns() const {
  int n = 0;
  for (const auto& [id, run] : runs_) {
    std::lock_guard lock(run->mu);
    n += IsActive(run->status) ? 1 : 0;
  }
  return n;
}

void RunManager::EnsureTrainer(Run& run) {
  if (run.trainer) return;
  std::optional<engine::WeightsExport> init;
  if (!run.record.init_weights.empty()) {
    const auto bytes = store_.ReadInitWeights(run.record.id);
    if (!bytes) throw std::runtime_error("init.safetensors of run " + run.record.id + " is missing");
    init = engine::ReadSafetensors(*bytes);
  }
  auto trainer = engine_.make_trainer(run.record.scenario, run.record.seed, run.record.config, run.record.budget,
                                      init ? &*init : nullptr);
  trainer->UseExecutor(episode_pool_.get());
  if (const auto ckpt = store_.ReadCheckpoint(run.record.id)) {
    trainer->LoadCheckpoint(ckpt->bytes);
    if (trainer->units_done() != ckpt->units_done)
      throw std::runtime_error("checkpoint of run " + run.record.id + " does not restore its unit count");
  }
  run.trainer = std::move(trainer);
  if (!run.log.is_open()) run.log = MetricsLog(store_.RunDir(run.record.id) / "metrics.jsonl");
}

void RunManager::CheckpointLocked(Run& run) {
  run.log.Flush();  // the rows this checkpoint covers reach the file first
  run.last_log_flush = Clock::now();
  Checkpoint c{run.trainer->units_done(), run.trainer->SaveCheckpoint()};
  store_.WriteCheckpoint(run.record.id, c);
  run.last_checkpoint = Clock::now();
  std::lock_guard lock(run.mu);
  run.checkpoint_units = c.units_done;
}

void RunManager::PersistStatus(Run& run) {
  if (run.deleted) return;
  run.updated_at = NowIso();
  json st{{"status", ToString(run.status)},
          {"units_done", run.units_done},
          {"units_total", run.units_total},
          {"checkpoint_units", run.checkpoint_units},
          {"error", run.error},
          {"summary", run.summary},
          {"updated_at", run.updated_at}};
  try {
    store_.WriteStatus(run.record.id, st);
  } catch (const std::exception& e) {
    std::cerr << "spikefly: " << e.what() << "\n";
  }
}

void RunManager::SetStatus(Run& run, RunStatus status, std::string error) {
  if (status == RunStatus::kRunning && run.status != RunStatus::kRunning) {
    run.rate_start = Clock::now();
    run.rate_units_start = run.units_done;
  }
  run.status = status;
  run.error = std::move(error);
  PersistStatus(run);
  Broadcast(run, {{"type", "status"}, {"run", RunJson(run)}});
}

void RunManager::Broadcast(Run& run, const json& message) {
  if (run.clients.empty()) return;
  auto text = std::make_shared<const std::string>(message.dump(-1, ' ', false, json::error_handler_t::replace));
  std::erase_if(run.clients, [&](const std::shared_ptr<StreamClient>& c) { return !c->Offer(text); });
}

void RunManager::FlushMetrics(Run& run) {
  run.last_metrics_flush = Clock::now();
  if (run.pending_rows.empty()) return;
  // A browser plots these: thin a fast run's rows evenly, always keeping the
  // newest; the full table is at /metrics.
  const std::size_t n = run.pending_rows.size();
  const std::size_t keep = std::min(n, std::max<std::size_t>(options_.metrics_batch_rows, 1));
  json rows = json::array();
  for (std::size_t i = 0; i < keep; ++i) rows.push_back(std::move(run.pending_rows[n - 1 - (keep - 1 - i) * n / keep]));
  run.pending_rows.clear();
  json msg{{"type", "metrics"}, {"run", run.record.id}, {"rows", std::move(rows)}};
  if (keep < n) msg["rows_skipped"] = n - keep;
  Broadcast(run, msg);
}

void RunManager::AddCurveRow(Run& run, const json& row) {
  const std::int64_t unit = row.value("unit", std::int64_t{0});
  if (unit % run.curve_stride != 0) return;
  run.curve.emplace_back(unit, row.dump(-1, ' ', false, json::error_handler_t::replace));
  if (run.curve.size() >= std::max<std::size_t>(options_.curve_points, 2)) {
    // Keep the curve bounded: halve its resolution.
    run.curve_stride *= 2;
    std::erase_if(run.curve, [&](const auto& r) { return r.first % run.curve_stride != 0; });
  }
}

json RunManager::RunJson(const Run& run) const {
  const std::string& id = run.record.id;
  const std::string base = "/api/v1/runs/" + id;
  json eta = nullptr;
  if (run.status == RunStatus::kRunning && run.units_per_s > 0)
    eta = static_cast<double>(run.units_total - run.units_done) / run.units_per_s;
  return {{"id", id},
          {"scenario", run.record.scenario},
          {"seed", run.record.seed},
          {"status", ToString(run.status)},
          {"created_at", run.record.created_at},
          {"updated_at", run.updated_at},
          {"config_hash", run.record.config_hash},
          {"init_weights", run.record.init_weights.empty() ? json(nullptr) : json(run.record.init_weights)},
          {"progress",
           {{"units_done", run.units_done},
            {"units_total", run.units_total},
            {"fraction", run.units_total > 0 ? static_cast<double>(run.units_done) / run.units_total : 0.0}}},
          {"checkpoint_units", run.checkpoint_units},
          {"units_per_s", run.units_per_s},
          {"eta_s", eta},
          {"latest_metrics", run.latest},
          {"summary", run.summary},
          {"error", run.error.empty() ? json(nullptr) : json(run.error)},
          {"links",
           {{"self", base},
            {"stream", base + "/stream"},
            {"metrics", base + "/metrics"},
            {"weights", base + "/weights"}}}};
}

void RunManager::Step(const std::shared_ptr<Run>& run) {
  std::lock_guard tl(run->trainer_mu);
  {
    std::lock_guard lock(run->mu);
    if (run->deleted || !IsActive(run->status)) return;
  }
  try {
    EnsureTrainer(*run);
  } catch (const std::exception& e) {
    std::lock_guard lock(run->mu);
    SetStatus(*run, RunStatus::kFailed, std::string("cannot restore the run: ") + e.what());
    return;
  }
  bool stop = false;
  {
    std::lock_guard lock(run->mu);
    stop = run->stop_requested;
    if (!stop && run->status == RunStatus::kQueued) SetStatus(*run, RunStatus::kRunning);
  }
  engine::Trainer& trainer = *run->trainer;
  bool finished = trainer.finished();
  json stored = nullptr;
  if (!stop && !finished) {
    Sink sink(*this, *run);
    json row;
    try {
      row = trainer.Advance(sink);
    } catch (const std::exception& e) {
      std::lock_guard lock(run->mu);
      SetStatus(*run, RunStatus::kFailed, std::string("training failed: ") + e.what());
      return;
    }
    stored = json{{"unit", trainer.units_done()}};
    if (row.is_object())
      for (auto& [k, v] : row.items()) stored[k] = std::move(v);
    units_total_.fetch_add(1, std::memory_order_relaxed);
    finished = trainer.finished();
    {
      std::lock_guard lock(run->mu);
      if (run->deleted) return;
      stop = run->stop_requested;
    }
    run->log.Append(stored);
    if (Clock::now() - run->last_log_flush >= std::chrono::duration<double>(options_.metrics_flush_s)) {
      run->log.Flush();
      run->last_log_flush = Clock::now();
    }
  }
  const bool due = Clock::now() - run->last_checkpoint >= std::chrono::duration<double>(options_.checkpoint_interval_s);
  json summary = nullptr;
  try {
    if (finished || stop || due) CheckpointLocked(*run);
    if (finished) summary = trainer.Summary();
  } catch (const std::exception& e) {
    std::lock_guard lock(run->mu);
    SetStatus(*run, RunStatus::kFailed, std::string("cannot checkpoint: ") + e.what());
    return;
  }
  bool requeue = false;
  {
    std::lock_guard lock(run->mu);
    run->units_done = trainer.units_done();
    run->units_total = trainer.units_total();
    const double elapsed = std::chrono::duration<double>(Clock::now() - run->rate_start).count();
    if (elapsed > 0) run->units_per_s = static_cast<double>(run->units_done - run->rate_units_start) / elapsed;
    if (!stored.is_null()) {
      run->latest = stored;
      AddCurveRow(*run, stored);
      if (!run->clients.empty()) run->pending_rows.push_back(std::move(stored));
    }
    if (finished) {
      FlushMetrics(*run);
      run->summary = std::move(summary);
      run->units_per_s = 0.0;
      SetStatus(*run, RunStatus::kSucceeded);
    } else if (stop) {
      FlushMetrics(*run);
      run->units_per_s = 0.0;
      SetStatus(*run, RunStatus::kStopped);
    } else {
      if (Clock::now() - run->last_metrics_flush >= std::chrono::duration<double>(options_.metrics_batch_s))
        FlushMetrics(*run);
      requeue = true;
    }
  }
  if (requeue) Enqueue(run);
}

json RunManager::Create(const CreateRequest& req) {
  const auto sc = std::find_if(scenarios_.begin(), scenarios_.end(),
                               [&](const engine::ScenarioInfo& s) { return s.name == req.scenario; });
  if (sc == scenarios_.end())
    throw ApiError(422, "unknown_scenario", "no scenario named '" + req.scenario + "'", "scenario");
  {
    std::lock_guard lock(runs_mu_);
    if (ActiveRuns() >= options_.max_active_runs)
      throw ApiError(429, "too_many_runs",
                     "at most " + std::to_string(options_.max_active_runs) + " runs may be queued or running");
  }
  std::optional<engine::WeightsExport> init;
  std::string init_bytes;
  if (!req.init_weights.empty()) {
    try {
      init = Weights(req.init_weights);
    } catch (const ApiError& e) {
      if (e.status() == 404) throw ApiError(422, "unknown_run", e.what(), "init_weights");
      throw;
    }
    init_bytes = engine::WriteSafetensors(*init);
  }
  std::unique_ptr<engine::Trainer> trainer;
  try {
    trainer = engine_.make_trainer(req.scenario, req.seed, req.config, req.budget, init ? &*init : nullptr);
    trainer->UseExecutor(episode_pool_.get());
  } catch (const std::invalid_argument& e) {
    // The field as a path in the request body: config.lif.tau0_ms, budget.iterations.
    std::string field = FieldOf(e.what());
    if (field == "scenario") throw ApiError(422, "unknown_scenario", e.what(), field);
    if (!field.empty() && !field.starts_with("config") && !field.starts_with("budget") && field != "init_weights" &&
        !field.starts_with("tensors"))
      field = "config." + field;
    if (field.starts_with("tensors")) field = "init_weights";
    throw ApiError(422, "invalid_config", e.what(), field);
  } catch (const nlohmann::json::exception& e) {
    throw ApiError(422, "invalid_config", e.what(), "config");
  }
  auto run = std::make_shared<Run>();
  RunRecord& r = run->record;
  r.scenario = req.scenario;
  r.seed = req.seed;
  r.config = req.config;
  r.budget = req.budget;
  r.resolved_config = trainer->config();
  r.config_hash = ConfigHash(r.resolved_config);
  run->config_text = r.resolved_config.dump(-1, ' ', false, json::error_handler_t::replace);
  r.init_weights = req.init_weights;
  r.created_at = NowIso();
  {
    std::lock_guard lock(runs_mu_);
    do {
      r.id = NewRunId(id_counter_.fetch_add(1));
    } while (runs_.count(r.id) != 0);
  }
  store_.Create(r, init ? &init_bytes : nullptr);
  {
    std::lock_guard tl(run->trainer_mu);
    run->trainer = std::move(trainer);
    run->log = MetricsLog(store_.RunDir(r.id) / "metrics.jsonl");
    CheckpointLocked(*run);  // so that a crash before the first periodic checkpoint still resumes
  }
  json out;
  {
    std::lock_guard lock(run->mu);
    run->units_done = run->trainer->units_done();
    run->units_total = run->trainer->units_total();
    run->status = RunStatus::kQueued;
    PersistStatus(*run);
    out = RunJson(*run);
  }
  {
    std::lock_guard lock(runs_mu_);
    if (ActiveRuns() >= options_.max_active_runs) {
      store_.Remove(r.id);
      throw ApiError(429, "too_many_runs",
                     "at most " + std::to_string(options_.max_active_runs) + " runs may be queued or running");
    }
    runs_.emplace(r.id, run);
  }
  Enqueue(run);
  return out;
}

json RunManager::Resume(const std::string& id) {
  const auto run = Find(id);
  std::lock_guard tl(run->trainer_mu);
  {
    std::lock_guard lock(run->mu);
    if (IsActive(run->status) || run->status == RunStatus::kSucceeded)
      throw ApiError(409, "run_not_resumable",
                     "run " + id + " is " + std::string(ToString(run->status)) + "; only stopped, interrupted or failed runs resume",
                     "status");
  }
  {
    std::lock_guard lock(runs_mu_);
    if (ActiveRuns() >= options_.max_active_runs)
      throw ApiError(429, "too_many_runs",
                     "at most " + std::to_string(options_.max_active_runs) + " runs may be queued or running");
  }
  // Always continue from the checkpoint, dropping metric rows written after it.
  run->trainer.reset();
  run->log.Close();
  std::int64_t units = 0;
  try {
    const auto ckpt = store_.ReadCheckpoint(id);
    units = ckpt ? ckpt->units_done : 0;
    store_.TruncateMetrics(id, units);
    EnsureTrainer(*run);
  } catch (const std::exception& e) {
    std::lock_guard lock(run->mu);
    SetStatus(*run, RunStatus::kFailed, std::string("cannot restore the run: ") + e.what());
    throw ApiError(409, "checkpoint_unusable", std::string("cannot resume: ") + e.what());
  }
  json out;
  {
    std::lock_guard lock(run->mu);
    run->curve.clear();
    run->curve_stride = 1;
    const auto rows = store_.ReadMetrics(id, units);
    for (const json& row : rows) AddCurveRow(*run, row);
    run->latest = rows.empty() ? json(nullptr) : rows.back();
    run->units_done = run->trainer->units_done();
    run->units_total = run->trainer->units_total();
    run->checkpoint_units = units;
    run->stop_requested = false;
    run->summary = nullptr;
    SetStatus(*run, RunStatus::kQueued);
    out = RunJson(*run);
  }
  Enqueue(run);
  return out;
}

engine::WeightsExport RunManager::Weights(const std::string& id) {
  const auto run = Find(id);
  std::lock_guard tl(run->trainer_mu);
  try {
    EnsureTrainer(*run);
  } catch (const std::exception& e) {
    throw ApiError(409, "checkpoint_unusable", std::string("cannot restore the run: ") + e.what());
  }
  return run->trainer->ExportWeights();
}

json RunManager::Evaluate(const std::string& id, std::uint64_t seed) {
  const auto run = Find(id);
  std::lock_guard tl(run->trainer_mu);
  try {
    EnsureTrainer(*run);
  } catch (const std::exception& e) {
    throw ApiError(409, "checkpoint_unusable", std::string("cannot restore the run: ") + e.what());
  }
  json result = run->trainer->Evaluate(seed);
  return {{"run", id}, {"seed", seed}, {"units_done", run->trainer->units_done()}, {"result", std::move(result)}};
}

json RunManager::List() const {
  std::vector<std::shared_ptr<Run>> runs;
  {
    std::lock_guard lock(runs_mu_);
    for (const auto& [id, run] : runs_) runs.push_back(run);
  }
  json out = json::array();
  for (const auto& run : runs) {
    std::lock_guard lock(run->mu);
    out.push_back(RunJson(*run));
  }
  return out;
}

json RunManager::Get(const std::string& id) const {
  const auto run = Find(id);
  std::lock_guard lock(run->mu);
  json j = RunJson(*run);
  j["config"] = run->record.resolved_config;
  j["request"] = {{"config", run->record.config}, {"budget", run->record.budget}};
  return j;
}

json RunManager::Stop(const std::string& id) {
  const auto run = Find(id);
  std::lock_guard lock(run->mu);
  if (run->status == RunStatus::kQueued || run->status == RunStatus::kRunning) {
    run->stop_requested = true;
    SetStatus(*run, RunStatus::kStopping);
  } else if (run->status != RunStatus::kStopping) {
    throw ApiError(409, "run_not_active",
                   "run " + id + " is " + std::string(ToString(run->status)) + " and cannot be stopped", "status");
  }
  return RunJson(*run);
}

void RunManager::Delete(const std::string& id) {
  const auto run = Find(id);
  {
    std::lock_guard lock(runs_mu_);
    runs_.erase(id);
  }
  {
    std::lock_guard lock(run->mu);
    Broadcast(*run, {{"type", "deleted"}, {"run", id}});
    run->deleted = true;
    run->stop_requested = true;
    run->clients.clear();
  }
  // The folder goes once no unit of this run is in flight.
  auto remove = [this, run] {
    std::lock_guard tl(run->trainer_mu);
    run->log.Close();
    run->trainer.reset();
    store_.Remove(run->record.id);
  };
  if (!Submit(remove)) remove();
}

std::vector<json> RunManager::Metrics(const std::string& id) const {
  const auto run = Find(id);
  std::int64_t units = 0;
  {
    std::lock_guard lock(run->mu);
    units = run->units_done;
  }
  return store_.ReadMetrics(id, units);
}

std::string RunManager::MetricsJsonl(const std::string& id) const {
  const auto run = Find(id);
  bool cut = false;
  {
    std::lock_guard lock(run->mu);
    cut = run->status == RunStatus::kInterrupted;
  }
  std::string text;
  if (!cut) {
    text = ReadFile(store_.RunDir(id) / "metrics.jsonl").value_or("");
    text.resize(text.rfind('\n') == std::string::npos ? 0 : text.rfind('\n') + 1);  // no torn last line
    return text;
  }
  for (const json& row : Metrics(id)) text += row.dump() + "\n";
  return text;
}

void RunManager::Subscribe(const std::string& id, std::shared_ptr<StreamClient> client) {
  const auto run = Find(id);
  std::lock_guard lock(run->mu);
  // Assembled from pre-serialised parts: the worker may be waiting for this lock.
  std::size_t bytes = run->config_text.size() + 256;
  for (const auto& r : run->curve) bytes += r.second.size() + 1;
  std::string text;
  text.reserve(bytes + 1024);
  text += R"({"type":"snapshot","run":)";
  text += RunJson(*run).dump(-1, ' ', false, json::error_handler_t::replace);
  text += R"(,"config":)";
  text += run->config_text;
  text += R"(,"curve_stride":)" + std::to_string(run->curve_stride) + R"(,"curve":[)";
  for (std::size_t i = 0; i < run->curve.size(); ++i) {
    if (i) text += ',';
    text += run->curve[i].second;
  }
  text += "]}";
  if (client->Offer(std::make_shared<const std::string>(std::move(text)))) run->clients.push_back(std::move(client));
}

void RunManager::Unsubscribe(const std::string& id, const StreamClient* client) {
  std::shared_ptr<Run> run;
  {
    std::lock_guard lock(runs_mu_);
    const auto it = runs_.find(id);
    if (it == runs_.end()) return;
    run = it->second;
  }
  std::lock_guard lock(run->mu);
  std::erase_if(run->clients, [&](const std::shared_ptr<StreamClient>& c) { return c.get() == client; });
}

ManagerStats RunManager::Stats() const {
  ManagerStats s;
  for (const RunStatus st : kAllStatuses) s.runs_by_status[std::string(ToString(st))] = 0;
  std::lock_guard lock(runs_mu_);
  for (const auto& [id, run] : runs_) {
    std::lock_guard rl(run->mu);
    ++s.runs_by_status[std::string(ToString(run->status))];
    if (run->status == RunStatus::kRunning) s.units_per_s += run->units_per_s;
    s.stream_clients += static_cast<std::int64_t>(run->clients.size());
  }
  s.units_total = units_total_.load();
  s.events_total = events_total_.load();
  s.events_dropped_total = events_dropped_.load();
  s.episodes_total = episodes_total_.load();
  return s;
}

bool RunManager::Shutdown(std::chrono::milliseconds deadline) {
  {
    std::lock_guard lock(queue_mu_);
    if (stopping_ && workers_.empty()) return true;
    stopping_ = true;
  }
  queue_cv_.notify_all();
  bool clean = false;
  {
    std::unique_lock lock(exit_mu_);
    clean = exit_cv_.wait_for(lock, deadline, [&] { return workers_running_ == 0; });
  }
  for (std::thread& t : workers_) {
    if (clean) t.join();
    else t.detach();  // the caller exits the process without destroying us
  }
  workers_.clear();
  {
    // Jobs that will not run: drop their responders now, while the network
    // side that owns their connections still exists.
    std::deque<std::function<void()>> dropped;
    std::lock_guard lock(queue_mu_);
    dropped.swap(jobs_);
    ready_.clear();
  }
  std::vector<std::shared_ptr<Run>> runs;
  {
    std::lock_guard lock(runs_mu_);
    for (const auto& [id, run] : runs_) runs.push_back(run);
  }
  for (const auto& run : runs) {
    std::unique_lock tl(run->trainer_mu, std::try_to_lock);
    bool active = false;
    {
      std::lock_guard lock(run->mu);
      active = IsActive(run->status);
    }
    if (!active) continue;
    try {
      if (tl.owns_lock() && run->trainer && run->trainer->units_done() > run->checkpoint_units) CheckpointLocked(*run);
    } catch (const std::exception& e) {
      std::cerr << "spikefly: " << e.what() << "\n";
    }
    std::lock_guard lock(run->mu);
    if (tl.owns_lock() && run->trainer) run->units_done = run->trainer->units_done();
    FlushMetrics(*run);
    SetStatus(*run, RunStatus::kInterrupted, "the server shut down; resume to continue");
  }
  return clean;
}

}  // namespace spikefly::server
