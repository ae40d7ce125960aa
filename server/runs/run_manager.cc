#include "server/runs/run_manager.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <optional>
#include <stdexcept>
#include <utility>

#include "server/engine/config_error.h"
#include "server/engine/safetensors.h"
#include "server/runs/utc_time.h"

namespace spikefly::server {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

// Releases an id RunRegistry::NewId or Remove claimed when the scope ends.
struct IdClaim {
  RunRegistry& registry;
  std::string id;
  ~IdClaim() { registry.Release(id); }
};

std::string Dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

StreamOptions StreamOptionsOf(const RunManagerOptions& o) {
  StreamOptions s;
  s.events_per_s = o.stream_events_per_s;
  s.event_burst = o.stream_event_burst;
  s.metrics_batch_s = o.metrics_batch_s;
  s.metrics_batch_rows = o.metrics_batch_rows;
  s.curve_points = o.curve_points;
  return s;
}

// Forwards a trainer's events to the run's stream (rate-limited there);
// episode records (replays) go to the run's folder instead.
class StreamSink : public engine::EventSink {
 public:
  StreamSink(RunStream& stream, std::function<void(nlohmann::json)> keep_record)
      : stream_(stream), keep_record_(std::move(keep_record)) {}
  void Publish(engine::Event event) override {
    if (event.type == "episode_record") return keep_record_(std::move(event.data));
    stream_.Publish(std::move(event));
  }

 private:
  RunStream& stream_;
  std::function<void(nlohmann::json)> keep_record_;
};

}  // namespace

RunManager::RunManager(RunManagerOptions options, EngineHooks engine, RunRenderer render)
    : options_(std::move(options)),
      engine_(std::move(engine)),
      render_(render ? std::move(render) : RunRenderer(RunViewJson)),
      stream_options_(StreamOptionsOf(options_)),
      store_(options_.data_dir),
      registry_(options_.max_active_runs),
      scheduler_(options_.workers) {
  scenarios_ = engine_.scenarios();
  for (StoredRun& s : store_.LoadAll()) Load(std::move(s));
  follower_ = std::thread([this] { FollowExternal(); });
}

// --- runs written by other processes ---

void RunManager::FollowExternal() {
  std::unique_lock lock(follow_mu_);
  while (!follow_stop_) {
    lock.unlock();
    try {
      // New run folders (a sweep or a `train --out` into this directory).
      for (const std::string& id : store_.RunIds()) {
        if (registry_.Known(id)) continue;  // ours, or being created or deleted here
        // Its writer creates run.json, then status.json: until then it is not a run yet.
        if (!std::filesystem::exists(store_.RunDir(id) / "status.json")) continue;
        try {
          if (auto s = store_.LoadOne(id)) Load(std::move(*s));
        } catch (const std::exception&) {
          // A folder being created: tried again on the next pass.
        }
      }
      for (const auto& run : registry_.All()) Follow(*run);
    } catch (const std::exception& e) {
      std::cerr << "spikefly: following external runs: " << e.what() << "\n";
    }
    lock.lock();
    follow_cv_.wait_for(lock, std::chrono::duration<double>(options_.follow_interval_s), [this] { return follow_stop_; });
  }
}

void RunManager::Follow(Run& run) {
  {
    std::lock_guard lock(run.mu);
    if (!run.external || run.deleted || !IsActive(run.status)) return;
  }
  const auto text = ReadFile(store_.RunDir(run.record.id) / "status.json");
  const json st = text ? json::parse(*text, nullptr, false) : json();
  std::int64_t done = 0;
  {
    std::lock_guard lock(run.mu);
    done = run.units_done;
  }
  std::vector<json> rows = store_.ReadMetrics(run.record.id);
  std::erase_if(rows, [&](const json& r) { return r.value("unit", std::int64_t{0}) <= done; });
  for (const json& r : rows) run.stream.AddRow(r);
  std::unique_lock lock(run.mu);
  if (!rows.empty()) {
    run.units_done = rows.back().value("unit", run.units_done);
    run.latest = rows.back();
  }
  if (!st.is_object()) return;
  run.units_total = st.value("units_total", run.units_total);
  run.checkpoint_units = st.value("checkpoint_units", run.checkpoint_units);
  const auto status = StatusFromString(st.value("status", std::string("running")));
  std::string error = st.value("error", std::string());
  RunStatus next = status.value_or(RunStatus::kRunning);
  // A writer on this host that is gone (killed, crashed) will not finish the run.
  const json writer = st.value("writer", json::object());
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  if (IsActive(next) && writer.value("host", std::string()) == host && writer.contains("pid") &&
      ::kill(writer["pid"].get<pid_t>(), 0) != 0 && errno == ESRCH) {
    next = RunStatus::kInterrupted;
    error = "its writer (pid " + writer["pid"].dump() + ") is gone; resume it with `spikefly train ... --resume`";
  }
  if (next != run.status) {
    if (!IsActive(next)) {
      run.summary = st.value("summary", json(nullptr));
      run.units_per_s = 0.0;
    }
    Transition(run, lock, next, std::move(error));
  }
}

