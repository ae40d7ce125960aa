// `spikefly train window` and `spikefly eval window`: the window trainer
// (learning from Bullet flights) driven from the command line, under the
// `train` and `eval` parents made by AddTrainCommands.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/cli/commands.h"
#include "server/cli/io.h"
#include "server/cli/run_driver.h"
#include "server/engine/trainer.h"
#include "server/engine/weights_json.h"
#include "server/engine/window_trainer.h"

namespace spikefly::cli {

using nlohmann::json;

void AddWindowCommands(CLI::App& app) {
  CLI::App* train = nullptr;
  CLI::App* eval = nullptr;
  for (CLI::App* p : app.get_subcommands([](const CLI::App*) { return true; })) {
    if (p->get_name() == "train") train = p;
    if (p->get_name() == "eval") eval = p;
  }
  if (!train || !eval) throw std::logic_error("AddWindowCommands: call AddTrainCommands first");

  struct Options {
    std::uint64_t seed = 1;
    std::int64_t episodes = -1;
    int threads = 2;
    int placements = 500;
    bool baselines = false;
    std::string config, init;
    TrainFlags run;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = train->add_subcommand(
      "window", "Train the spiking actor-critic on parallel Bullet window-crossing flights (wind, varied windows, "
                "noisy images); it starts from the gridworld-trained actor unless training.init_gridworld is 0");
  cmd->add_option("--seed", o->seed, "Run seed (weights, placements, exploration)")->capture_default_str();
  cmd->add_option("--episodes", o->episodes, "Training flights (0: evaluate the start weights) [640]")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{100'000'000}));
  cmd->add_option("--threads", o->threads, "Worker threads (the result does not depend on it)")
      ->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--placements", o->placements, "Held-out placements of the final evaluation")
      ->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--init", o->init, "Start from these weights (weights.json of `train gridworld` with destination "
                                     "(2, 2), or of `train window`)");
  cmd->add_flag("--baselines", o->baselines, "Also fly the gridworld actor, the scripted controller and the oracle "
                                             "on the final evaluation's placements");
  cmd->add_option("--out", o->run.out, "Make this folder the run's: run.json, status.json, metrics.jsonl, checkpoint.bin "
                                       "(the server's layout: `serve --data` on its parent lists it), init.safetensors "
                                       "(with --init), metrics.csv (per flight), batches.csv, weights.json, final.json");
  AddTrainFlags(cmd, o->run);
  cmd->add_option("--config", o->config,
                  "Overrides as JSON (or @FILE): {\"scenario\": {\"clean\": true, \"wind\": {...}, ...}, "
                  "\"training\": {...}, \"gridworld\": {...}, \"scripted\": {...}}; `spikefly eval window --defaults` "
                  "prints every field");
  cmd->callback([o] {
    json overrides = ReadConfigArgument(o->config);
    overrides["training"]["threads"] = o->threads;
    overrides["placements"] = o->placements;
    json budget = json::object();
    if (o->episodes >= 0) budget["episodes"] = o->episodes;
    std::unique_ptr<engine::WeightsExport> init;
    if (!o->init.empty()) init = std::make_unique<engine::WeightsExport>(LoadWeights(o->init, "init"));
    EpisodeCsvSink sink;
    RunRequest request = RunRequest::For("window", o->seed, overrides, budget);
    request.init = init.get();
    request.init_label = o->init;
    // The run folder, checkpoints and --resume as for `train ball` (run_driver.h).
    TrainResult r = RunTrainCommand(std::move(request), o->run, sink,
                                    [o](json& c) { c["training"]["threads"] = o->threads; });
    json summary = r.summary;
    if (o->baselines) {
      const auto& w = dynamic_cast<const engine::WindowTrainer&>(*r.trainer);
      summary["baselines"] = w.EvaluateWithBaselines(o->seed)["baselines"];
    }
    if (r.folder) {
      const std::filesystem::path dir = r.folder->dir();
      WriteEpisodeRunFiles(r, sink.csv);
      json final_json = summary;
      final_json["config"] = r.trainer->config();
      WriteText(dir / "final.json", final_json.dump(1) + "\n");
    }
    std::printf("%s\n", summary.dump().c_str());
  });

