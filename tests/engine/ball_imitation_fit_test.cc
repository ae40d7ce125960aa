// The imitation step on a fixed set of (input window, teacher label) pairs
// (docs/results.md, "Seventh pass (ball9)"): the oracle flies recorded
// throws, every `stride` ms the agent's input (BallInputEncoder) is paired
// with the oracle's action `lag` ms later (a spiking window decides ~12 ms
// after it opens, and the trainer labels the decision's millisecond). The
// agent then learns the pairs alone with its own imitation step
// (BallAgentWorker::Imitate, the trainer's), and the greedy agreement on the
// moves is measured on the training pairs and on pairs of other throws: it
// separates "cannot fit the map" from "the flights' data drift".
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "scenarios/ball_policies.h"
#include "server/engine/ball_agents.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/seeding.h"

namespace spikefly::engine {
namespace {

struct Pair {
  std::vector<std::int32_t> inputs;
  int label = 0;
};

// Oracle-flown throws of (seed, stream): every stride ms the encoder's input
// and the oracle's label lag ms later (labels clipped to the agent's actions;
// with 4 actions the fly-back is `home`).
std::vector<Pair> RecordPairs(const BallConfig& c, std::uint64_t seed, std::uint64_t stream, int throws, int stride_ms,
                              int lag_ms) {
  const int n_actions = c.agent == "snn" ? c.snn.n_actions : 3;
  scenarios::BallAvoidance env(c.scenario);
  scenarios::BallOracleParams op;
  op.margin_m = c.training.imitation_margin_m;
  scenarios::OraclePolicy oracle(c.scenario, op);
  BallInputEncoder encoder(c.input, c.scenario.camera.width_px, c.scenario.camera.height_px);
  std::vector<Pair> pairs;
  for (int e = 0; e < throws; ++e) {
    const std::uint64_t s = SeedFor(seed, stream, static_cast<std::uint64_t>(e));
    scenarios::BallObservation obs = env.Reset(s);
    scenarios::BallInfo info = env.info();
    oracle.Reset(s);
    encoder.Reset();
    encoder.PushFrame(obs.events);
    const double y0 = env.start_W().y();
    std::vector<std::vector<std::int32_t>> inputs;  // per recorded ms
    std::vector<int> labels;                        // per ms
    for (int ms = 0;; ++ms) {
      const int act = static_cast<int>(oracle.Act(obs, info));
      int label = act;
      if (n_actions > static_cast<int>(scenarios::BallAction::kHome) && c.training.imitation_home &&
          oracle.returning() && act != static_cast<int>(scenarios::BallAction::kHover))
        label = static_cast<int>(scenarios::BallAction::kHome);
      if (label >= n_actions) label = static_cast<int>(scenarios::BallAction::kHover);
      labels.push_back(label);
      if (ms % stride_ms == 0) {
        const auto in = encoder.Encode(info.uav.p_W.y() - y0, info.uav.v_W.y());
        inputs.emplace_back(in.begin(), in.end());
      }
      const scenarios::BallStep step = env.Step(static_cast<scenarios::BallAction>(act));
      obs = step.observation;
      info = step.info;
      if (obs.frame_ready) encoder.PushFrame(obs.events);
      if (step.terminated || step.truncated) break;
    }
    for (std::size_t k = 0; k < inputs.size(); ++k) {
      const std::size_t at = std::min(labels.size() - 1, k * static_cast<std::size_t>(stride_ms) + lag_ms);
      pairs.push_back({std::move(inputs[k]), labels[at]});
    }
  }
  return pairs;
}

struct Agreement {
  double all = 0, move = 0;
  std::vector<int> predicted;  // per action (+ none)
  std::vector<double> per_label;  // agreement on the pairs of each label (-1: none)
  double silent_label = 0;     // learning windows whose label's actor did not fire
};

// The greedy agreement on the pairs (the trainer's definition).
Agreement Measure(BallAgentWorker& worker, const std::vector<Pair>& pairs, int n_actions) {
  Agreement a;
  a.predicted.assign(static_cast<std::size_t>(n_actions + 1), 0);
  std::vector<int> of_label(static_cast<std::size_t>(n_actions), 0), agreed_label(of_label);
  int n = 0, agreed = 0, moves = 0, agreed_moves = 0;
  worker.SetLearning(false);
  for (const Pair& p : pairs) {
    worker.Select(0);
    worker.Open(p.inputs);
    while (!worker.Tick(true, p.inputs)) {
    }
    const BallDecision& d = worker.Finish(false);
    ++a.predicted[static_cast<std::size_t>(d.greedy < 0 ? n_actions : d.greedy)];
    ++n;
    agreed += d.greedy == p.label;
    ++of_label[static_cast<std::size_t>(p.label)];
    agreed_label[static_cast<std::size_t>(p.label)] += d.greedy == p.label;
    if (p.label != static_cast<int>(scenarios::BallAction::kHover)) {
      ++moves;
      agreed_moves += d.greedy == p.label;
    }
  }
  a.all = n ? static_cast<double>(agreed) / n : 0;
  a.move = moves ? static_cast<double>(agreed_moves) / moves : 0;
  for (int b = 0; b < n_actions; ++b) {
    const auto k = static_cast<std::size_t>(b);
    a.per_label.push_back(of_label[k] ? static_cast<double>(agreed_label[k]) / of_label[k] : -1.0);
  }
  return a;
}

std::string Counts(const std::vector<int>& v) {
  std::string s;
  for (const int x : v) s += std::to_string(x) + " ";
  return s;
}

struct Fit {
  Agreement before, train, test;
  std::vector<double> silent_actor;  // learning windows of the last epoch in which each actor stayed silent
};

// The agent of config c (its init stream's weights) learns the pairs with
// its imitation step (the trainer's weights: imitation_rate, hover weight,
// temperature, critic delta 0), `batch` pairs per update applied with
// `scale` (the trainer's 1 / episodes_per_batch) and the agent's gradient
// clip; `report` (if set) prints every epoch.
Fit FitPairs(const BallConfig& c, const std::vector<Pair>& train, const std::vector<Pair>& test, int epochs, int batch,
             double scale, bool report) {
  const int n_actions = c.agent == "snn" ? c.snn.n_actions : 3;
  const int n_inputs = BallInputEncoder(c.input, c.scenario.camera.width_px, c.scenario.camera.height_px).n_inputs();
  std::unique_ptr<BallAgent> agent =
      c.agent == "snn" ? MakeSpikingBallAgent(c.lif, c.snn, n_inputs) : MakeMlpBallAgent(c.ann, n_inputs);
  std::mt19937_64 init(SeedFor(1, 1, 0));
  agent->InitWeights(init);
  agent->SetTemperature(c.snn.policy_temperature_ms);
  std::unique_ptr<BallAgentWorker> worker = agent->MakeWorker(1);
  AgentGradient g = agent->MakeGradient();
  std::vector<std::size_t> order(train.size());
  std::iota(order.begin(), order.end(), 0);
  std::mt19937_64 shuffle(5);
  Fit fit;
  auto print = [&](int epoch) {
    if (!report) return;
    const Agreement tr = Measure(*worker, train, n_actions), te = Measure(*worker, test, n_actions);
    std::printf("epoch %d: train %.3f / move %.3f (greedy %s) | test %.3f / move %.3f (greedy %s)\n", epoch, tr.all,
                tr.move, Counts(tr.predicted).c_str(), te.all, te.move, Counts(te.predicted).c_str());
    std::fflush(stdout);
  };
  fit.before = Measure(*worker, test, n_actions);
  print(0);
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    std::shuffle(order.begin(), order.end(), shuffle);
    int in_batch = 0, windows = 0, updates = 0;
    double silent = 0, fired_hidden = 0, norm_sum = 0;
    fit.silent_actor.assign(static_cast<std::size_t>(n_actions), 0.0);
    g.Clear();
    for (std::size_t k = 0; k < order.size(); ++k) {
      const Pair& p = train[order[k]];
      worker->SetLearning(true);
      worker->Select(0);
      worker->Open(p.inputs);
      while (!worker->Tick(true, p.inputs)) {
      }
      const BallDecision& d = worker->Finish(true);
      fired_hidden += d.hidden_active;
      ++windows;
      // A learning window's policy is 0 exactly for an actor that did not fire.
      for (int b = 0; b < n_actions; ++b)
        fit.silent_actor[static_cast<std::size_t>(b)] += d.policy[static_cast<std::size_t>(b)] == 0.0 ? 1.0 : 0.0;
      silent += d.policy[static_cast<std::size_t>(p.label)] == 0.0 ? 1.0 : 0.0;
      const double w = c.training.imitation_rate *
                       (p.label == static_cast<int>(scenarios::BallAction::kHover) ? c.training.imitation_hover_weight : 1.0);
      worker->Imitate(0, p.label, w, c.training.imitation_temperature_ms, 0.0, g);
      if (++in_batch == batch || k + 1 == order.size()) {
        double s = scale;
        const double norm = std::sqrt(g.SquaredNorm()) * s;
        norm_sum += norm;
        ++updates;
        if (agent->max_grad_norm() > 0 && norm > agent->max_grad_norm()) s *= agent->max_grad_norm() / norm;
        agent->Apply(g, s);
        g.Clear();
        in_batch = 0;
      }
    }
    for (double& x : fit.silent_actor) x /= std::max(1, windows);
    if (report) {
      std::printf("  hidden fired per window %.1f, label silent %.3f, actors silent", fired_hidden / std::max(1, windows),
                  silent / std::max(1, windows));
      for (const double x : fit.silent_actor) std::printf(" %.3f", x);
      std::printf(", update norm %.3g\n", norm_sum / std::max(1, updates));
    }
    print(epoch);
  }
  fit.train = Measure(*worker, train, n_actions);
  fit.test = Measure(*worker, test, n_actions);
  return fit;
}

int EnvInt(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return v ? std::atoi(v) : fallback;
}
double EnvDouble(const char* name, double fallback) {
  const char* v = std::getenv(name);
  return v ? std::atof(v) : fallback;
}

// The diagnostic (run by hand; docs/results.md "Seventh pass (ball9)"):
// SPIKEFLY_FIT_CONFIG holds the config's JSON overrides, the other
// SPIKEFLY_FIT_* the probe's sizes (below). Pairs of training throws 0..N-1
// of seed 1's training stream; held-out pairs of its validation stream.
TEST(BallImitationFitTest, DISABLED_ProbeFitOfRecordedPairs) {
  const char* cfg = std::getenv("SPIKEFLY_FIT_CONFIG");
  const BallConfig c = BallConfigFromJson(cfg ? nlohmann::json::parse(cfg) : nlohmann::json::object());
  const int stride = EnvInt("SPIKEFLY_FIT_STRIDE_MS", 8), lag = EnvInt("SPIKEFLY_FIT_LAG_MS", 12);
  const int train_throws = EnvInt("SPIKEFLY_FIT_TRAIN", 40), test_throws = EnvInt("SPIKEFLY_FIT_TEST", 20);
  const int epochs = EnvInt("SPIKEFLY_FIT_EPOCHS", 4), batch = EnvInt("SPIKEFLY_FIT_BATCH", 3200);
  const double scale = EnvDouble("SPIKEFLY_FIT_SCALE", 1.0 / 16.0);
  const std::vector<Pair> train = RecordPairs(c, 1, 0, train_throws, stride, lag);
  const std::vector<Pair> test = RecordPairs(c, 1, kBallValidationStream, test_throws, stride, lag);
  const int n_actions = c.agent == "snn" ? c.snn.n_actions : 3;
  std::vector<int> counts(static_cast<std::size_t>(n_actions), 0);
  for (const Pair& p : train) ++counts[static_cast<std::size_t>(p.label)];
  std::printf("pairs: train %zu (labels %s), test %zu\n", train.size(), Counts(counts).c_str(), test.size());
  FitPairs(c, train, test, epochs, batch, scale, true);
}

// The finding of the probe, short: on the same recorded pairs, the spiking
// agent's imitation step at the old rate (0.02) silences an actor within an
// epoch (its label then gets only the silent push, and the network never
// takes that move), while at 2e-4 every actor keeps firing and the moves are
// learned on held-out pairs (the statistics input of docs/results.md, ball7).
TEST(BallImitationFitTest, SpikingImitationAtTheRightRateLearnsTheMovesOfRecordedPairs) {
  const nlohmann::json stats = {{"pixels", 0},           {"stats_x_bins", 16},        {"stats_y_bins", 12},
                                {"stats_extent_bins", 6}, {"stats_extent_max_px", 16}, {"stats_count_bins", 6},
                                {"stats_count_max", 64},  {"stats_shift_x_bins", 9},   {"stats_shift_range_px", 3},
                                {"stats_shift_y_bins", 8}, {"stats_growth_bins", 5},   {"stats_growth_range_px", 3},
                                {"stats_lag_frames", 3},  {"stats_spread", 1}};
  auto config = [&](double rate) {
    return BallConfigFromJson({{"input", stats},
                               {"snn", {{"init_bias_mean", 0.5}, {"init_bias_std", 0.5}, {"init_in_std", 2.0}}},
                               {"training", {{"imitation_rate", rate}, {"imitation_hover_weight", 0.2},
                                             {"imitation_margin_m", 0.3}}}});
  };
  const BallConfig slow = config(2e-4), fast = config(0.02);
  const std::vector<Pair> train = RecordPairs(slow, 1, 0, 10, 8, 12), test = RecordPairs(slow, 1, kBallValidationStream, 4, 8, 12);
  const Fit good = FitPairs(slow, train, test, 3, 800, 1.0 / 16.0, false);
  const Fit bad = FitPairs(fast, train, test, 3, 800, 1.0 / 16.0, false);
  std::printf("held-out agreement (left / right / hover): rate 2e-4 %.3f %.3f %.3f (moves %.3f, before %.3f); "
              "rate 0.02 %.3f %.3f %.3f (moves %.3f); actors silent at 0.02: %.2f %.2f %.2f\n",
              good.test.per_label[0], good.test.per_label[1], good.test.per_label[2], good.test.move, good.before.move,
              bad.test.per_label[0], bad.test.per_label[1], bad.test.per_label[2], bad.test.move, bad.silent_actor[0],
              bad.silent_actor[1], bad.silent_actor[2]);
  // Both moves are taken on held-out pairs at 2e-4, none of its actors silent.
  EXPECT_GT(good.test.move, 0.6);
  EXPECT_GT(std::min(good.test.per_label[0], good.test.per_label[1]), 0.4);
  for (const double s : good.silent_actor) EXPECT_LT(s, 0.05);
  // At 0.02 one actor is silenced and its move never taken.
  EXPECT_GT(*std::max_element(bad.silent_actor.begin(), bad.silent_actor.end()), 0.5);
  EXPECT_LT(std::min(bad.test.per_label[0], bad.test.per_label[1]), 0.05);
}

}  // namespace
}  // namespace spikefly::engine