RunManager::~RunManager() { Shutdown(std::chrono::seconds(10)); }

void RunManager::Load(StoredRun s) {
  auto run = std::make_shared<Run>(std::move(s.record), stream_options_, counters_);
  const json& st = s.status;
  RunStatus status = RunStatus::kInterrupted;
  if (st.contains("status") && st["status"].is_string())
    status = StatusFromString(st["status"].get<std::string>()).value_or(RunStatus::kInterrupted);
  std::unique_lock lock(run->mu);
  run->units_total = st.value("units_total", std::int64_t{0});
  run->checkpoint_units = s.checkpoint_units.value_or(-1);
  run->units_done = std::max<std::int64_t>(0, run->checkpoint_units);
  run->summary = st.value("summary", json(nullptr));
  run->error = st.value("error", "");
  run->updated_at = st.value("updated_at", "");
  // An index, not a parse of every row: start-up stays fast for long runs.
  const MetricsIndex ix = store_.IndexMetrics(run->record.id, run->units_done, options_.curve_points);
  run->stream.ResetCurve(ix.curve, ix.curve_stride);
  run->latest = ix.last;
  if (const auto views = ReadFile(store_.RunDir(run->record.id) / "views.json"))
    run->stream.RestoreViews(json::parse(*views, nullptr, false));
  run->status = status;
  // A run that another process (`spikefly train/sweep --out`) is writing:
  // followed from its files (FollowExternal), its status left to its writer.
  run->external = st.contains("writer");
  if (run->external) {
    run->units_done = std::max<std::int64_t>(run->units_done, st.value("units_done", std::int64_t{0}));
    const auto all = store_.ReadMetrics(run->record.id);
    run->stream.ResetCurve(all);
    if (!all.empty()) run->latest = all.back();
    lock.unlock();
  } else if (IsActive(status)) {
    // The server went away while this run trained: it resumes from its last checkpoint.
    Transition(*run, lock, RunStatus::kInterrupted);
  } else {
    lock.unlock();
  }
  registry_.Add(std::move(run));
}

bool RunManager::Submit(std::function<void()> job) { return scheduler_.Submit(std::move(job)); }

void RunManager::Ready(const std::shared_ptr<Run>& run) {
  scheduler_.Ready([this, run] { Step(run); });
}

// --- training one unit ---

void RunManager::Step(const std::shared_ptr<Run>& run) {
  std::lock_guard tl(run->trainer_mu);
  if (!BeginUnit(*run)) return;
  json row = nullptr;
  if (!TrainUnit(*run, row)) return;
  EndUnit(run, std::move(row));
}

// Restores the trainer if needed and marks a queued run running. False if
// there is nothing to train (deleted, no longer active, or it failed).
bool RunManager::BeginUnit(Run& run) {
  {
    std::lock_guard lock(run.mu);
    if (run.deleted || !IsActive(run.status)) return false;
  }
  try {
    EnsureTrainer(run);
  } catch (const std::exception& e) {
    Fail(run, std::string("cannot restore the run: ") + e.what());
    return false;
  }
  std::unique_lock lock(run.mu);
  if (!run.stop_requested && run.status == RunStatus::kQueued) Transition(run, lock, RunStatus::kRunning);
  return true;
}

