// `spikefly train <scenario>` and `spikefly eval <scenario>`: the engine's
// trainers driven from the command line (the server drives the same ones).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/cli/commands.h"
#include "server/cli/io.h"
#include "server/cli/run_driver.h"
#include "server/cli/param_flags.h"
#include "server/engine/config_json.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/weights_json.h"

namespace spikefly::cli {
namespace {

// Stream events are for the server's live view; the CLI drops them.
class DropSink final : public engine::EventSink {
 public:
  void Publish(engine::Event) override {}
};

std::vector<int> ParseCell(const std::string& text, const char* flag) {
  std::vector<int> rc;
  std::stringstream in(text);
  std::string part;
  while (std::getline(in, part, ',')) {
    try {
      std::size_t used = 0;
      rc.push_back(std::stoi(part, &used));
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      rc.clear();
      break;
    }
  }
  if (rc.size() != 2) throw std::invalid_argument(std::string(flag) + ": expected ROW,COL (got \"" + text + "\")");
  return rc;
}

std::pair<std::uint64_t, std::uint64_t> ParseSeedRange(const std::string& text) {
  const auto dash = text.find('-');
  try {
    std::size_t used = 0;
    const std::uint64_t a = std::stoull(text.substr(0, dash), &used);
    std::uint64_t b = a;
    if (dash != std::string::npos) b = std::stoull(text.substr(dash + 1), &used);
    if (b >= a && b - a < 100000) return {a, b};
  } catch (const std::exception&) {
  }
  throw std::invalid_argument("seeds: expected A-B with A <= B (got \"" + text + "\")");
}

// Median, min and max of numbers.
nlohmann::json MedianRange(std::vector<double> xs) {
  std::sort(xs.begin(), xs.end());
  const std::size_t n = xs.size();
  const double median = n % 2 ? xs[n / 2] : 0.5 * (xs[n / 2 - 1] + xs[n / 2]);
  return {{"median", median}, {"min", xs.front()}, {"max", xs.back()}};
}

// Median, min and max over the runs of every numeric summary field.
nlohmann::json AggregateSummaries(const std::vector<nlohmann::json>& rows) {
  nlohmann::json out = {{"seeds", rows.size()}};
  for (const auto& [key, value] : rows.front().items()) {
    if (!value.is_number() || key == "seed") continue;
    std::vector<double> xs;
    for (const auto& r : rows) xs.push_back(r[key].get<double>());
    out[key] = MedianRange(std::move(xs));
  }
  return out;
}

void AddGridworld(CLI::App* train, CLI::App* eval) {
  struct Options {
    engine::GridworldConfig config = engine::GridworldPreset("spikefly");  // --help shows its defaults
    std::uint64_t seed = 1;
    std::string method = "spikefly", destination, start, mode = "sweep";
    TrainFlags run;
    std::int64_t iterations = 0;
    std::string seeds;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = train->add_subcommand("gridworld", "Train the spiking actor-critic on the 5x5 gridworld (paper 4.1)");
  cmd->add_option("--seed", o->seed, "Run seed (weights, destination, action sampling)")->capture_default_str();
  cmd->add_option("--destination", o->destination, "Destination ROW,COL (default: drawn from the seed)");
  cmd->add_option("--start", o->start, "Start ROW,COL of the latency metric (default: farthest corner)");
  cmd->add_option("--method", o->method, "spikefly: the improved method (README); reference: the paper's, "
                                         "Table 1 as given. Parameter flags override the preset's values")
      ->check(CLI::IsMember({"spikefly", "reference"}))
      ->capture_default_str();
  cmd->add_option("--iterations", o->iterations, "Sweeps (or episode batches) to train [spikefly: 2000, reference: 200]")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{10'000'000}));
  cmd->add_option("--mode", o->mode, "sweep: every state once per iteration, then one update; "
                                     "episodic: episodes from random starts, online updates")
      ->check(CLI::IsMember({"sweep", "episodic"}))
      ->capture_default_str();
  cmd->add_option("--out", o->run.out,
                  "Make this folder the run's (the server's layout: run.json, status.json, metrics.jsonl, "
                  "checkpoint.bin) with metrics.csv and final.json (values, policy, weights); with --seeds, one "
                  "folder per seed plus curve.csv (per-iteration median/min/max over the seeds) and summary.json");
  AddTrainFlags(cmd, o->run);
  cmd->add_option("--seeds", o->seeds,
                  "Train once per seed A-B instead (e.g. 1-10): one summary line per seed, then the "
                  "medians, minima and maxima over the seeds at 1/4, 1/2 and all of the budget (docs/results.md)")
      ->excludes("--resume");
  AddParamFlags(cmd, o->config.lif, "Neuron parameters (lif)");
  AddParamFlags(cmd, o->config.agent, "Actor-critic parameters (agent)");
  AddParamFlags(cmd, o->config.gridworld, "Gridworld parameters", {"dest_row", "dest_col", "start_row", "start_col"});
  AddParamFlags(cmd, o->config.training, "Training parameters", {"sweep"});
  cmd->callback([o, cmd] {
    const engine::GridworldConfig& c = o->config;
    nlohmann::json overrides = {{"method", o->method},
                                {"lif", GivenFlags(cmd, c.lif)},
                                {"agent", GivenFlags(cmd, c.agent)},
                                {"gridworld", GivenFlags(cmd, c.gridworld)},
                                {"training", GivenFlags(cmd, c.training)}};
    if (!o->destination.empty()) {
      const auto rc = ParseCell(o->destination, "destination");
      overrides["gridworld"]["dest_row"] = rc[0];
      overrides["gridworld"]["dest_col"] = rc[1];
    }
    if (!o->start.empty()) {
      const auto rc = ParseCell(o->start, "start");
      overrides["gridworld"]["start_row"] = rc[0];
      overrides["gridworld"]["start_col"] = rc[1];
    }
    overrides["training"]["sweep"] = o->mode == "sweep" ? 1 : 0;
    nlohmann::json budget = nlohmann::json::object();
    if (o->iterations > 0) budget["iterations"] = o->iterations;
    if (o->seeds.empty()) {
      DropSink sink;
      TrainResult r = RunTrainCommand(RunRequest::For("gridworld", o->seed, overrides, budget), o->run, sink, nullptr);
      if (r.folder) {
        const std::filesystem::path dir = r.folder->dir();
        std::string csv;
        for (const nlohmann::json& row : r.folder->Rows()) csv += (csv.empty() ? CsvLine(row, true) : "") + CsvLine(row, false);
        WriteText(dir / "metrics.csv", csv);
        nlohmann::json final_json = r.trainer->Evaluate(0);
        final_json["config"] = r.trainer->config();
        final_json["weights"] = engine::WeightsToJson(r.trainer->ExportWeights());
        WriteText(dir / "final.json", final_json.dump(1) + "\n");
      }
      if (Ranks::Get().writer()) std::printf("%s\n", r.summary.dump().c_str());
      return;
    }
    if (Ranks::Get().distributed()) throw std::invalid_argument("seeds: under mpirun use `spikefly sweep --seeds`");
    const auto range = ParseSeedRange(o->seeds);
    std::vector<nlohmann::json> rows;
    std::vector<std::vector<nlohmann::json>> curves;  // per seed, per iteration
    for (std::uint64_t seed = range.first; seed <= range.second; ++seed) {
      auto trainer = engine::MakeTrainer("gridworld", seed, overrides, budget);
      DropSink sink;
      std::string csv;
      curves.emplace_back();
      while (!trainer->finished()) {
        curves.back().push_back(trainer->Advance(sink));
        if (csv.empty()) csv = CsvLine(curves.back().back(), true);
        csv += CsvLine(curves.back().back(), false);
      }
      rows.push_back(trainer->Summary());
      std::printf("%s\n", rows.back().dump().c_str());
      if (!o->run.out.empty()) {
        const auto dir = std::filesystem::path(o->run.out) / ("seed_" + std::to_string(seed));
        std::filesystem::create_directories(dir);
        WriteText(dir / "metrics.csv", csv);
      }
    }
    // The learning curve over the seeds, and its value at 1/4, 1/2 and all of the budget.
    const std::vector<std::string> keys = {"sigma_v", "sigma_v_paper", "latency_sampled", "latency"};
    const std::size_t n_it = curves.front().size();
    std::string curve = "iteration";
    for (const auto& k : keys) curve += "," + k + "_median," + k + "_min," + k + "_max";
    curve += "\n";
    nlohmann::json at = nlohmann::json::object();
    for (std::size_t i = 0; i < n_it; ++i) {
      curve += std::to_string(i + 1);
      nlohmann::json point;
      for (const auto& k : keys) {
        std::vector<double> xs;
        for (const auto& run : curves) xs.push_back(run[i][k].get<double>());
        point[k] = MedianRange(std::move(xs));
        curve += "," + point[k]["median"].dump() + "," + point[k]["min"].dump() + "," + point[k]["max"].dump();
      }
      curve += "\n";
      if (i + 1 == n_it / 4 || i + 1 == n_it / 2 || i + 1 == n_it) at[std::to_string(i + 1)] = point;
    }
    nlohmann::json aggregate = AggregateSummaries(rows);
    aggregate["at_iteration"] = at;
    std::printf("%s\n", aggregate.dump().c_str());
    if (!o->run.out.empty()) {
      WriteText(std::filesystem::path(o->run.out) / "curve.csv", curve);
      WriteText(std::filesystem::path(o->run.out) / "summary.json", aggregate.dump(1) + "\n");
    }
  });

