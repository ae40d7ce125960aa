// The ball and window trainers: learning outcomes with fixed seeds, the same
// weights with 1 and 2 threads, checkpoints, the registry, config errors,
// and window crossing end to end.
#include "server/engine/ball_trainer.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "server/engine/window_trainer.h"
#include "server/engine/weights_json.h"

namespace spikefly::engine {
namespace {

class NullSink final : public EventSink {
 public:
  void Publish(Event e) override {
    if (e.type == "raster") ++rasters;
    if (e.type == "episode") ++episodes;
  }
  int rasters = 0;
  int episodes = 0;
};

BallConfig SmallRun(const std::string& agent, int threads) {
  BallConfig c = BallDefaults(agent);
  c.training.threads = threads;
  c.training.episodes_per_batch = 8;
  c.training.eval_episodes = 40;
  c.training.validation_episodes = 20;
  return c;
}

void Train(Trainer& t, NullSink& sink) {
  while (!t.finished()) t.Advance(sink);
}

double HoverSuccess(const BallConfig& c, int episodes) {
  return EvaluateBallPolicy("hover", c.scenario, 5, episodes)["success_rate"].get<double>();
}

TEST(BallTrainerTest, SameSeedSameWeightsWithOneAndTwoThreads) {
  for (const char* agent : {"snn", "ann"}) {
    BallTrainer one(11, SmallRun(agent, 1), 16), two(11, SmallRun(agent, 2), 16);
    NullSink sink;
    Train(one, sink);
    Train(two, sink);
    const WeightsExport a = one.ExportWeights(), b = two.ExportWeights();
    ASSERT_EQ(a.tensors.size(), b.tensors.size());
    for (std::size_t i = 0; i < a.tensors.size(); ++i)
      EXPECT_EQ(a.tensors[i].data, b.tensors[i].data) << agent << " " << a.tensors[i].name;
    // And training moved them.
    BallTrainer fresh(11, SmallRun(agent, 1), 0);
    EXPECT_NE(fresh.ExportWeights().tensors[0].data, a.tensors[0].data) << agent;
    EXPECT_EQ(one.EvaluateAgent(3, 8).success_rate, two.EvaluateAgent(3, 8).success_rate);
  }
}

TEST(BallTrainerTest, SpikingAgentLearnsToDodgeInAShortRun) {
  BallConfig c = SmallRun("snn", 2);
  c.training.episodes_per_batch = 16;
  BallTrainer t(1, c, 480);
  NullSink sink;
  std::vector<double> success, ret;
  while (!t.finished()) {
    const nlohmann::json row = t.Advance(sink);
    success.push_back(row["success_rate"].get<double>());
    ret.push_back(row["return"].get<double>());
  }
  EXPECT_EQ(sink.episodes, 480);
  EXPECT_GT(sink.rasters, 0);
  // The exploring (sampled) policy learns: its success over the last five
  // batches against the first five.
  auto mean = [](const std::vector<double>& x, std::size_t from, std::size_t n) {
    double s = 0;
    for (std::size_t i = from; i < from + n; ++i) s += x[i];
    return s / static_cast<double>(n);
  };
  const std::size_t n = success.size();
  EXPECT_GT(mean(success, n - 5, 5), mean(success, 0, 5) + 0.3);
  EXPECT_GT(mean(ret, n - 5, 5), mean(ret, 0, 5) + 0.3);
  // The greedy policy on held-out throws, against hovering on the same throws.
  const BallEvaluation after = t.EvaluateAgent(5, 40);
  const double hover = HoverSuccess(c, 40);
  EXPECT_LT(hover, 0.1);
  EXPECT_GT(after.success_rate, hover + 0.6);
  EXPECT_GT(after.mean_decision_ms, 2.0);
  EXPECT_LE(after.mean_decision_ms, c.lif.window_ms + 1);
}

TEST(BallTrainerTest, ConventionalBaselineLearnsToo) {
  BallConfig c = SmallRun("ann", 2);
  c.training.episodes_per_batch = 16;
  BallTrainer untrained(1, c, 0), t(1, c, 800);
  NullSink sink;
  Train(t, sink);
  const BallEvaluation before = untrained.EvaluateAgent(5, 60), after = t.EvaluateAgent(5, 60);
  EXPECT_GT(after.success_rate, HoverSuccess(c, 60) + 0.4);
  EXPECT_GT(after.success_rate, before.success_rate + 0.2) << "before " << before.success_rate;
  // One decision per camera frame.
  EXPECT_NEAR(after.mean_decision_ms, 1000.0 / c.scenario.camera.fps, 1.5);
}

TEST(BallTrainerTest, CheckpointRoundTripAndRegistry) {
  BallTrainer t(4, SmallRun("snn", 2), 16);
  NullSink sink;
  t.Advance(sink);
  const std::string bytes = t.SaveCheckpoint();
  BallTrainer u(4, SmallRun("snn", 2), 16);
  u.LoadCheckpoint(bytes);
  EXPECT_EQ(u.units_done(), 8);
  EXPECT_EQ(u.ExportWeights().tensors[1].data, t.ExportWeights().tensors[1].data);
  // Continuing from the checkpoint gives what continuing the original gives.
  t.Advance(sink);
  u.Advance(sink);
  EXPECT_EQ(u.ExportWeights().tensors[0].data, t.ExportWeights().tensors[0].data);

  bool ball = false, window = false;
  for (const ScenarioInfo& s : Scenarios()) {
    ball = ball || (s.name == "ball" && s.default_config.contains("snn") && s.default_budget.contains("episodes"));
    window = window || s.name == "window";
  }
  EXPECT_TRUE(ball);
  EXPECT_TRUE(window);
  auto made = MakeTrainer("ball", 2, {{"agent", "ann"}, {"training", {{"threads", 1}}}}, {{"episodes", 8}});
  EXPECT_EQ(made->scenario(), "ball");
  EXPECT_EQ(made->units_total(), 8);
  const WeightsExport w = made->ExportWeights();
  EXPECT_EQ(w.metadata["agent"], "ann");
  EXPECT_EQ(FindTensor(w, "hidden.weight").shape[1], 64 * 48);
}

TEST(BallTrainerTest, BadConfigIsRejectedNamingTheField) {
  auto message = [](const nlohmann::json& overrides) {
    try {
      BallConfigFromJson(overrides);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message({{"snn", {{"n_hidden", 0}}}}).rfind("snn.n_hidden: ", 0), 0u);
  EXPECT_EQ(message({{"snn", {{"no_such_field", 1}}}}).rfind("snn.no_such_field: unknown field", 0), 0u);
  EXPECT_EQ(message({{"training", {{"threads", 0}}}}).rfind("training.threads: ", 0), 0u);
  EXPECT_EQ(message({{"ann", {{"alpha", -1.0}}}}).rfind("ann.alpha: ", 0), 0u);
  EXPECT_EQ(message({{"agent", "cnn"}}).rfind("agent: ", 0), 0u);
  EXPECT_EQ(message({{"scenario", {{"reward", {{"hit_penalty_factor", 0.5}}}}}}).rfind("scenario.hit_penalty_factor", 0), 0u);
  EXPECT_EQ(message({{"scenario", {{"nope", nlohmann::json::object()}}}}).rfind("scenario.nope: ", 0), 0u);
  EXPECT_EQ(message({{"lif", {{"tau0_ms", 10.0}}}}).rfind("lif.", 0), 0u);
  EXPECT_THROW(MakeTrainer("ball", 1, nlohmann::json::object(), {{"iterations", 3}}), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::engine
