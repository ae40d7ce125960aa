// The run manager: the thin join of the parts that keep runs (no HTTP, no
// Beast). It owns the registry (every run by id), the scheduler (the
// training threads), the store (the data directory) and one stream per run,
// and carries out each run's life: create, train a unit at a time,
// checkpoint, stop, resume, delete. Errors are RunError (a kind and the
// request field); the API layer maps them to HTTP.
//
// Threads: calls marked "fast" only take short locks and touch no disk, so
// network threads may make them; the others wait for a trainer or write
// files and must run on the training threads (Submit).
#ifndef SPIKEFLY_SERVER_RUNS_RUN_MANAGER_H_
#define SPIKEFLY_SERVER_RUNS_RUN_MANAGER_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/engine/trainer.h"
#include "server/runs/run_error.h"
#include "server/runs/run_registry.h"
#include "server/runs/run_store.h"
#include "server/runs/run_stream.h"
#include "server/runs/run_view.h"
#include "server/runs/scheduler.h"

namespace spikefly::server {

// How runs are made. Production: engine::Scenarios and engine::MakeTrainer;
// tests of server mechanisms may pass their own.
struct EngineHooks {
  std::function<std::vector<engine::ScenarioInfo>()> scenarios;
  std::function<std::unique_ptr<engine::Trainer>(const std::string& scenario, std::uint64_t seed,
                                                 const nlohmann::json& config, const nlohmann::json& budget,
                                                 const engine::WeightsExport* init)>
      make_trainer;
};

struct RunManagerOptions {
  std::filesystem::path data_dir = "runs";  // one folder per run
  int workers = 1;                          // training threads shared by all runs (and their episodes)
  int max_active_runs = 16;                 // queued + running + stopping; more is 429
  double checkpoint_interval_s = 2.0;       // shortest time between periodic checkpoints of a running run
  double checkpoint_max_share = 0.05;       // longer, so that writing checkpoints takes at most this share of training time
  double stream_events_per_s = 20.0;        // per run and event type (token bucket refill)
  double stream_event_burst = 40.0;         // per run and event type (token bucket size)
  double metrics_batch_s = 0.1;             // metric rows are batched into one stream message this often
  std::size_t metrics_batch_rows = 20;      // at most this many rows per message (evenly thinned, last kept)
  double metrics_flush_s = 0.1;             // metrics.jsonl is flushed at least this often (and before checkpoints)
  std::size_t curve_points = 1000;          // learning-curve rows kept per run for snapshots
  std::int64_t episode_records = 10;        // replay records kept per run, the newest (~140 KB each)
  double follow_interval_s = 0.5;           // new run folders and external runs' files are read this often
};

// Counters for /metrics.
struct ManagerStats {
  std::map<std::string, int> runs_by_status;
  double units_per_s = 0.0;               // summed over running runs
  std::int64_t units_total = 0;           // units trained since start
  std::int64_t events_total = 0;          // trainer events received
  std::int64_t events_dropped_total = 0;  // trainer events dropped by the rate limit
  std::int64_t episodes_total = 0;        // "episode" events received
  std::int64_t stream_clients = 0;
  std::int64_t checkpoints_total = 0;     // checkpoints written since start
  double checkpoint_seconds_total = 0.0;  // time spent writing them
};

// A run with what was asked for and the resolved config (GET /runs/{id}).
struct RunDetail {
  RunView view;
  nlohmann::json config;          // resolved
  nlohmann::json request_config;  // overrides as requested
  nlohmann::json request_budget;
};

class RunManager {
 public:
  // Locks and loads the data directory (finishing interrupted deletions;
  // runs that were active become interrupted) and starts the workers.
  // `render` turns a view into the run JSON of stream messages. Throws
  // DataDirLocked if another server holds the directory.
  RunManager(RunManagerOptions options, EngineHooks engine, RunRenderer render = RunViewJson);
  ~RunManager();
  RunManager(const RunManager&) = delete;
  RunManager& operator=(const RunManager&) = delete;

  const std::vector<engine::ScenarioInfo>& scenarios() const { return scenarios_; }

  // Queues work on the training threads, before any further unit of
  // training. Returns false (dropping the job) when shutting down.
  bool Submit(std::function<void()> job);

