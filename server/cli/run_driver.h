// How the CLI drives a training run: on one process, or on every rank of an
// MPI job (mpirun / srun) with the batches split across ranks, and the run
// folder it writes (the server's layout, server/runs/run_store.h), so that
// `spikefly serve --data <parent>` lists it:
//   run.json, status.json, metrics.jsonl ({"unit": n, ...}), checkpoint.bin
// plus the scenario's own files (weights.json, final.json, CSVs). Over MPI
// rank 0 alone writes; every rank runs the same calls.
#ifndef SPIKEFLY_SERVER_CLI_RUN_DRIVER_H_
#define SPIKEFLY_SERVER_CLI_RUN_DRIVER_H_

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include <nlohmann/json.hpp>

#include "server/engine/mpi_reducer.h"
#include "server/engine/trainer.h"
#include "server/runs/run_store.h"
#include "server/runs/utc_time.h"

namespace spikefly::cli {

// The processes of this command: MPI's ranks when launched by an MPI
// launcher, else this one process (MPI is then never initialised).
class Ranks {
 public:
  int rank() const { return world_ ? world_->rank() : 0; }
  int size() const { return world_ ? world_->size() : 1; }
  bool distributed() const { return size() > 1; }
  // Rank 0: the one process that writes files and prints results.
  bool writer() const { return rank() == 0; }
  // The MPI world, or nullptr in one process.
  const engine::MpiWorld* world() const { return world_.get(); }
  // Over MPI: the same string on every rank (rank 0's); else `s`.
  std::string Broadcast(std::string s) const { return world_ ? world_->Broadcast(std::move(s)) : s; }
  // Over MPI: ends the job on every rank (after the message was printed).
  void AbortIfDistributed(int code) const;

  // The process-wide instance; initialises MPI on first use if launched by MPI.
  static Ranks& Get();

 private:
  std::unique_ptr<engine::MpiWorld> world_;
};

// Over MPI, gives `trainer` the MPI reduce backend (ball; gridworld in sweep
// mode); `schedule` (ball: auto, cost or dynamic, --mpi-schedule) says how
// the batch's episodes are split. A scenario that cannot be split throws
// std::invalid_argument.
void Distribute(engine::Trainer& trainer, const Ranks& ranks,
                engine::ReduceProtocol protocol = engine::ReduceProtocol::kGather,
                const std::string& schedule = "auto");

// What a run was created with (run.json's request fields).
struct RunRequest {
  std::string scenario;
  std::uint64_t seed = 0;
  nlohmann::json config = nlohmann::json::object();
  nlohmann::json budget = nlohmann::json::object();
  nlohmann::json extra = nlohmann::json::object();  // extra run.json fields, e.g. {"sweep": id}
  // Start weights (window: --init), kept in the folder as init.safetensors
  // (the server's layout) and given to the trainer again on --resume;
  // `init_label` (run.json's init_weights) says where they came from.
  const engine::WeightsExport* init = nullptr;
  std::string init_label;

  // The request fields every run has (the rest default).
  static RunRequest For(std::string scenario, std::uint64_t seed, nlohmann::json config, nlohmann::json budget) {
    RunRequest r;
    r.scenario = std::move(scenario);
    r.seed = seed;
    r.config = std::move(config);
    r.budget = std::move(budget);
    return r;
  }
};

// The writer of one run folder (the folder's name is the run id).
class RunFolder {
 public:
  // A new run: creates the folder with run.json (fails if one exists).
  static std::unique_ptr<RunFolder> Create(const std::filesystem::path& dir, const RunRequest& request,
                                           const engine::Trainer& trainer);
  // An existing run folder, for --resume: its request and checkpoint.
  static RunRequest ReadRequest(const std::filesystem::path& dir);
  static std::unique_ptr<RunFolder> Reopen(const std::filesystem::path& dir);
  // init.safetensors of a folder made with start weights, if any.
  std::optional<engine::WeightsExport> InitWeights() const;

  const std::filesystem::path& dir() const { return dir_; }
  // The checkpoint's trainer bytes ("resume: ..." error if there is none).
  std::string CheckpointBytes() const;
  // run.json's budget replaced (--resume with a budget flag).
  void SetBudget(const nlohmann::json& budget);
  // After the trainer loaded them: drops the metrics rows past its units.
  void Resumed(const engine::Trainer& trainer);
  void AppendRow(const nlohmann::json& row, std::int64_t unit);
  void Checkpoint(const engine::Trainer& trainer);
  void Finish(const engine::Trainer& trainer, const nlohmann::json& summary);
  // The rows of metrics.jsonl (without "unit"), e.g. for a CSV.
  std::vector<nlohmann::json> Rows() const;

 private:
  RunFolder(const std::filesystem::path& dir);
  void WriteStatus(const char* status, const engine::Trainer& trainer, const nlohmann::json& summary);

  std::filesystem::path dir_;
  std::string id_;
  server::RunStore store_;
  server::MetricsLog log_;
  std::int64_t checkpoint_units_ = 0;
};

// Advances trainer to its budget (every rank calls it), appending every row
// and checkpointing every `checkpoint_every` units to `folder` (rank 0's;
// nullptr elsewhere or without --out); progress on stderr from rank 0 when
// it takes long. Returns the summary with "weights_digest" added.
nlohmann::json DriveRun(engine::Trainer& trainer, engine::EventSink& sink, RunFolder* folder,
                        std::int64_t checkpoint_every, bool progress);

// The flags every `train <scenario>` takes.
struct TrainFlags {
  std::string out;                 // new run folder
  std::string resume;              // existing run folder to continue
  std::int64_t checkpoint_every = 0;  // units (batches, sweeps) between checkpoints; 0: at the end only
  std::string mpi_reduce = "gather";  // under mpirun: how ranks reduce a batch (gather, owner)
  std::string mpi_schedule = "auto";  // under mpirun: how a batch's episodes are split (auto, cost, dynamic)
};
// Adds --out's companions --resume and --checkpoint-every to cmd.
void AddTrainFlags(CLI::App* cmd, TrainFlags& flags);

// A finished `train` command: the trainer (for the scenario's own files),
// rank 0's folder (nullptr elsewhere or without --out/--resume), the summary.
struct TrainResult {
  std::unique_ptr<engine::Trainer> trainer;
  std::unique_ptr<RunFolder> folder;
  nlohmann::json summary;
};
// Creates (or with --resume: recreates from run.json and the checkpoint,
// which rank 0 reads and broadcasts) the run of `request`, spreads it over
// the MPI ranks, and drives it to its budget. On resume, `adjust` may
// change the stored config (e.g. the thread count of this machine).
TrainResult RunTrainCommand(RunRequest request, const TrainFlags& flags, engine::EventSink& sink,
                            const std::function<void(nlohmann::json& config)>& adjust);
// The Bullet scenarios' own files in rank 0's folder: metrics.csv (one row
// per episode, `episodes_csv`), batches.csv (the learning curve, one row per
// unit, from metrics.jsonl) and weights.json. No folder: nothing.
void WriteEpisodeRunFiles(const TrainResult& r, const std::string& episodes_csv);

// ISO 8601 UTC now, e.g. 2026-12-14T21:00:00Z (the server's helper).
using server::NowIso;

}  // namespace spikefly::cli

#endif  // SPIKEFLY_SERVER_CLI_RUN_DRIVER_H_
