// The run manager: owns every run, the training worker threads that advance
// them, their storage and the fan-out of their stream messages. It includes no
// Beast: the network side talks to it through plain calls (fast, never waiting
// for a unit of training), Submit() for work that touches a trainer, and the
// non-blocking StreamClient interface.
#ifndef SPIKEFLY_SERVER_HTTP_RUN_MANAGER_H_
#define SPIKEFLY_SERVER_HTTP_RUN_MANAGER_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/engine/task_pool.h"
#include "server/engine/trainer.h"
#include "server/http/run_store.h"

namespace spikefly::server {

enum class RunStatus { kQueued, kRunning, kStopping, kStopped, kSucceeded, kFailed, kInterrupted };
inline constexpr RunStatus kAllStatuses[] = {RunStatus::kQueued,    RunStatus::kRunning, RunStatus::kStopping,
                                             RunStatus::kStopped,   RunStatus::kSucceeded, RunStatus::kFailed,
                                             RunStatus::kInterrupted};
std::string_view ToString(RunStatus s);
// True while the run holds a training slot (queued, running, stopping).
bool IsActive(RunStatus s);

// One subscriber of a run's stream, as the training side sees it.
class StreamClient {
 public:
  virtual ~StreamClient() = default;
  // Queues one message and returns at once. Returns false when the client is
  // gone or its bounded queue is full; the manager then forgets it (and the
  // client closes itself).
  virtual bool Offer(std::shared_ptr<const std::string> message) = 0;
};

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
  double checkpoint_interval_s = 2.0;       // at most this long between checkpoints of a running run
  double stream_events_per_s = 20.0;        // per run and event type (token bucket refill)
  double stream_event_burst = 40.0;         // per run and event type (token bucket size)
  double metrics_batch_s = 0.1;             // metric rows are batched into one stream message this often
  std::size_t metrics_batch_rows = 20;      // at most this many rows per message (evenly thinned, last kept)
  double metrics_flush_s = 0.1;             // metrics.jsonl is flushed at least this often (and before checkpoints)
  std::size_t curve_points = 1000;          // learning-curve rows kept per run for snapshots
};

// Counters for /metrics.
struct ManagerStats {
  std::map<std::string, int> runs_by_status;
  double units_per_s = 0.0;              // summed over running runs
  std::int64_t units_total = 0;          // units trained since start
  std::int64_t events_total = 0;         // trainer events received
  std::int64_t events_dropped_total = 0; // trainer events dropped by the rate limit
  std::int64_t episodes_total = 0;       // "episode" events received
  std::int64_t stream_clients = 0;
};

class RunManager {
 public:
  // Loads every run in options.data_dir (runs that were active become
  // interrupted) and starts the workers.
  RunManager(RunManagerOptions options, EngineHooks engine);
  ~RunManager();
  RunManager(const RunManager&) = delete;
  RunManager& operator=(const RunManager&) = delete;

  const std::vector<engine::ScenarioInfo>& scenarios() const { return scenarios_; }

  // Work that may wait for a trainer (weights, evaluation, creation, resume)
  // runs on the worker threads, before any further unit of training. Returns
  // false when shutting down.
  bool Submit(std::function<void()> job);

  // --- calls that may touch a trainer: run them through Submit ---
  struct CreateRequest {
    std::string scenario;
    std::uint64_t seed = 0;
    nlohmann::json config = nlohmann::json::object();
    nlohmann::json budget = nlohmann::json::object();
    std::string init_weights;  // run id or ""
  };
  // Validates (by making the trainer), stores and queues a run; returns its
  // JSON. Throws ApiError.
  nlohmann::json Create(const CreateRequest& request);
  nlohmann::json Resume(const std::string& id);
  engine::WeightsExport Weights(const std::string& id);
  nlohmann::json Evaluate(const std::string& id, std::uint64_t seed);

  // --- fast calls, safe on network threads ---
  nlohmann::json List() const;
  // The run as in List, plus its resolved config and the overrides asked for.
  nlohmann::json Get(const std::string& id) const;
  nlohmann::json Stop(const std::string& id);
  void Delete(const std::string& id);
  // The stored metric rows (throws ApiError 404 for an unknown run).
  std::vector<nlohmann::json> Metrics(const std::string& id) const;
  // The same as JSON lines; straight from the file (no parsing) unless rows
  // past the last checkpoint must be cut (an interrupted run).
  std::string MetricsJsonl(const std::string& id) const;
  // Registers a client and offers it the snapshot first; throws ApiError 404.
  void Subscribe(const std::string& id, std::shared_ptr<StreamClient> client);
  void Unsubscribe(const std::string& id, const StreamClient* client);
  ManagerStats Stats() const;

  // Stops the workers after their current unit, checkpoints every active run
  // and marks it interrupted. Returns false if a unit did not end by the
  // deadline (its last periodic checkpoint stands).
  bool Shutdown(std::chrono::milliseconds deadline);

 private:
  struct Run;
  class Sink;

  void WorkerLoop();
  void Step(const std::shared_ptr<Run>& run);
  std::shared_ptr<Run> Find(const std::string& id) const;  // throws ApiError 404
  void EnsureTrainer(Run& run);                            // trainer_mu held
  void CheckpointLocked(Run& run);                         // trainer_mu held
  void PersistStatus(Run& run);                            // mu held
  void Broadcast(Run& run, const nlohmann::json& message); // mu held
  void FlushMetrics(Run& run);                             // mu held
  void SetStatus(Run& run, RunStatus status, std::string error = {});  // mu held
  nlohmann::json RunJson(const Run& run) const;             // mu held
  void AddCurveRow(Run& run, const nlohmann::json& row);    // mu held
  void Enqueue(std::shared_ptr<Run> run);
  int ActiveRuns() const;                                   // runs_mu_ held

  RunManagerOptions options_;
  EngineHooks engine_;
  // The one pool of `workers` threads on which every run's episodes run.
  std::unique_ptr<engine::TaskPool> episode_pool_;
  std::vector<engine::ScenarioInfo> scenarios_;
  RunStore store_;

  mutable std::mutex runs_mu_;  // guards runs_
  std::map<std::string, std::shared_ptr<Run>> runs_;

  std::mutex queue_mu_;  // guards the two queues and stopping_
  std::condition_variable queue_cv_;
  std::deque<std::function<void()>> jobs_;
  std::deque<std::shared_ptr<Run>> ready_;
  bool stopping_ = false;
  std::vector<std::thread> workers_;
  std::mutex exit_mu_;
  std::condition_variable exit_cv_;
  int workers_running_ = 0;

  std::atomic<std::int64_t> units_total_{0};
  std::atomic<std::int64_t> events_total_{0};
  std::atomic<std::int64_t> events_dropped_{0};
  std::atomic<std::int64_t> episodes_total_{0};
  std::atomic<std::uint64_t> id_counter_{0};
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_HTTP_RUN_MANAGER_H_