  // --- on the training threads (Submit) ---
  struct CreateRequest {
    std::string scenario;
    std::uint64_t seed = 0;
    nlohmann::json config = nlohmann::json::object();
    nlohmann::json budget = nlohmann::json::object();
    std::string init_weights;  // run id or ""
    std::string sweep;         // the sweep it belongs to, or ""
  };
  // Validates (by making the trainer), stores and queues a run.
  RunView Create(const CreateRequest& request);
  // Continues a stopped, interrupted or failed run from its last checkpoint.
  RunView Resume(const std::string& id);
  // Asks a queued or running run to stop after its current unit.
  RunView Stop(const std::string& id);
  // Closes the run's streams, waits for its unit in flight and removes its
  // folder durably (a tombstone rename, fsynced, before returning).
  void Delete(const std::string& id);
  engine::WeightsExport Weights(const std::string& id);
  nlohmann::json Evaluate(const std::string& id, std::uint64_t seed);
  // The stored metric rows (those the run's progress covers).
  std::vector<nlohmann::json> Metrics(const std::string& id) const;
  // The same as JSON lines, straight from the file where possible.
  std::string MetricsJsonl(const std::string& id) const;
  // The recorded episodes of a run (replay): [{n, unit, success, return,
  // duration_ms, decisions, bytes}], oldest first.
  nlohmann::json Episodes(const std::string& id) const;
  // One record as stored (JSON text); RunError kRunNotFound (field "n") if none.
  std::string EpisodeText(const std::string& id, std::int64_t n) const;
  // A reader of the stored rows (those the run's progress covers), for a
  // download streamed a chunk at a time. Run it and its Next() on the file
  // thread (SubmitFile).
  MetricsReader OpenMetrics(const std::string& id) const;
  // Queues file work (downloads) on the one file thread, which never trains
  // and never waits for a trainer. Returns false when shutting down.
  bool SubmitFile(std::function<void()> job);

  // --- fast ---
  std::vector<RunView> List() const;
  RunDetail Get(const std::string& id) const;
  // Registers a client and offers it the snapshot first.
  void Subscribe(const std::string& id, std::shared_ptr<StreamClient> client);
  void Unsubscribe(const std::string& id, const StreamClient* client);
  ManagerStats Stats() const;
  // Where a run's rows are, for a streamed export: its metrics.jsonl and
  // the rows its progress covers.
  struct MetricsFile {
    std::filesystem::path path;
    std::int64_t unit_limit = -1;  // rows with unit < this; -1: every complete row
  };
  MetricsFile MetricsFileOf(const std::string& id) const;
  // Whether one more run may be queued now (the active-run limit).
  bool HasRoom() const;
  const RunManagerOptions& options() const { return options_; }

  // Stops the workers after their current unit, checkpoints every active run
  // and marks it interrupted. Returns false if a unit did not end by the
  // deadline (its last periodic checkpoint stands).
  bool Shutdown(std::chrono::milliseconds deadline);

 private:
  void Load(StoredRun stored);
  void Ready(const std::shared_ptr<Run>& run);
  void Step(const std::shared_ptr<Run>& run);
  bool BeginUnit(Run& run);                          // trainer_mu held
  bool TrainUnit(Run& run, nlohmann::json& row);     // trainer_mu held
  void EndUnit(const std::shared_ptr<Run>& run, nlohmann::json row);  // trainer_mu held
  std::unique_ptr<engine::Trainer> MakeTrainer(const RunRecord& record, const engine::WeightsExport* init) const;
  void EnsureTrainer(Run& run);                      // trainer_mu held
  void RestoreOrThrow(Run& run);                     // trainer_mu held; RunError kCheckpointUnusable
  bool CheckpointDue(const Run& run) const;          // trainer_mu held
  void Checkpoint(Run& run);                         // trainer_mu held
  // Sets the status (mu held through `lock`, released on return), tells the
  // stream, then writes status.json outside the lock.
  void Transition(Run& run, std::unique_lock<std::mutex>& lock, RunStatus status, std::string error = {});
  void Fail(Run& run, const std::string& error);     // trainer_mu held, mu not
  // Writes a replay record into <run>/episodes/<n>.json, keeping the newest
  // options.episode_records (trainer_mu held).
  void KeepEpisodeRecord(Run& run, nlohmann::json record);
  // The follower thread: picks up run folders other processes create and
  // follows the metrics.jsonl and status.json of external active runs.
  void FollowExternal();
  void Follow(Run& run);

  RunManagerOptions options_;
  EngineHooks engine_;
  RunRenderer render_;
  StreamOptions stream_options_;
  StreamCounters counters_;
  std::vector<engine::ScenarioInfo> scenarios_;
  RunStore store_;
  RunRegistry registry_;
  std::atomic<std::int64_t> units_total_{0};
  std::atomic<std::int64_t> checkpoints_total_{0};
  std::atomic<std::int64_t> checkpoint_ns_total_{0};
  Scheduler files_{1};   // reads for downloads
  Scheduler scheduler_;  // its threads start once everything else exists
  std::mutex follow_mu_;
  std::condition_variable follow_cv_;
  bool follow_stop_ = false;
  std::thread follower_;  // started last, in the constructor body
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_RUN_MANAGER_H_
