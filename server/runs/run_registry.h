// Every run the server knows, by id, and the state of each: the registry
// owns the map, the ids and the active-run limit; a Run holds what the
// other parts share about one run (its record, the state the network side
// reads, its stream, and its trainer and log, which one worker at a time
// holds for a whole unit).
#ifndef SPIKEFLY_SERVER_RUNS_RUN_REGISTRY_H_
#define SPIKEFLY_SERVER_RUNS_RUN_REGISTRY_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "server/engine/trainer.h"
#include "server/runs/run_store.h"
#include "server/runs/run_stream.h"
#include "server/runs/run_view.h"

namespace spikefly::server {

struct Run {
  Run(RunRecord r, const StreamOptions& stream_options, StreamCounters& counters);

  // The view of this run now (mu held).
  RunView ViewLocked() const;

  const RunRecord record;
  const std::string config_text;  // record.resolved_config serialised once
  RunStream stream;

  // State seen by the network side; short critical sections only, no I/O
  // except status.json on training threads.
  mutable std::mutex mu;
  RunStatus status = RunStatus::kQueued;
  std::int64_t units_done = 0;
  std::int64_t units_total = 0;
  std::int64_t checkpoint_units = -1;
  nlohmann::json latest = nullptr;
  nlohmann::json summary = nullptr;
  std::string error;
  std::string updated_at;
  bool stop_requested = false;
  bool deleted = false;
  std::chrono::steady_clock::time_point rate_start{};
  std::int64_t rate_units_start = 0;
  double units_per_s = 0.0;
  std::uint64_t status_seq = 0;  // bumped on every change that status.json records
  // Written by another process (status.json names its "writer"): the
  // manager follows its files and never writes them while it is active.
  bool external = false;

  // status.json is written outside mu, newest first wins (lock order: mu,
  // then status_file_mu).
  std::mutex status_file_mu;
  std::uint64_t status_written = 0;  // the status_seq on disk
  bool files_gone = false;           // deleted: write nothing more

  // The trainer and its files; held for a whole unit by the worker (lock
  // order: trainer_mu, then mu, then the stream's lock).
  std::mutex trainer_mu;
  std::unique_ptr<engine::Trainer> trainer;
  MetricsLog log;
  std::chrono::steady_clock::time_point last_checkpoint{};
  std::chrono::steady_clock::time_point last_log_flush{};
  double checkpoint_write_s = 0.0;  // how long the last checkpoint took to save and write
  std::int64_t next_episode_record = -1;  // number of the next replay record (-1: not looked up yet)
};

// Run ids are folder names: letters, digits, '-' and '_' only, at most 64.
bool ValidRunId(std::string_view id);

class RunRegistry {
 public:
  explicit RunRegistry(int max_active_runs) : max_active_(max_active_runs) {}

  // The run, or a RunError kRunNotFound.
  std::shared_ptr<Run> Find(const std::string& id) const;
  // The run, or nullptr.
  std::shared_ptr<Run> TryFind(const std::string& id) const;
  std::vector<std::shared_ptr<Run>> All() const;

  // Throws RunError kTooManyRuns if max_active_runs runs are active.
  void CheckRoom() const;
  // Adds a run loaded from disk (no limit).
  void Add(std::shared_ptr<Run> run);
  // Adds a new active run; throws RunError kTooManyRuns (and adds nothing)
  // if the limit is reached.
  void AddActive(std::shared_ptr<Run> run);
  // Removes and returns the run (nullptr if none); its id stays claimed
  // until Release (its folder is being removed).
  std::shared_ptr<Run> Remove(const std::string& id);
  // A fresh id: UTC time stamp, counter and random bits, unused so far;
  // claimed until Release (its folder is being created).
  std::string NewId();
  // Whether the id is a run here or claimed: a folder of that name is this
  // process's, so the follower of other processes' runs leaves it alone
  // (it used to load a run being created or deleted as someone else's).
  bool Known(const std::string& id) const;
  void Release(const std::string& id);

 private:
  void CheckRoomLocked() const;

  const int max_active_;
  mutable std::mutex mu_;  // guards runs_ and claimed_
  std::map<std::string, std::shared_ptr<Run>> runs_;
  std::set<std::string> claimed_;
  std::atomic<std::uint64_t> counter_{0};
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_RUN_REGISTRY_H_
