// `spikefly sweep`: one scenario over a Cartesian grid of parameter values
// times seeds (server/engine/sweep.h), into a data directory that
// `spikefly serve --data DIR` lists: DIR/<run id>/ per run (the server's
// run folder layout) and DIR/sweeps/<sweep id>/{sweep.json, sweep.csv}.
// Under mpirun the runs are spread over the ranks (run i on rank i mod R,
// one run per rank at a time, the rank's threads for its episodes); each run
// folder is written by the rank that trains it (a shared file system), and
// rank 0 writes sweep.json and sweep.csv. Without mpirun, --jobs runs at a
// time in this process.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/cli/commands.h"
#include "server/cli/io.h"
#include "server/cli/run_driver.h"
#include "server/engine/sweep.h"
#include "server/engine/thread_pool.h"
#include "server/engine/weights_json.h"
#include "server/runs/run_store.h"

namespace spikefly::cli {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

class DropSink final : public engine::EventSink {
 public:
  void Publish(engine::Event) override {}
};

std::string NewSweepId() {
  const std::string stamp = server::NowStamp();
  std::random_device rd;
  char buf[64];
  std::snprintf(buf, sizeof buf, "sweep-%s-%04x", stamp.c_str(), static_cast<unsigned>(rd() & 0xffffu));
  return buf;
}

json ParseJsonFlag(const std::string& text, const char* field) {
  if (text.empty()) return json::object();
  if (text[0] == '@') return ReadJson(text.substr(1), field);
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    throw std::invalid_argument(std::string(field) + ": must be a JSON object (or @FILE)");
  return j;
}

std::string Describe(const engine::SweepPoint& p) {
  std::string s = "seed=" + std::to_string(p.seed);
  for (const auto& [k, v] : p.varied.items()) s += " " + k + "=" + (v.is_string() ? v.get<std::string>() : v.dump());
  return s;
}

}  // namespace