// Advances the trainer by one unit (unless a stop is asked or it is done)
// and appends the unit's row to metrics.jsonl. False if the run failed or
// was deleted meanwhile.
bool RunManager::TrainUnit(Run& run, json& row) {
  engine::Trainer& trainer = *run.trainer;
  {
    std::lock_guard lock(run.mu);
    if (run.stop_requested || trainer.finished()) return true;
  }
  StreamSink sink(run.stream, [this, &run](json record) { KeepEpisodeRecord(run, std::move(record)); });
  json out;
  try {
    out = trainer.Advance(sink);
  } catch (const std::exception& e) {
    Fail(run, std::string("training failed: ") + e.what());
    return false;
  }
  row = json{{"unit", trainer.units_done()}};
  if (out.is_object())
    for (auto& [k, v] : out.items()) row[k] = std::move(v);
  units_total_.fetch_add(1, std::memory_order_relaxed);
  {
    std::lock_guard lock(run.mu);
    if (run.deleted) return false;
  }
  run.log.Append(row);
  if (Clock::now() - run.last_log_flush >= std::chrono::duration<double>(options_.metrics_flush_s)) {
    run.log.Flush();
    run.last_log_flush = Clock::now();
  }
  return true;
}

// Checkpoints when due (always on finish or stop), publishes the unit's
// progress and either ends the run or queues its next unit.
void RunManager::EndUnit(const std::shared_ptr<Run>& run, json row) {
  engine::Trainer& trainer = *run->trainer;
  const bool finished = trainer.finished();
  bool stop = false;
  {
    std::lock_guard lock(run->mu);
    stop = run->stop_requested;
  }
  json summary = nullptr;
  try {
    if (finished || stop || CheckpointDue(*run)) Checkpoint(*run);
    if (finished) summary = trainer.Summary();
  } catch (const std::exception& e) {
    Fail(*run, std::string("cannot checkpoint: ") + e.what());
    return;
  }
  if (!row.is_null()) run->stream.AddRow(row);
  std::unique_lock lock(run->mu);
  run->units_done = trainer.units_done();
  run->units_total = trainer.units_total();
  const double elapsed = std::chrono::duration<double>(Clock::now() - run->rate_start).count();
  if (elapsed > 0) run->units_per_s = static_cast<double>(run->units_done - run->rate_units_start) / elapsed;
  if (!row.is_null()) run->latest = std::move(row);
  if (finished || stop) {
    run->stream.FlushRows();
    run->units_per_s = 0.0;
    if (finished) run->summary = std::move(summary);
    Transition(*run, lock, finished ? RunStatus::kSucceeded : RunStatus::kStopped);
    return;
  }
  lock.unlock();
  Ready(run);
}

std::unique_ptr<engine::Trainer> RunManager::MakeTrainer(const RunRecord& r, const engine::WeightsExport* init) const {
  try {
    auto trainer = engine_.make_trainer(r.scenario, r.seed, r.config, r.budget, init);
    trainer->UseExecutor(&scheduler_.episodes());  // the server's one episode pool
    return trainer;
  } catch (const engine::ConfigError& e) {
    if (e.field() == "scenario") throw RunError(RunErrorKind::kUnknownScenario, e.what(), e.field());
    throw RunError(RunErrorKind::kInvalidConfig, e.what(), e.field());
  } catch (const std::invalid_argument& e) {
    throw RunError(RunErrorKind::kInvalidConfig, e.what(), "config");  // an engine without field errors
  } catch (const nlohmann::json::exception& e) {
    throw RunError(RunErrorKind::kInvalidConfig, e.what(), "config");
  }
}

void RunManager::EnsureTrainer(Run& run) {
  if (run.trainer) return;
  std::optional<engine::WeightsExport> init;
  if (!run.record.init_weights.empty()) {
    const auto bytes = store_.ReadInitWeights(run.record.id);
    if (!bytes) throw std::runtime_error("init.safetensors of run " + run.record.id + " is missing");
    init = engine::ReadSafetensors(*bytes);
  }
  auto trainer = MakeTrainer(run.record, init ? &*init : nullptr);
  if (const auto ckpt = store_.ReadCheckpoint(run.record.id)) {
    trainer->LoadCheckpoint(ckpt->bytes);
    if (trainer->units_done() != ckpt->units_done)
      throw std::runtime_error("checkpoint of run " + run.record.id + " does not restore its unit count");
  }
  run.trainer = std::move(trainer);
  if (!run.log.is_open()) run.log = store_.OpenMetricsLog(run.record.id);
}

