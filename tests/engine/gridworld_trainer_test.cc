#include "server/engine/gridworld_trainer.h"

#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "server/engine/weights_json.h"
#include "snn/gradients.h"
#include "tests/allocation_counter.h"

namespace spikefly::engine {
namespace {

class NullSink final : public EventSink {
 public:
  void Publish(Event e) override { ++count[e.type]; }
  std::map<std::string, int> count;
};

GridworldConfig Tuned() { return GridworldPreset("spikefly"); }

TEST(GridworldTrainerTest, LearnsValuesAndPolicyOnAFixedSeed) {
  GridworldTrainer t(3, Tuned(), GridworldDefaultIterations("spikefly"));
  NullSink sink;
  while (!t.finished()) t.Advance(sink);
  const GridworldMetrics m = EvaluateGridworld(t.agent(), t.env());
  EXPECT_LE(m.sigma_v, 0.005);
  EXPECT_EQ(m.latency, 0);
  EXPECT_EQ(m.optimal_states, 24);
  EXPECT_GE(m.optimal_mass, 0.9);
  EXPECT_EQ(m.abandoned_ties, 0);
  EXPECT_EQ(sink.count["iteration"], 2000);
  EXPECT_EQ(sink.count["value_map"], 2000);
  EXPECT_GT(sink.count["raster"], 100);
}

// The authors' algorithm (net3-3-3.py) reaches the authors' level: their
// 0.05347 is sigma against gamma^d, the scale of sigma_v_paper.
TEST(GridworldTrainerTest, ReferenceMethodReachesTheAuthorsLevel) {
  GridworldTrainer t(4, GridworldPreset("reference"), 200);
  NullSink sink;
  while (!t.finished()) t.Advance(sink);
  EXPECT_EQ(t.env().destination(), 12);
  const GridworldMetrics m = EvaluateGridworld(t.agent(), t.env());
  EXPECT_LE(m.sigma_v_paper, 0.04);
  EXPECT_GE(m.optimal_states, 20);
}

// Whole training iterations (every decision, TD error and update of a
// sweep or of a batch of episodes) allocate nothing once the first is done.
TEST(GridworldTrainerTest, TrainingIterationsAllocateNothing) {
  for (const char* method : {"spikefly", "reference"}) {
    for (const int sweep : {1, 0}) {
      GridworldConfig c = GridworldPreset(method);
      c.training.sweep = sweep;
      GridworldTrainer t(5, c, 40);
      t.TrainIteration();
      const long before = spikefly::HeapAllocations();
      for (int i = 0; i < 20; ++i) t.TrainIteration();
      EXPECT_EQ(spikefly::HeapAllocations() - before, 0) << method << " sweep=" << sweep;
    }
  }
}

// Schedules are defined in iterations: a run with a larger budget does the
// same first iterations, then holds the end values, and ends no worse.
TEST(GridworldTrainerTest, ALongerRunEndsNoWorseThanTheShortRun) {
  GridworldConfig c = GridworldPreset("spikefly");
  c.training.anneal_iterations = 300;
  GridworldTrainer short_run(6, c, 300), long_run(6, c, 1500);
  NullSink sink;
  for (int i = 0; i < 300; ++i) {
    short_run.Advance(sink);
    long_run.Advance(sink);
  }
  EXPECT_EQ(short_run.agent().weights(), long_run.agent().weights());
  while (!long_run.finished()) long_run.Advance(sink);
  const GridworldMetrics a = EvaluateGridworld(short_run.agent(), short_run.env());
  const GridworldMetrics b = EvaluateGridworld(long_run.agent(), long_run.env());
  EXPECT_LE(b.sigma_v, a.sigma_v * 1.05 + 1e-3);
  EXPECT_EQ(b.latency, 0);
  EXPECT_GE(b.optimal_states, a.optimal_states);
}

TEST(GridworldTrainerTest, SameSeedGivesIdenticalWeights) {
  GridworldTrainer a(7, Tuned(), 30), b(7, Tuned(), 30), c(8, Tuned(), 30);
  NullSink sink;
  while (!a.finished()) a.Advance(sink);
  while (!b.finished()) b.Advance(sink);
  while (!c.finished()) c.Advance(sink);
  EXPECT_EQ(a.agent().weights(), b.agent().weights());
  EXPECT_NE(a.agent().weights(), c.agent().weights());
}

TEST(GridworldTrainerTest, CheckpointResumesExactly) {
  GridworldTrainer a(9, Tuned(), 40), b(9, Tuned(), 40);
  NullSink sink;
  for (int i = 0; i < 15; ++i) a.Advance(sink);
  b.LoadCheckpoint(a.SaveCheckpoint());
  EXPECT_EQ(b.units_done(), 15);
  while (!a.finished()) a.Advance(sink);
  while (!b.finished()) b.Advance(sink);
  EXPECT_EQ(a.agent().weights(), b.agent().weights());
}

TEST(GridworldTrainerTest, ExportedWeightsRoundTripThroughJson) {
  GridworldTrainer a(2, Tuned(), 20);
  NullSink sink;
  while (!a.finished()) a.Advance(sink);
  const WeightsExport w = WeightsFromJson(WeightsToJson(a.ExportWeights()));
  EXPECT_EQ(w.metadata["lif"]["tau0_ms"], 150.0);
  GridworldTrainer b(2, Tuned(), 0);
  b.ImportWeights(w);
  EXPECT_EQ(a.agent().weights(), b.agent().weights());
  EXPECT_EQ(a.Summary()["sigma_v"], b.Summary()["sigma_v"]);
}

// A number beyond float32's range would become inf and be written back as
// null (found by fuzz_weights_json): refused, naming the tensor.
TEST(GridworldTrainerTest, WeightsJsonRefusesNumbersBeyondFloat32) {
  const auto j = nlohmann::json::parse(R"({"tensors": {"layer0.weight": {"shape": [1, 2], "data": [1e52, 2]}}})");
  try {
    WeightsFromJson(j);
    FAIL() << "1e52 was accepted as a float32 weight";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tensors.layer0.weight.data"), std::string::npos) << e.what();
  }
}

TEST(GridworldTrainerTest, PositiveTdErrorRaisesTheValueOfTheVisitedState) {
  const GridworldConfig c = Tuned();
  snn::ActorCritic agent(c.lif, c.agent, 25, 4);
  std::mt19937_64 rng(1);
  agent.InitWeights(rng);
  snn::Weights w = agent.weights();
  w.topRows(c.agent.n_critic).col(12).setConstant(0.3f);  // fires in state 12, v < 1
  agent.SetWeights(w);
  snn::NetworkState st = agent.MakeState();
  const int input[1] = {12};
  const std::array<std::uint8_t, 4> allowed{1, 1, 1, 1};
  snn::Decision d = agent.MakeDecision();
  agent.Decide(st, input, allowed, d);
  ASSERT_GT(d.value, 0.0);
  for (const double delta : {0.2, -0.2}) {
    std::vector<snn::Weights> update = snn::ZeroGradients(agent.network());
    const std::vector<double> deltas(static_cast<std::size_t>(c.agent.n_critic), delta);
    agent.AccumulateUpdate(st, d, allowed, 0, deltas, update);
    snn::ActorCritic moved = agent;
    moved.ApplyUpdate(update);
    snn::NetworkState st2 = moved.MakeState();
    snn::Decision after = moved.MakeDecision();
    moved.Decide(st2, input, allowed, after);
    if (delta > 0) {
      EXPECT_GT(after.value, d.value);
      EXPECT_GT(after.policy[0], d.policy[0]);  // the taken action became likelier
    } else {
      EXPECT_LT(after.value, d.value);
      EXPECT_LT(after.policy[0], d.policy[0]);
    }
  }
}

TEST(GridworldTrainerTest, BadConfigIsRejectedNamingTheField) {
  try {
    GridworldConfigFromJson({{"agent", {{"gamma", 2.0}}}});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("agent.gamma: ", 0), 0u) << e.what();
  }
  try {
    GridworldConfigFromJson({{"lif", {{"tau0", 1.0}}}});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("lif.tau0: unknown field", 0), 0u) << e.what();
  }
  EXPECT_THROW(GridworldConfigFromJson({{"gridworld", {{"rows", "five"}}}}), std::invalid_argument);
  EXPECT_THROW(MakeTrainer("nope", 1, {}, {}), std::invalid_argument);
  EXPECT_THROW(MakeTrainer("gridworld", 1, {}, {{"iterations", -3}}), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::engine