  auto weights = std::make_shared<std::string>();
  CLI::App* ev = eval->add_subcommand("gridworld", "Re-compute the gridworld metrics from saved weights");
  ev->add_option("--weights", *weights, "final.json of `train --out`, or a weights JSON export")->required();
  ev->callback([weights] {
    const engine::WeightsExport w = LoadWeights(*weights);
    if (w.metadata.value("scenario", "") != "gridworld")
      throw std::invalid_argument("weights: not gridworld weights (metadata.scenario = " +
                                  w.metadata.value("scenario", std::string("?")) + ")");
    nlohmann::json config = {{"method", w.metadata.value("method", std::string("spikefly"))},
                             {"lif", w.metadata.value("lif", nlohmann::json::object())},
                             {"agent", w.metadata.value("agent", nlohmann::json::object())},
                             {"gridworld", w.metadata.value("gridworld", nlohmann::json::object())},
                             {"training", w.metadata.value("training", nlohmann::json::object())}};
    auto trainer = engine::MakeTrainer("gridworld", w.metadata.value("seed", std::uint64_t{0}), config,
                                       {{"iterations", 1}}, &w);  // evaluation only: the budget is never trained
    nlohmann::json result = trainer->Evaluate(0);
    result["iterations"] = w.metadata.value("iterations", 0);
    std::printf("%s\n", result.dump().c_str());
  });
}

}  // namespace

void AddTrainCommands(CLI::App& app) {
  CLI::App* train = app.add_subcommand("train", "Train an agent headless (the server runs the same code)");
  train->require_subcommand(1);
  CLI::App* eval = app.add_subcommand("eval", "Evaluate saved weights");
  eval->require_subcommand(1);
  AddGridworld(train, eval);
}

}  // namespace spikefly::cli