void RunManager::RestoreOrThrow(Run& run) {
  {
    std::lock_guard lock(run.mu);
    if (run.deleted) throw RunError(RunErrorKind::kRunNotFound, "no run with id '" + run.record.id + "'", "id");
  }
  try {
    EnsureTrainer(run);
  } catch (const std::exception& e) {
    throw RunError(RunErrorKind::kCheckpointUnusable, std::string("cannot restore the run: ") + e.what());
  }
}

bool RunManager::CheckpointDue(const Run& run) const {
  // A bounded share of training time: if a checkpoint takes w seconds, wait
  // at least w (1 - s) / s between them (s = 5 %: 19 w).
  const double share = std::clamp(options_.checkpoint_max_share, 1e-6, 1.0);
  const double interval = std::max(options_.checkpoint_interval_s, run.checkpoint_write_s * (1.0 - share) / share);
  return Clock::now() - run.last_checkpoint >= std::chrono::duration<double>(interval);
}

void RunManager::Checkpoint(Run& run) {
  const auto t0 = Clock::now();
  run.log.Flush();  // the rows this checkpoint covers reach the file first
  run.last_log_flush = t0;
  const server::Checkpoint c{run.trainer->units_done(), run.trainer->SaveCheckpoint()};
  store_.WriteCheckpoint(run.record.id, c);
  run.last_checkpoint = Clock::now();
  run.checkpoint_write_s = std::chrono::duration<double>(run.last_checkpoint - t0).count();
  checkpoints_total_.fetch_add(1, std::memory_order_relaxed);
  checkpoint_ns_total_.fetch_add(std::chrono::duration_cast<std::chrono::nanoseconds>(run.last_checkpoint - t0).count(),
                                 std::memory_order_relaxed);
  // The rich views go with the checkpoint, so a reopened run shows them.
  if (run.stream.TakeViewsChanged()) {
    try {
      WriteFileAtomic(store_.RunDir(run.record.id) / "views.json", Dump(run.stream.Views()));
    } catch (const std::exception& e) {
      std::cerr << "spikefly: " << e.what() << "\n";
    }
  }
  std::lock_guard lock(run.mu);
  run.checkpoint_units = c.units_done;
}

void RunManager::KeepEpisodeRecord(Run& run, json record) {
  const auto dir = store_.RunDir(run.record.id) / "episodes";
  std::error_code ec;
  if (run.next_episode_record < 0) {
    run.next_episode_record = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
      try {
        run.next_episode_record = std::max<std::int64_t>(run.next_episode_record, std::stoll(e.path().stem().string()) + 1);
      } catch (const std::exception&) {
      }
    }
  }
  const std::int64_t n = run.next_episode_record++;
  record["n"] = n;
  record["unit"] = run.trainer->units_done();
  try {
    std::filesystem::create_directories(dir);
    WriteFileAtomic(dir / (std::to_string(n) + ".json"), Dump(record));
    if (n >= options_.episode_records) std::filesystem::remove(dir / (std::to_string(n - options_.episode_records) + ".json"), ec);
  } catch (const std::exception& e) {
    std::cerr << "spikefly: " << e.what() << "\n";
  }
}

json RunManager::Episodes(const std::string& id) const {
  registry_.Find(id);
  const auto dir = store_.RunDir(id) / "episodes";
  std::vector<std::int64_t> ns;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    if (e.path().extension() != ".json") continue;
    try {
      ns.push_back(std::stoll(e.path().stem().string()));
    } catch (const std::exception&) {
    }
  }
  std::sort(ns.begin(), ns.end());
  json out = json::array();
  for (const std::int64_t n : ns) {
    const auto text = ReadFile(dir / (std::to_string(n) + ".json"));
    if (!text) continue;
    const json r = json::parse(*text, nullptr, false);
    if (!r.is_object()) continue;
    out.push_back({{"n", n},
                   {"unit", r.value("unit", std::int64_t{0})},
                   {"success", r.value("success", false)},
                   {"return", r.value("return", 0.0)},
                   {"duration_ms", r.value("duration_ms", 0.0)},
                   {"decisions", r.contains("decisions") ? r["decisions"].size() : 0},
                   {"bytes", text->size()}});
  }
  return out;
}