  struct EvalOptions {
    std::string weights, config;
    int episodes = 500;
    std::uint64_t seed = 1;
    int threads = 2;
    bool baselines = false;
    bool defaults = false;
    std::string flights;
    bool flights_camera = false;
  };
  auto e = std::make_shared<EvalOptions>();
  CLI::App* ev = eval->add_subcommand(
      "window", "Fly saved window (or gridworld, destination (2, 2)) weights through held-out windows");
  ev->add_option("--weights", e->weights, "weights.json of `train window --out` (or of `train gridworld`)");
  ev->add_option("--episodes", e->episodes, "Held-out placements")->check(CLI::Range(1, 1000000))->capture_default_str();
  ev->add_option("--seed", e->seed, "Seed of the held-out placements")->capture_default_str();
  ev->add_option("--threads", e->threads, "Worker threads")->check(CLI::Range(1, 256))->capture_default_str();
  ev->add_option("--config", e->config, "Overrides of the weights' config as JSON (or @FILE), e.g. other wind: "
                                        "{\"scenario\": {\"wind\": {\"steady_lateral_max_mps\": 3}}}");
  ev->add_flag("--baselines", e->baselines, "Also fly the gridworld actor, the scripted controller and the oracle "
                                            "on the same placements");
  ev->add_option("--flights", e->flights, "Write every flight of the spiking pilot (and, with --baselines, of each "
                                          "baseline) to this JSON-lines file: placement, outcome, each decision's "
                                          "perceived and true state, confidence and action");
  ev->add_flag("--flights-camera", e->flights_camera, "With --flights: each decision also carries its camera frame "
                                                     "(PNG, base64) and the detected outline");
  ev->add_flag("--defaults", e->defaults, "Print the complete default configuration and exit");
  ev->callback([e] {
    if (e->defaults) {
      std::printf("%s\n", engine::ToJson(engine::WindowConfigFromJson(json::object())).dump(1).c_str());
      return;
    }
    if (e->weights.empty()) throw std::invalid_argument("weights: --weights FILE is required");
    const engine::WeightsExport w = LoadWeights(e->weights, "weights");
    const std::string scenario = w.metadata.value("scenario", std::string("?"));
    json config = json::object();
    if (scenario == "window") {
      config = w.metadata.value("config", json::object());
    } else if (scenario == "gridworld") {
      const json grid = w.metadata.value("gridworld", json::object());
      if (grid.value("dest_row", -1) != 2 || grid.value("dest_col", -1) != 2)
        throw std::invalid_argument("weights: the gridworld actor must be trained with destination (2, 2)");
      config["gridworld"] = {{"method", w.metadata.value("method", std::string("spikefly"))},
                             {"lif", w.metadata.value("lif", json::object())},
                             {"agent", w.metadata.value("agent", json::object())},
                             {"gridworld", grid}};
      config["training"]["init_gridworld"] = 1;
    } else {
      throw std::invalid_argument("weights: not window or gridworld weights (metadata.scenario = " + scenario + ")");
    }
    config.merge_patch(ReadConfigArgument(e->config));
    config["training"]["threads"] = e->threads;
    config["placements"] = e->episodes;
    auto trainer = engine::MakeTrainer("window", w.metadata.value("seed", std::uint64_t{0}), config,
                                       {{"episodes", 1}}, &w);  // evaluation only: the budget is never trained
    const auto& t = dynamic_cast<const engine::WindowTrainer&>(*trainer);
    json result;
    if (e->flights.empty()) {
      result = e->baselines ? t.EvaluateWithBaselines(e->seed) : t.Evaluate(e->seed);
    } else {
      // The same evaluations, each flight logged (one JSON line per flight and pilot).
      std::string lines;
      const std::pair<const char*, engine::WindowPilot> pilots[] = {{"spiking", engine::WindowPilot::kSpiking},
                                                                    {"gridworld", engine::WindowPilot::kGridworld},
                                                                    {"scripted", engine::WindowPilot::kScripted},
                                                                    {"oracle", engine::WindowPilot::kOracle},
                                                                    {"oracle_diagonal",
                                                                     engine::WindowPilot::kOracleDiagonal}};
      for (const auto& [name, pilot] : pilots) {
        if (!e->baselines && pilot != engine::WindowPilot::kSpiking) continue;
        std::vector<json> log;
        const json r = t.EvaluatePilot(pilot, e->seed, e->episodes, &log, e->flights_camera).ToJson();
        if (pilot == engine::WindowPilot::kSpiking) {
          result = r;
          result["scenario"] = "window";
          result["placements"] = e->episodes;
          result["input_code"] = t.config()["training"]["input_code"];
        } else {
          result["baselines"][name] = r;
        }
        for (json& f : log) {
          f["pilot"] = name;
          lines += f.dump() + "\n";
        }
      }
      WriteText(e->flights, lines);
    }
    result["seed"] = e->seed;
    result["weights_scenario"] = scenario;
    std::printf("%s\n", result.dump().c_str());
  });
}

}  // namespace spikefly::cli
