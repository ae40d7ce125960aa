// `spikefly train ball|window` and `spikefly eval ball|window`: the Bullet
// scenarios' trainers driven from the command line, registered under the
// `train` and `eval` parents made by AddTrainCommands.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "server/cli/commands.h"
#include "server/cli/io.h"
#include "server/cli/run_driver.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/trainer.h"
#include "server/engine/weights_json.h"
#include "server/engine/window_trainer.h"

namespace spikefly::cli {
namespace {

using nlohmann::json;

// --config: inline JSON, or @FILE.
json ParseOverrides(const std::string& text) {
  if (text.empty()) return json::object();
  if (text[0] == '@') return ReadJson(text.substr(1), "config");
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw std::invalid_argument("config: must be a JSON object (or @FILE)");
  return j;
}

// Collects the per-episode events for metrics.csv.
class EpisodeSink final : public engine::EventSink {
 public:
  void Publish(engine::Event e) override {
    if (e.type != "episode") return;
    if (csv.empty()) csv = CsvLine(e.data, true);
    csv += CsvLine(e.data, false);
  }
  std::string csv;
};

std::string HistogramCsv(const json& hist) {
  std::string csv = "decision_ms,count\n";
  for (std::size_t ms = 0; ms < hist.size(); ++ms) csv += std::to_string(ms) + "," + hist[ms].dump() + "\n";
  return csv;
}

void AddBall(CLI::App* train, CLI::App* eval) {
  struct Options {
    std::uint64_t seed = 1;
    std::int64_t episodes = 0;
    int threads = 2;
    int batch = 0;
    int eval_every = 0;
    std::string agent = "snn", config;
    TrainFlags run;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = train->add_subcommand("ball", "Train an actor-critic to dodge a thrown ball (paper 4.3)");
  cmd->add_option("--seed", o->seed, "Run seed (weights, throws, action sampling)")->capture_default_str();
  cmd->add_option("--episodes", o->episodes, "Training episodes (throws) [4000]")->check(CLI::Range(std::int64_t{1}, std::int64_t{100'000'000}));
  cmd->add_option("--threads", o->threads, "Worker threads (the result does not depend on it)")
      ->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--agent", o->agent, "snn: spiking hidden-layer actor-critic; ann: conventional MLP actor-critic")
      ->check(CLI::IsMember({"snn", "ann"}))->capture_default_str();
  cmd->add_option("--batch", o->batch, "Episodes per batch (one weight snapshot, one update) [16]")->check(CLI::Range(1, 4096));
  cmd->add_option("--eval-every", o->eval_every, "Evaluate on the held-out throws every N batches (learning curve)")
      ->check(CLI::Range(0, 1000000));
  cmd->add_option("--out", o->run.out, "Make this folder the run's: run.json, status.json, metrics.jsonl, checkpoint.bin "
                                       "(the server's layout: `serve --data` on its parent lists it), metrics.csv (per "
                                       "episode), batches.csv (per batch), weights.json, final.json, decision_hist.csv");
  AddTrainFlags(cmd, o->run);
  cmd->add_option("--config", o->config,
                  "Overrides of the default config as JSON (or @FILE): {\"snn\": {\"beta\": 0.05}, \"training\": {...}, "
                  "\"scenario\": {\"ball\": {...}}}; `spikefly eval ball --defaults` prints every field");
  cmd->callback([o] {
    json overrides = ParseOverrides(o->config);
    overrides["agent"] = o->agent;
    overrides["training"]["threads"] = o->threads;
    if (o->batch > 0) overrides["training"]["episodes_per_batch"] = o->batch;
    if (o->eval_every > 0) overrides["training"]["eval_every"] = o->eval_every;
    json budget = json::object();
    if (o->episodes > 0) budget["episodes"] = o->episodes;
    EpisodeSink sink;
    TrainResult r = RunTrainCommand({"ball", o->seed, overrides, budget}, o->run, sink,
                                    [o](json& c) { c["training"]["threads"] = o->threads; });
    // Every rank evaluates (the evaluation is split across them); rank 0 writes.
    if (!o->run.out.empty() || !o->run.resume.empty()) {
      json final_json = r.trainer->Evaluate(o->seed);
      if (r.folder) {
        const std::filesystem::path dir = r.folder->dir();
        std::string batches;
        for (const json& row : r.folder->Rows()) batches += (batches.empty() ? CsvLine(row, true) : "") + CsvLine(row, false);
        WriteText(dir / "metrics.csv", sink.csv);
        WriteText(dir / "batches.csv", batches);
        WriteText(dir / "weights.json", engine::WeightsToJson(r.trainer->ExportWeights()).dump() + "\n");
        WriteText(dir / "decision_hist.csv", HistogramCsv(final_json["decision_hist_ms"]));
        final_json["summary"] = r.summary;
        final_json["config"] = r.trainer->config();
        WriteText(dir / "final.json", final_json.dump(1) + "\n");
      }
    }
    if (Ranks::Get().writer()) std::printf("%s\n", r.summary.dump().c_str());
  });

  struct EvalOptions {
    std::string weights, hist;
    int episodes = 200;
    std::uint64_t seed = 1;
    int threads = 2;
    bool baselines = false;
    bool defaults = false;
  };
  auto e = std::make_shared<EvalOptions>();
  CLI::App* ev = eval->add_subcommand("ball", "Evaluate saved ball weights on held-out throws (greedy: first spike)");
  ev->add_option("--weights", e->weights, "weights.json (or final.json) of `train ball --out`");
  ev->add_option("--episodes", e->episodes, "Held-out throws")->check(CLI::Range(1, 1000000))->capture_default_str();
  ev->add_option("--seed", e->seed, "Seed of the held-out throws")->capture_default_str();
  ev->add_option("--threads", e->threads, "Worker threads")->check(CLI::Range(1, 256))->capture_default_str();
  ev->add_option("--hist", e->hist, "Write the decision-time histogram (CSV decision_ms,count) here");
  ev->add_flag("--baselines", e->baselines, "Also run hover, random and oracle on the same throws");
  ev->add_flag("--defaults", e->defaults, "Print the complete default configuration and exit");
  ev->callback([e] {
    if (e->defaults) {
      std::printf("%s\n", engine::ToJson(engine::BallDefaults("snn")).dump(1).c_str());
      return;
    }
    if (e->weights.empty()) throw std::invalid_argument("weights: --weights FILE is required");
    const engine::WeightsExport w = LoadWeights(e->weights);
    if (w.metadata.value("scenario", "") != "ball")
      throw std::invalid_argument("weights: not ball weights (metadata.scenario = " +
                                  w.metadata.value("scenario", std::string("?")) + ")");
    json config = w.metadata.value("config", json::object());
    config["training"]["threads"] = e->threads;
    config["training"]["eval_episodes"] = e->episodes;
    auto trainer = engine::MakeTrainer("ball", w.metadata.value("seed", std::uint64_t{0}), config,
                                       {{"episodes", 1}}, &w);  // not trained: the smallest valid budget
    json result = trainer->Evaluate(e->seed);
    if (!e->hist.empty()) WriteText(e->hist, HistogramCsv(result["decision_hist_ms"]));
    result.erase("decision_hist_ms");
    result["seed"] = e->seed;
    if (e->baselines) {
      const engine::BallConfig c = engine::BallConfigFromJson(config);
      for (const char* p : {"hover", "random", "oracle"})
        result["baselines"][p] = engine::EvaluateBallPolicy(p, c.scenario, e->seed, e->episodes);
    }
    std::printf("%s\n", result.dump().c_str());
  });
}

void AddWindow(CLI::App* train, CLI::App* eval) {
  struct Options {
    std::uint64_t seed = 1;
    std::int64_t iterations = 0;
    int placements = 200;
    std::string config;
    TrainFlags run;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = train->add_subcommand(
      "window", "Train the spiking actor on the gridworld (destination the centre) and fly it through windows");
  cmd->add_option("--seed", o->seed, "Run seed")->capture_default_str();
  cmd->add_option("--iterations", o->iterations, "Gridworld sweeps [2000]")->check(CLI::Range(std::int64_t{1}, std::int64_t{10'000'000}));
  cmd->add_option("--placements", o->placements, "Window placements of the final evaluation")
      ->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--out", o->run.out, "Make this folder the run's (the server's layout: run.json, status.json, "
                                       "metrics.jsonl, checkpoint.bin) with weights.json and final.json");
  AddTrainFlags(cmd, o->run);
  cmd->add_option("--config", o->config, "Overrides as JSON (or @FILE): {\"gridworld\": {...}, \"scenario\": {...}}");
  cmd->callback([o] {
    json overrides = ParseOverrides(o->config);
    overrides["placements"] = o->placements;
    json budget = json::object();
    if (o->iterations > 0) budget["iterations"] = o->iterations;
    EpisodeSink sink;
    TrainResult r = RunTrainCommand({"window", o->seed, overrides, budget}, o->run, sink, nullptr);
    if (r.folder) {
      const std::filesystem::path dir = r.folder->dir();
      WriteText(dir / "weights.json", engine::WeightsToJson(r.trainer->ExportWeights()).dump() + "\n");
      json final_json = r.summary;
      final_json["config"] = r.trainer->config();
      WriteText(dir / "final.json", final_json.dump(1) + "\n");
    }
    if (Ranks::Get().writer()) std::printf("%s\n", r.summary.dump().c_str());
  });

  struct EvalOptions {
    std::string weights;
    int placements = 200;
    std::uint64_t seed = 1;
  };
  auto e = std::make_shared<EvalOptions>();
  CLI::App* ev = eval->add_subcommand("window", "Fly saved gridworld/window weights (destination (2,2)) through windows");
  ev->add_option("--weights", e->weights, "weights.json of `train window --out`, or a gridworld final.json trained "
                                          "with --destination 2,2")->required();
  ev->add_option("--placements", e->placements, "Window placements")->check(CLI::Range(1, 1000000))->capture_default_str();
  ev->add_option("--seed", e->seed, "Seed of the placements")->capture_default_str();
  ev->callback([e] {
    const engine::WeightsExport w = LoadWeights(e->weights);
    const std::string scenario = w.metadata.value("scenario", std::string("?"));
    if (scenario != "window" && scenario != "gridworld")
      throw std::invalid_argument("weights: not gridworld/window weights (metadata.scenario = " + scenario + ")");
    const json grid = w.metadata.value("gridworld", json::object());
    if (grid.value("dest_row", -1) != 2 || grid.value("dest_col", -1) != 2)
      throw std::invalid_argument("weights: the actor must be trained with destination (2, 2) (metadata.gridworld)");
    json config = {{"gridworld",
                    {{"method", w.metadata.value("method", std::string("spikefly"))},
                     {"lif", w.metadata.value("lif", json::object())},
                     {"agent", w.metadata.value("agent", json::object())},
                     {"gridworld", grid},
                     {"training", w.metadata.value("training", json::object())}}},
                   {"placements", e->placements}};
    auto trainer = engine::MakeTrainer("window", w.metadata.value("seed", std::uint64_t{0}), config,
                                       {{"iterations", 1}}, &w);  // not trained: the smallest valid budget
    json result = trainer->Evaluate(e->seed);
    result["seed"] = e->seed;
    std::printf("%s\n", result.dump().c_str());
  });
}

CLI::App* Parent(CLI::App& app, const char* name) {
  for (CLI::App* p : app.get_subcommands([](const CLI::App*) { return true; }))
    if (p->get_name() == name) return p;
  throw std::logic_error(std::string("AddBallCommands: call AddTrainCommands first (no ") + name + ")");
}

}  // namespace

void AddBallCommands(CLI::App& app) {
  CLI::App* train = Parent(app, "train");
  CLI::App* eval = Parent(app, "eval");
  AddBall(train, eval);
  AddWindow(train, eval);
}

}  // namespace spikefly::cli