std::string RunManager::EpisodeText(const std::string& id, std::int64_t n) const {
  registry_.Find(id);
  const auto text = ReadFile(store_.RunDir(id) / "episodes" / (std::to_string(n) + ".json"));
  if (!text) throw RunError(RunErrorKind::kEpisodeNotFound, "run " + id + " keeps no episode record " + std::to_string(n), "n");
  return *text;
}

RunManager::MetricsFile RunManager::MetricsFileOf(const std::string& id) const {
  const auto run = registry_.Find(id);
  std::lock_guard lock(run->mu);
  return {store_.RunDir(id) / "metrics.jsonl", run->status == RunStatus::kInterrupted ? run->units_done : -1};
}

bool RunManager::HasRoom() const {
  try {
    registry_.CheckRoom();
    return true;
  } catch (const RunError&) {
    return false;
  }
}

void RunManager::Transition(Run& run, std::unique_lock<std::mutex>& lock, RunStatus status, std::string error) {
  if (status == RunStatus::kRunning && run.status != RunStatus::kRunning) {
    run.rate_start = Clock::now();
    run.rate_units_start = run.units_done;
  }
  run.status = status;
  run.error = std::move(error);
  run.updated_at = NowIso();
  const std::uint64_t seq = ++run.status_seq;
  const bool external = run.external;  // its writer owns status.json
  const json st{{"status", ToString(run.status)},
                {"units_done", run.units_done},
                {"units_total", run.units_total},
                {"checkpoint_units", run.checkpoint_units},
                {"error", run.error},
                {"summary", run.summary},
                {"updated_at", run.updated_at}};
  run.stream.FlushRows();
  run.stream.Broadcast({{"type", "status"}, {"run", render_(run.ViewLocked())}});
  lock.unlock();
  if (external) return;
  std::lock_guard file_lock(run.status_file_mu);
  if (run.files_gone || seq <= run.status_written) return;
  try {
    store_.WriteStatus(run.record.id, st);
    run.status_written = seq;
  } catch (const std::exception& e) {
    std::cerr << "spikefly: " << e.what() << "\n";
  }
}

void RunManager::Fail(Run& run, const std::string& error) {
  std::unique_lock lock(run.mu);
  if (run.deleted) return;
  run.units_per_s = 0.0;
  Transition(run, lock, RunStatus::kFailed, error);
}

// --- requests ---

RunView RunManager::Create(const CreateRequest& req) {
  const auto sc = std::find_if(scenarios_.begin(), scenarios_.end(),
                               [&](const engine::ScenarioInfo& s) { return s.name == req.scenario; });
  if (sc == scenarios_.end())
    throw RunError(RunErrorKind::kUnknownScenario, "no scenario named '" + req.scenario + "'", "scenario");
  registry_.CheckRoom();
  std::optional<engine::WeightsExport> init;
  std::string init_bytes;
  if (!req.init_weights.empty()) {
    try {
      init = Weights(req.init_weights);
    } catch (const RunError& e) {
      if (e.kind() == RunErrorKind::kRunNotFound) throw RunError(RunErrorKind::kUnknownRun, e.what(), "init_weights");
      throw;
    }
    init_bytes = engine::WriteSafetensors(*init);
  }
  RunRecord r;
  r.scenario = req.scenario;
  r.seed = req.seed;
  r.config = req.config;
  r.budget = req.budget;
  r.init_weights = req.init_weights;
  r.sweep = req.sweep;
  auto trainer = MakeTrainer(r, init ? &*init : nullptr);
  r.resolved_config = trainer->config();
  r.config_hash = ConfigHash(r.resolved_config);
  r.created_at = NowIso();
  r.id = registry_.NewId();
  const IdClaim claim{registry_, r.id};  // until the run is registered (or its folder gone)
  store_.Create(r, init ? &init_bytes : nullptr);
  auto run = std::make_shared<Run>(std::move(r), stream_options_, counters_);
  const std::string& id = run->record.id;
  try {
    std::lock_guard tl(run->trainer_mu);
    run->trainer = std::move(trainer);
    run->log = store_.OpenMetricsLog(id);
    // No checkpoint yet: at unit 0 it would hold what a fresh trainer of the
    // same record is (seeded, init.safetensors), which is what restoring a
    // run without one makes; the first unit's end writes the first (the
    // periodic timer starts due). A crash before it still resumes, from 0.
  } catch (...) {
    store_.Remove(id);
    throw;
  }
  RunView view;
  {
    std::unique_lock lock(run->mu);
    run->units_done = run->trainer->units_done();
    run->units_total = run->trainer->units_total();
    Transition(*run, lock, RunStatus::kQueued);
    lock.lock();
    view = run->ViewLocked();
  }
  try {
    registry_.AddActive(run);
  } catch (const RunError&) {
    store_.Remove(id);
    throw;
  }
  Ready(run);
  return view;
}

