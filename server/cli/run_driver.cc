#include "server/cli/run_driver.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <stdexcept>

#include "server/cli/io.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/safetensors.h"
#include "server/engine/weights_json.h"

namespace spikefly::cli {
namespace fs = std::filesystem;
using nlohmann::json;

Ranks& Ranks::Get() {
  static Ranks ranks = [] {
    Ranks r;
    if (engine::LaunchedByMpi()) r.world_ = std::make_unique<engine::MpiWorld>();
    return r;
  }();
  return ranks;
}

void Ranks::AbortIfDistributed(int code) const {
  if (world_ && world_->size() > 1) world_->Abort(code);
}

void Distribute(engine::Trainer& trainer, const Ranks& ranks, engine::ReduceProtocol protocol,
                const std::string& schedule) {
  if (!ranks.distributed()) return;
  if (auto* ball = dynamic_cast<engine::BallTrainer*>(&trainer)) {
    const bool dynamic = schedule == "dynamic" || (schedule == "auto" && ranks.world()->one_node());
    ball->SetReducer(std::make_unique<engine::MpiReducer>(*ranks.world(), protocol, dynamic));
    return;
  }
  if (auto* grid = dynamic_cast<engine::GridworldTrainer*>(&trainer)) {
    grid->SetReducer(std::make_unique<engine::MpiReducer>(*ranks.world()));
    return;
  }
  throw std::invalid_argument("scenario: " + trainer.scenario() +
                              " training is not split across MPI ranks (ball and gridworld are); "
                              "run it without mpirun, or many of them with `spikefly sweep` under mpirun");
}

RunFolder::RunFolder(const fs::path& dir)
    : dir_(fs::absolute(dir).lexically_normal()), id_(dir_.filename().string()), store_(dir_.parent_path(), server::RunStore::Lock::kNone) {}

std::unique_ptr<RunFolder> RunFolder::Create(const fs::path& dir, const RunRequest& request,
                                             const engine::Trainer& trainer) {
  std::unique_ptr<RunFolder> f(new RunFolder(dir));
  if (f->id_.empty()) throw std::invalid_argument("out: \"" + dir.string() + "\" names no folder");
  if (fs::exists(f->dir_ / "run.json"))
    throw std::invalid_argument("out: \"" + dir.string() + "\" already holds a run (resume it with --resume)");
  server::RunRecord r;
  r.id = f->id_;
  r.scenario = request.scenario;
  r.seed = request.seed;
  r.config = request.config;
  r.budget = request.budget;
  r.resolved_config = trainer.config();
  r.config_hash = server::ConfigHash(r.resolved_config);
  r.created_at = NowIso();
  std::string init_bytes;
  if (request.init) {
    init_bytes = engine::WriteSafetensors(*request.init);
    r.init_weights = request.init_label.empty() ? "init" : request.init_label;
  }
  f->store_.Create(r, request.init ? &init_bytes : nullptr);
  if (!request.extra.empty()) {
    // The extra fields (e.g. the sweep) go beside the record's own.
    json j = server::ToJson(r);
    for (const auto& [k, v] : request.extra.items()) j[k] = v;
    server::WriteFileAtomic(f->dir_ / "run.json", j.dump(2) + "\n");
  }
  f->log_ = server::MetricsLog(f->dir_ / "metrics.jsonl");
  f->WriteStatus("running", trainer, nullptr);
  return f;
}

RunRequest RunFolder::ReadRequest(const fs::path& dir) {
  const json j = ReadJson((dir / "run.json").string(), "resume");
  RunRequest r;
  try {
    const server::RunRecord rec = server::RunRecordFromJson(j);
    r.scenario = rec.scenario;
    r.seed = rec.seed;
    r.config = rec.config;
    r.budget = rec.budget;
  } catch (const std::exception& e) {
    throw std::invalid_argument("resume: \"" + (dir / "run.json").string() + "\" is not a run record: " + e.what());
  }
  return r;
}

std::unique_ptr<RunFolder> RunFolder::Reopen(const fs::path& dir) {
  std::unique_ptr<RunFolder> f(new RunFolder(dir));
  return f;
}

std::optional<engine::WeightsExport> RunFolder::InitWeights() const {
  const auto bytes = store_.ReadInitWeights(id_);
  if (!bytes) return std::nullopt;
  return engine::ReadSafetensors(*bytes);
}

std::string RunFolder::CheckpointBytes() const {
  const auto ckpt = store_.ReadCheckpoint(id_);
  if (!ckpt) throw std::invalid_argument("resume: \"" + dir_.string() + "\" has no checkpoint.bin");
  return ckpt->bytes;
}

void RunFolder::SetBudget(const json& budget) {
  json j = ReadJson((dir_ / "run.json").string(), "resume");
  j["budget"] = budget;
  server::WriteFileAtomic(dir_ / "run.json", j.dump(2) + "\n");
}

void RunFolder::Resumed(const engine::Trainer& trainer) {
  checkpoint_units_ = trainer.units_done();
  store_.TruncateMetrics(id_, trainer.units_done());
  log_ = server::MetricsLog(dir_ / "metrics.jsonl");
  WriteStatus("running", trainer, nullptr);
}

void RunFolder::AppendRow(const json& row, std::int64_t unit) {
  json stored = {{"unit", unit}};
  for (const auto& [k, v] : row.items()) stored[k] = v;
  log_.Append(stored);
}

void RunFolder::Checkpoint(const engine::Trainer& trainer) {
  log_.Flush();  // the rows the checkpoint covers are on disk first
  store_.WriteCheckpoint(id_, {trainer.units_done(), trainer.SaveCheckpoint()});
  checkpoint_units_ = trainer.units_done();
  WriteStatus("running", trainer, nullptr);
}

void RunFolder::Finish(const engine::Trainer& trainer, const json& summary) {
  log_.Flush();
  store_.WriteCheckpoint(id_, {trainer.units_done(), trainer.SaveCheckpoint()});
  checkpoint_units_ = trainer.units_done();
  log_.Close();
  WriteStatus("succeeded", trainer, summary);
}

std::vector<json> RunFolder::Rows() const {
  std::vector<json> rows = store_.ReadMetrics(id_);
  for (json& r : rows) r.erase("unit");
  return rows;
}

void RunFolder::WriteStatus(const char* status, const engine::Trainer& trainer, const json& summary) {
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  // "writer": the process writing this folder; the server shows such a run
  // as external (followed, not stoppable) while it is running.
  store_.WriteStatus(id_, {{"status", status},
                           {"units_done", trainer.units_done()},
                           {"units_total", trainer.units_total()},
                           {"checkpoint_units", checkpoint_units_},
                           {"error", ""},
                           {"summary", summary},
                           {"updated_at", NowIso()},
                           {"writer", {{"program", "spikefly train"}, {"host", host}, {"pid", ::getpid()}}}});
}

json DriveRun(engine::Trainer& trainer, engine::EventSink& sink, RunFolder* folder, std::int64_t checkpoint_every,
              bool progress) {
  const auto start = std::chrono::steady_clock::now();
  auto last_report = start;
  std::int64_t advances = 0;
  while (!trainer.finished()) {
    const json row = trainer.Advance(sink);
    ++advances;
    if (folder) {
      folder->AppendRow(row, trainer.units_done());
      if (checkpoint_every > 0 && advances % checkpoint_every == 0 && !trainer.finished()) folder->Checkpoint(trainer);
    }
    const auto now = std::chrono::steady_clock::now();
    if (progress && now - last_report > std::chrono::seconds(5)) {
      std::fprintf(stderr, "%s: %lld/%lld %s\n", trainer.scenario().c_str(), static_cast<long long>(trainer.units_done()),
                   static_cast<long long>(trainer.units_total()), row.dump().c_str());
      last_report = now;
    }
  }
  json summary = trainer.Summary();
  summary["weights_digest"] = WeightsDigest(trainer.ExportWeights());
  if (const auto* ball = dynamic_cast<const engine::BallTrainer*>(&trainer)) {
    if (const auto* g = dynamic_cast<const engine::RankReducer*>(&ball->reducer()); g && g->stats().reduces > 0) {
      const auto& st = g->stats();
      summary["mpi"] = {{"ranks", g->size()},
                        {"reduces", st.reduces},
                        {"bytes_per_reduce", st.bytes / static_cast<double>(st.reduces)},
                        {"bytes_sent_per_reduce", st.bytes_sent / static_cast<double>(st.reduces)},
                        {"ms_per_reduce", 1e3 * st.seconds / static_cast<double>(st.reduces)},
                        {"wait_ms_per_reduce", 1e3 * st.wait_seconds / static_cast<double>(st.reduces)},
                        {"exchange_ms_per_reduce", 1e3 * st.exchange_seconds / static_cast<double>(st.reduces)},
                        {"sum_ms_per_reduce", 1e3 * st.sum_seconds / static_cast<double>(st.reduces)}};
    }
  }
  if (folder) folder->Finish(trainer, summary);
  return summary;
}

}  // namespace spikefly::cli

