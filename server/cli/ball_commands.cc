// `spikefly train ball` and `spikefly eval ball`: the ball trainer driven
// from the command line, registered under the `train` and `eval` parents
// made by AddTrainCommands (window: window_commands.cc).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/cli/commands.h"
#include "server/cli/io.h"
#include "server/cli/run_driver.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/trainer.h"
#include "server/engine/weights_json.h"

namespace spikefly::cli {
namespace {

using nlohmann::json;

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
    json overrides = ReadConfigArgument(o->config);
    overrides["agent"] = o->agent;
    overrides["training"]["threads"] = o->threads;
    if (o->batch > 0) overrides["training"]["episodes_per_batch"] = o->batch;
    if (o->eval_every > 0) overrides["training"]["eval_every"] = o->eval_every;
    json budget = json::object();
    if (o->episodes > 0) budget["episodes"] = o->episodes;
    EpisodeCsvSink sink;
    TrainResult r = RunTrainCommand(RunRequest::For("ball", o->seed, overrides, budget), o->run, sink,
                                    [o](json& c) { c["training"]["threads"] = o->threads; });
    // Every rank evaluates (the evaluation is split across them); rank 0 writes.
    if (!o->run.out.empty() || !o->run.resume.empty()) {
      json final_json = r.trainer->Evaluate(o->seed);
      if (r.folder) {
        const std::filesystem::path dir = r.folder->dir();
        WriteEpisodeRunFiles(r, sink.csv);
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
    std::string config;
  };
  auto e = std::make_shared<EvalOptions>();
  CLI::App* ev = eval->add_subcommand("ball", "Evaluate saved ball weights on held-out throws (greedy: first spike)");
  ev->add_option("--weights", e->weights, "weights.json (or final.json) of `train ball --out`");
  ev->add_option("--episodes", e->episodes, "Held-out throws")->check(CLI::Range(1, 1000000))->capture_default_str();
  ev->add_option("--seed", e->seed, "Seed of the held-out throws")->capture_default_str();
  ev->add_option("--threads", e->threads, "Worker threads")->check(CLI::Range(1, 256))->capture_default_str();
  ev->add_option("--hist", e->hist, "Write the decision-time histogram (CSV decision_ms,count) here");
  ev->add_flag("--baselines", e->baselines,
               "Also run hover, random, left, right, oracle, camera (camera-only heuristic) and blind-best on the same throws "
               "(with their score)");
  ev->add_option("--config", e->config,
                 "Evaluate on other throws: scenario overrides as JSON or @FILE, {\"scenario\": {\"ball\": {...}}} "
                 "(scenario fields only, and {\"ann\": {\"sparse_input\": 0}} for the conventional dense forward pass; "
                 "docs/scenarios.md: paper-easy)");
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
    // The `camera` baseline's settings: the trained config's, with
    // --config's camera_policy fields over them. They stay apart from the
    // agent's config, whose tracker input (input.track_*) keeps the
    // settings it was trained with.
    json baseline_config = config;
    const json other = ReadConfigArgument(e->config);
    for (const auto& [key, value] : other.items()) {
      if (key == "ann" && value.is_object() && value.size() == 1 && value.contains("sparse_input")) {
        config["ann"]["sparse_input"] = value["sparse_input"];  // how the forward pass computes, not what it decides
        continue;
      }
      if (key == "camera_policy") {  // the settings of the `camera` baseline (a reference, not the agent)
        if (!value.is_object()) throw std::invalid_argument("config.camera_policy: must be a JSON object");
        for (const auto& [field, v] : value.items()) baseline_config["camera_policy"][field] = v;
        continue;
      }
      if (key != "scenario")
        throw std::invalid_argument("config." + key +
                                    ": eval ball --config takes scenario fields (and ann.sparse_input, camera_policy) only");
      for (const auto& [group, fields] : value.items()) {
        if (!fields.is_object()) throw std::invalid_argument("config.scenario." + group + ": must be a JSON object");
        for (const auto& [field, v] : fields.items()) {
          config["scenario"][group][field] = v;
          baseline_config["scenario"][group][field] = v;
        }
      }
    }
    config["training"]["threads"] = e->threads;
    config["training"]["eval_episodes"] = e->episodes;
    baseline_config["training"] = config["training"];
    const engine::BallConfig c = engine::BallConfigFromJson(baseline_config);  // validated with or without --baselines
    auto trainer = engine::MakeTrainer("ball", w.metadata.value("seed", std::uint64_t{0}), config,
                                       {{"episodes", 1}}, &w);  // evaluation only: the budget is never trained
    json result = trainer->Evaluate(e->seed);
    if (!e->hist.empty()) WriteText(e->hist, HistogramCsv(result["decision_hist_ms"]));
    result.erase("decision_hist_ms");
    result["seed"] = e->seed;
    if (e->baselines) {
      const std::vector<std::uint64_t> seeds = engine::BallThrowSeeds(e->seed, engine::kBallEvalStream, e->episodes);
      engine::BallLevels levels;
      levels.oracle_return = result["oracle_return"].get<double>();
      levels.blind_best_return = result["blind_best_return"].get<double>();
      for (const char* p : {"hover", "random", "left", "right", "oracle", "camera", "blind-best"}) {
        json b = engine::RunBallPolicy(p, c.scenario, seeds, e->threads, c.camera_policy).ToJson();
        b["score"] = levels.Score(b["mean_return"].get<double>());
        result["baselines"][p] = b;
      }
    }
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
}

}  // namespace spikefly::cli