RunView RunManager::Resume(const std::string& id) {
  const auto run = registry_.Find(id);
  std::lock_guard tl(run->trainer_mu);
  {
    std::lock_guard lock(run->mu);
    if (run->deleted) throw RunError(RunErrorKind::kRunNotFound, "no run with id '" + id + "'", "id");
    if (IsActive(run->status) || run->status == RunStatus::kSucceeded)
      throw RunError(RunErrorKind::kRunNotResumable,
                     "run " + id + " is " + std::string(ToString(run->status)) +
                         "; only stopped, interrupted or failed runs resume",
                     "status");
  }
  registry_.CheckRoom();
  {
    std::lock_guard lock(run->mu);
    run->external = false;  // from now on this server writes its files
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
    Fail(*run, std::string("cannot restore the run: ") + e.what());
    throw RunError(RunErrorKind::kCheckpointUnusable, std::string("cannot resume: ") + e.what());
  }
  const MetricsIndex ix = store_.IndexMetrics(id, units, options_.curve_points);
  run->stream.ResetCurve(ix.curve, ix.curve_stride);
  RunView view;
  {
    std::unique_lock lock(run->mu);
    run->latest = ix.last;
    run->units_done = run->trainer->units_done();
    run->units_total = run->trainer->units_total();
    run->checkpoint_units = units;
    run->stop_requested = false;
    run->summary = nullptr;
    Transition(*run, lock, RunStatus::kQueued);
    lock.lock();
    view = run->ViewLocked();
  }
  Ready(run);
  return view;
}

RunView RunManager::Stop(const std::string& id) {
  const auto run = registry_.Find(id);
  std::unique_lock lock(run->mu);
  if (run->external && IsActive(run->status))
    throw RunError(RunErrorKind::kRunNotActive,
                   "run " + id + " is trained by another process (external); stop it there", "status");
  if (run->status == RunStatus::kQueued || run->status == RunStatus::kRunning) {
    run->stop_requested = true;
    Transition(*run, lock, RunStatus::kStopping);
    lock.lock();
  } else if (run->status != RunStatus::kStopping) {
    throw RunError(RunErrorKind::kRunNotActive,
                   "run " + id + " is " + std::string(ToString(run->status)) + " and cannot be stopped", "status");
  }
  return run->ViewLocked();
}

void RunManager::Delete(const std::string& id) {
  const auto run = registry_.Remove(id);
  if (!run) throw RunError(RunErrorKind::kRunNotFound, "no run with id '" + id + "'", "id");
  const IdClaim claim{registry_, id};  // until the folder is a tombstone
  {
    std::lock_guard lock(run->mu);
    run->deleted = true;
    run->stop_requested = true;
  }
  run->stream.Close({{"type", "deleted"}, {"run", id}}, "run deleted");
  std::lock_guard tl(run->trainer_mu);  // no unit of this run is in flight after this
  run->log.Close();
  run->trainer.reset();
  {
    std::lock_guard file_lock(run->status_file_mu);
    run->files_gone = true;
  }
  store_.Tombstone(id);
  scheduler_.Submit([this, id] { store_.RemoveTombstone(id); });
}

engine::WeightsExport RunManager::Weights(const std::string& id) {
  const auto run = registry_.Find(id);
  std::lock_guard tl(run->trainer_mu);
  RestoreOrThrow(*run);
  return run->trainer->ExportWeights();
}

json RunManager::Evaluate(const std::string& id, std::uint64_t seed) {
  const auto run = registry_.Find(id);
  std::lock_guard tl(run->trainer_mu);
  RestoreOrThrow(*run);
  json result = run->trainer->Evaluate(seed);
  return {{"run", id}, {"seed", seed}, {"units_done", run->trainer->units_done()}, {"result", std::move(result)}};
}