namespace spikefly::cli {

void AddTrainFlags(CLI::App* cmd, TrainFlags& flags) {
  cmd->add_option("--resume", flags.resume,
                  "Continue the run in this folder (made by --out) from its last checkpoint, on any number of "
                  "threads or MPI ranks; the other flags but --threads are taken from its run.json, except a budget "
                  "flag (--episodes, --iterations), which extends a finished or interrupted run to that budget")
      ->excludes("--out");
  cmd->add_option("--checkpoint-every", flags.checkpoint_every,
                  "Checkpoint the run folder every N units (batches or sweeps); 0: at the end only")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1'000'000'000}))
      ->capture_default_str();
  cmd->add_option("--mpi-reduce", flags.mpi_reduce,
                  "Under mpirun, how the ranks sum a ball batch's gradients (the same bits either way): gather (every "
                  "rank sums every episode; fastest on a few ranks) or owner (each rank sums its columns, "
                  "then the slices are gathered; traffic and summing per rank shrink as 1/ranks)")
      ->check(CLI::IsMember({"gather", "owner"}))
      ->capture_default_str();
  cmd->add_option("--mpi-schedule", flags.mpi_schedule,
                  "Under mpirun, how a ball batch's episodes are split over the ranks (the same bits either way): "
                  "cost (fixed shares balanced by each throw's expected length), dynamic (the ranks draw the "
                  "episodes, longest first, from a counter on rank 0: a rank slowed by a busy core runs fewer), "
                  "or auto (dynamic when every rank is on one machine, else cost)")
      ->check(CLI::IsMember({"auto", "cost", "dynamic"}))
      ->capture_default_str();
}

TrainResult RunTrainCommand(RunRequest request, const TrainFlags& flags, engine::EventSink& sink,
                            const std::function<void(json& config)>& adjust) {
  const Ranks& ranks = Ranks::Get();
  TrainResult out;
  std::string checkpoint, init_bytes;
  std::optional<engine::WeightsExport> init;
  bool extended = false;
  if (!flags.resume.empty()) {
    // Rank 0 reads the folder; every rank gets the same request and state.
    std::string record;
    if (ranks.writer()) {
      const RunRequest stored = RunFolder::ReadRequest(flags.resume);
      if (stored.scenario != request.scenario)
        throw std::invalid_argument("resume: \"" + flags.resume + "\" is a " + stored.scenario + " run, not " +
                                    request.scenario);
      out.folder = RunFolder::Reopen(flags.resume);
      checkpoint = out.folder->CheckpointBytes();
      if (const auto w = out.folder->InitWeights()) init_bytes = engine::WriteSafetensors(*w);
      record = json{{"seed", stored.seed}, {"config", stored.config}, {"budget", stored.budget}}.dump();
    }
    const json r = json::parse(ranks.Broadcast(record));
    checkpoint = ranks.Broadcast(checkpoint);
    init_bytes = ranks.Broadcast(init_bytes);
    if (!init_bytes.empty()) init = engine::ReadSafetensors(init_bytes);
    request.seed = r["seed"].get<std::uint64_t>();
    request.config = r["config"];
    // A budget flag given with --resume (the same on every rank) replaces
    // the stored budget: it extends (or shortens) the run.
    extended = !request.budget.empty() && request.budget != r["budget"];
    if (!extended) request.budget = r["budget"];
    if (adjust) adjust(request.config);
  }
  out.trainer = engine::MakeTrainer(request.scenario, request.seed, request.config, request.budget,
                                    init ? &*init : request.init);
  Distribute(*out.trainer, ranks,
             flags.mpi_reduce == "owner" ? engine::ReduceProtocol::kOwner : engine::ReduceProtocol::kGather,
             flags.mpi_schedule);
  if (!flags.resume.empty()) {
    out.trainer->LoadCheckpoint(checkpoint);
    if (out.trainer->units_done() > out.trainer->units_total())
      throw std::invalid_argument("resume: the budget " + request.budget.dump() + " is " +
                                  std::to_string(out.trainer->units_total()) + " units, below the " +
                                  std::to_string(out.trainer->units_done()) + " the run has trained");
    if (out.folder && extended) out.folder->SetBudget(request.budget);
    if (out.folder) out.folder->Resumed(*out.trainer);
  } else if (!flags.out.empty() && ranks.writer()) {
    out.folder = RunFolder::Create(flags.out, request, *out.trainer);
  }
  out.summary = DriveRun(*out.trainer, sink, out.folder.get(), flags.checkpoint_every, ranks.writer());
  return out;
}

void WriteEpisodeRunFiles(const TrainResult& r, const std::string& episodes_csv) {
  if (!r.folder) return;
  const fs::path dir = r.folder->dir();
  std::string batches;
  for (const nlohmann::json& row : r.folder->Rows())
    batches += (batches.empty() ? CsvLine(row, true) : "") + CsvLine(row, false);
  WriteText(dir / "metrics.csv", episodes_csv);
  WriteText(dir / "batches.csv", batches);
  WriteText(dir / "weights.json", engine::WeightsToJson(r.trainer->ExportWeights()).dump() + "\n");
}

}  // namespace spikefly::cli