void AddSweepCommand(CLI::App& app) {
  struct Options {
    std::string scenario = "ball", seeds = "1", config, budget, out;
    std::vector<std::string> sets;
    int threads = 1;
    int jobs = 2;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("sweep", "Train one scenario over a grid of parameter values x seeds "
                                              "(under mpirun: the runs spread over the ranks)");
  cmd->add_option("--scenario", o->scenario, "ball, gridworld or window")
      ->check(CLI::IsMember({"ball", "gridworld", "window"}))->capture_default_str();
  cmd->add_option("--seeds", o->seeds, "Seeds of every grid point: A-B or a list (1-8, 1,3,5)")->capture_default_str();
  cmd->add_option("--set", o->sets, "A varied field and its values, FIELD=V1,V2,... (dotted config path, e.g. "
                                    "snn.alpha=0.02,0.05 or training.lambda=0.8,0.9); repeat for more axes");
  cmd->add_option("--config", o->config, "Base overrides of every run as JSON (or @FILE), as `train --config`");
  cmd->add_option("--budget", o->budget, "Budget of every run as JSON, e.g. {\"episodes\": 400} (ball) or "
                                         "{\"iterations\": 300} (gridworld, window)");
  cmd->add_option("--threads", o->threads, "Worker threads of each ball run (the results do not depend on it)")
      ->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--jobs", o->jobs, "Runs at a time without mpirun (under mpirun: one per rank)")
      ->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--out", o->out, "Data directory to write (serve it with `spikefly serve --data DIR`)")->required();
  cmd->callback([o] {
    const Ranks& ranks = Ranks::Get();
    engine::SweepSpec spec;
    spec.scenario = o->scenario;
    spec.seeds = engine::ParseSeeds(o->seeds);
    for (const std::string& s : o->sets) {
      engine::SweepAxis axis = engine::ParseSetFlag(s);
      for (const engine::SweepAxis& a : spec.grid)
        if (a.field == axis.field) throw std::invalid_argument("grid." + axis.field + ": the field is varied twice");
      spec.grid.push_back(std::move(axis));
    }
    spec.config = ParseJsonFlag(o->config, "config");
    if (o->scenario == "ball" && !spec.config["training"].contains("threads"))
      spec.config["training"]["threads"] = o->threads;
    spec.budget = ParseJsonFlag(o->budget, "budget");
    // Round-trip through the request form: the same checks as the REST API.
    spec = engine::SweepSpecFromJson(engine::ToJson(spec));
    const std::vector<engine::SweepPoint> points = engine::ExpandSweep(spec);

    const std::string id = ranks.Broadcast(ranks.writer() ? NewSweepId() : std::string());
    std::vector<std::string> run_ids;
    for (const engine::SweepPoint& p : points) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "-%03d", p.index);
      run_ids.push_back(id + buf);
    }
    const fs::path data(o->out);
    const fs::path sweep_dir = data / "sweeps" / id;
    const std::string created_at = NowIso();
    if (ranks.writer()) {
      fs::create_directories(sweep_dir);
      server::WriteFileAtomic(sweep_dir / "sweep.json",
                              engine::SweepRecordJson(id, spec, run_ids, created_at).dump(2) + "\n");
    }
    if (ranks.world()) ranks.world()->Barrier();  // the data directory exists before any rank writes into it

    // This rank's runs; their summaries by point index.
    std::vector<int> mine;
    for (const engine::SweepPoint& p : points)
      if (p.index % ranks.size() == ranks.rank()) mine.push_back(p.index);
    std::vector<json> summaries(points.size());
    std::mutex print_mu;
    std::atomic<int> done{0};
    const int jobs = ranks.distributed() ? 1 : o->jobs;
    engine::ThreadPool pool(std::min<int>(jobs, std::max<int>(1, static_cast<int>(mine.size()))));
    pool.Run(static_cast<int>(mine.size()), [&](int task, int) {
      const engine::SweepPoint& p = points[static_cast<std::size_t>(mine[static_cast<std::size_t>(task)])];
      const std::string& run_id = run_ids[static_cast<std::size_t>(p.index)];
      auto trainer = engine::MakeTrainer(spec.scenario, p.seed, p.config, spec.budget);
      RunRequest request = RunRequest::For(spec.scenario, p.seed, p.config, spec.budget);
      request.extra = {{"sweep", id}, {"sweep_index", p.index}, {"sweep_varied", p.varied}};
      auto folder = RunFolder::Create(data / run_id, request, *trainer);
      DropSink sink;
      json summary = DriveRun(*trainer, sink, folder.get(), 0, false);
      WriteText(folder->dir() / "weights.json", engine::WeightsToJson(trainer->ExportWeights()).dump() + "\n");
      summaries[static_cast<std::size_t>(p.index)] = summary;
      const int n = ++done;
      std::lock_guard lock(print_mu);
      std::fprintf(stderr, "sweep %s: rank %d: %d/%zu done: run %s %s %s\n", id.c_str(), ranks.rank(), n, mine.size(),
                   run_id.c_str(), Describe(p).c_str(), summary.dump().c_str());
    });

    // Every rank's summaries reach rank 0, which writes the table.
    std::vector<std::string> local;
    for (int i : mine) local.push_back(json{{"index", i}, {"summary", summaries[static_cast<std::size_t>(i)]}}.dump());
    std::vector<std::string> all = local;
    if (ranks.world()) all = ranks.world()->AllGather(local);
    if (!ranks.writer()) return;
    for (const std::string& s : all) {
      const json j = json::parse(s);
      summaries[j["index"].get<std::size_t>()] = j["summary"];
    }
    WriteText(sweep_dir / "sweep.csv", engine::SweepCsv(spec, points, run_ids, summaries));
    std::printf("%s\n", json{{"sweep", id},
                             {"runs", points.size()},
                             {"ranks", ranks.size()},
                             {"sweep_json", (sweep_dir / "sweep.json").string()},
                             {"sweep_csv", (sweep_dir / "sweep.csv").string()}}
                            .dump()
                            .c_str());
  });
}

}  // namespace spikefly::cli