std::vector<json> RunManager::Metrics(const std::string& id) const {
  const auto run = registry_.Find(id);
  std::int64_t units = 0;
  {
    std::lock_guard lock(run->mu);
    units = run->units_done;
  }
  return store_.ReadMetrics(id, units);
}

std::string RunManager::MetricsJsonl(const std::string& id) const {
  const auto run = registry_.Find(id);
  bool cut = false;
  {
    std::lock_guard lock(run->mu);
    cut = run->status == RunStatus::kInterrupted;
  }
  std::string text;
  if (!cut) return store_.ReadMetricsText(id);
  for (const json& row : Metrics(id)) text += row.dump() + "\n";
  return text;
}

MetricsReader RunManager::OpenMetrics(const std::string& id) const {
  const auto run = registry_.Find(id);
  std::int64_t units = 0;
  {
    std::lock_guard lock(run->mu);
    units = run->units_done;
  }
  return store_.OpenMetrics(id, units);
}

bool RunManager::SubmitFile(std::function<void()> job) { return files_.Submit(std::move(job)); }

std::vector<RunView> RunManager::List() const {
  std::vector<RunView> out;
  for (const auto& run : registry_.All()) {
    std::lock_guard lock(run->mu);
    out.push_back(run->ViewLocked());
  }
  return out;
}

RunDetail RunManager::Get(const std::string& id) const {
  const auto run = registry_.Find(id);
  RunDetail d;
  {
    std::lock_guard lock(run->mu);
    d.view = run->ViewLocked();
  }
  d.config = run->record.resolved_config;
  d.request_config = run->record.config;
  d.request_budget = run->record.budget;
  return d;
}

void RunManager::Subscribe(const std::string& id, std::shared_ptr<StreamClient> client) {
  const auto run = registry_.Find(id);
  // Under mu, so no status change falls between the snapshot and the stream.
  std::lock_guard lock(run->mu);
  run->stream.Subscribe(std::move(client), Dump(render_(run->ViewLocked())), run->config_text);
}

void RunManager::Unsubscribe(const std::string& id, const StreamClient* client) {
  if (const auto run = registry_.TryFind(id)) run->stream.Unsubscribe(client);
}

ManagerStats RunManager::Stats() const {
  ManagerStats s;
  for (const RunStatus st : kAllStatuses) s.runs_by_status[std::string(ToString(st))] = 0;
  for (const auto& run : registry_.All()) {
    {
      std::lock_guard lock(run->mu);
      ++s.runs_by_status[std::string(ToString(run->status))];
      if (run->status == RunStatus::kRunning) s.units_per_s += run->units_per_s;
    }
    s.stream_clients += static_cast<std::int64_t>(run->stream.clients());
  }
  s.units_total = units_total_.load();
  s.events_total = counters_.events_total.load();
  s.events_dropped_total = counters_.events_dropped.load();
  s.episodes_total = counters_.episodes_total.load();
  s.checkpoints_total = checkpoints_total_.load();
  s.checkpoint_seconds_total = static_cast<double>(checkpoint_ns_total_.load()) * 1e-9;
  return s;
}

bool RunManager::Shutdown(std::chrono::milliseconds deadline) {
  {
    std::lock_guard lock(follow_mu_);
    follow_stop_ = true;
  }
  follow_cv_.notify_all();
  if (follower_.joinable()) follower_.join();
  const bool clean = scheduler_.Shutdown(deadline);
  files_.Shutdown(std::chrono::seconds(1));
  for (const auto& run : registry_.All()) {
    std::unique_lock tl(run->trainer_mu, std::try_to_lock);
    {
      std::lock_guard lock(run->mu);
      if (!IsActive(run->status) || run->external) continue;
    }
    try {
      if (tl.owns_lock() && run->trainer && run->trainer->units_done() > run->checkpoint_units) Checkpoint(*run);
    } catch (const std::exception& e) {
      std::cerr << "spikefly: " << e.what() << "\n";
    }
    if (tl.owns_lock()) run->log.Flush();
    std::unique_lock lock(run->mu);
    if (tl.owns_lock() && run->trainer) run->units_done = run->trainer->units_done();
    run->units_per_s = 0.0;
    Transition(*run, lock, RunStatus::kInterrupted, "the server shut down; resume to continue");
  }
  return clean;
}

}  // namespace spikefly::server
