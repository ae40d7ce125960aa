#include "snn/network.h"

#include <algorithm>
#include <random>
#include <stdexcept>

#include <gtest/gtest.h>

#include "tests/snn/test_util.h"

namespace spikefly::snn {
namespace {

using testing::RandomWeights;
using testing::ReferenceLayer;
using testing::Simulate;

double FirstSpike(const LifModel& model, double w) {
  Network net;
  net.layers.push_back(Weights::Constant(1, 1, w));
  NetworkState s = Simulate(model, net, {0});
  return FirstSpikeGridMs(model, s.layers[0], 0);
}

TEST(SpikeDrivenNeuronTest, FirstSpikeIsNonIncreasingInTheWeightAndSmallWeightsStaySilent) {
  const LifModel model(LifParams{});
  EXPECT_LT(FirstSpike(model, 0.05), 0.0) << "a tiny weight must stay silent";
  EXPECT_LT(FirstSpike(model, 0.1), 0.0);
  double last = 1e9;
  int fired = 0;
  for (double w = 0.1; w <= 3.0; w += 0.005) {
    const double t = FirstSpike(model, w);
    if (t < 0.0) {
      EXPECT_EQ(fired, 0) << "silent again at w=" << w << " after firing";
      continue;
    }
    ++fired;
    EXPECT_LE(t, last) << w;
    last = t;
  }
  EXPECT_GT(fired, 400);
  EXPECT_LT(last, 60.0);  // strong weights fire within the first rising period
}

TEST(SpikeDrivenNeuronTest, FirstSpikeTimeCoversTheAxisWithoutJumps) {
  // s* > ISI: the time moves by small steps as the weight grows (paper Fig. 3).
  const LifModel model(LifParams{});
  double last = -1.0;
  for (double w = 0.15; w <= 2.0; w += 0.001) {
    const double t = FirstSpike(model, w);
    if (t < 0.0) continue;
    if (last >= 0.0) {
      EXPECT_LE(last - t, 25.0) << w;
    }
    last = t;
  }
}

TEST(LayerTest, TracesReproduceTheReferenceSumOverSpikeHistory) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    Network net;
    net.layers.push_back(RandomWeights(rng, 6, 8, 0.0, 0.5));
    std::vector<int> driven;
    for (int i = 0; i < 8; ++i)
      if (rng() % 2) driven.push_back(i);
    NetworkState s = Simulate(model, net, driven, /*stop_early=*/false);
    const auto ref = ReferenceLayer(model, net.layers[0], s.input.spikes, model.window_steps());
    for (int i = 0; i < 6; ++i) {
      const auto it = std::find_if(ref.begin(), ref.end(), [&](const Spike& q) { return q.neuron == i; });
      const int got = s.layers[0].first_step[static_cast<std::size_t>(i)];
      if (it == ref.end()) {
        EXPECT_EQ(got, -1) << trial << " neuron " << i;
      } else {
        EXPECT_EQ(got, it->step) << trial << " neuron " << i;
        EXPECT_NEAR(s.layers[0].first_ms[i], it->time_ms, 1e-4);  // float traces
      }
    }
  }
}

TEST(LayerTest, HiddenSpikesActAtTheirInterpolatedTimes) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(11);
  Network net;
  net.layers.push_back(RandomWeights(rng, 5, 6, 0.2, 0.6));
  net.layers.push_back(RandomWeights(rng, 3, 5, 0.3, 1.2));
  NetworkState s = Simulate(model, net, {0, 2, 3, 5}, /*stop_early=*/false);
  ASSERT_GE(s.layers[0].spikes.size(), 3u);
  const auto hidden = ReferenceLayer(model, net.layers[0], s.input.spikes, model.window_steps());
  ASSERT_EQ(hidden.size(), s.layers[0].spikes.size());
  const auto out = ReferenceLayer(model, net.layers[1], s.layers[0].spikes, model.window_steps());
  ASSERT_FALSE(out.empty());
  for (const Spike& q : out) {
    EXPECT_EQ(s.layers[1].first_step[static_cast<std::size_t>(q.neuron)], q.step);
    EXPECT_NEAR(s.layers[1].first_ms[q.neuron], q.time_ms, 1e-4);  // float traces
  }
}

TEST(LayerTest, StopsEarlyOnceEveryOutputFiredAndRecordsARaster) {
  const LifModel model(LifParams{});
  Network net;
  net.layers.push_back(Weights::Constant(3, 2, 0.8));
  NetworkState s = MakeNetworkState(model, net);
  s.input.driven[0] = 1;
  ResetWindow(s);
  const int steps = RunWindow(model, net, s);
  EXPECT_LT(steps, model.window_steps());
  EXPECT_EQ(s.layers[0].n_fired, 3);
  EXPECT_EQ(s.step + 1, steps);
  const int last_fire = s.layers[0].spikes.back().step;
  EXPECT_EQ(s.step, last_fire);
  // Raster: every input spike, in time order; all from the driven input.
  ASSERT_FALSE(s.input.spikes.empty());
  for (std::size_t k = 0; k < s.input.spikes.size(); ++k) {
    EXPECT_EQ(s.input.spikes[k].neuron, 0);
    if (k) {
      EXPECT_GT(s.input.spikes[k].step, s.input.spikes[k - 1].step);
    }
  }
  // A new window starts from scratch and gives the same result.
  const auto first = s.layers[0].first_step;
  ResetWindow(s);
  RunWindow(model, net, s);
  EXPECT_EQ(s.layers[0].first_step, first);
}

TEST(LayerTest, AnInputSwitchedOnLaterRelaxesUpFromRest) {
  const LifParams p;
  const LifModel model(p);
  InputState s = MakeInputState(model, 2);
  ResetInputs(s);
  for (int n = 0; n < 100; ++n) {
    if (n == 40) SetDriven(model, s, 1, true, n);
    StepInputs(model, s, n);
  }
  ASSERT_FALSE(s.spikes.empty());
  // From V = 0 it takes ceil(tau_r * ln(I / (I - theta))) = 8 steps.
  const int expected = static_cast<int>(std::floor(p.tau_r_ms * std::log(p.i_dc / (p.i_dc - p.theta)))) + 1;
  EXPECT_EQ(s.spikes[0].step, 40 + expected - 1);
  EXPECT_EQ(s.spikes[0].neuron, 1);
  EXPECT_EQ(s.spikes[1].step, s.spikes[0].step + model.isi_steps());
  SetDriven(model, s, 1, false, 100);
  const std::size_t n_spikes = s.spikes.size();
  for (int n = 100; n < 200; ++n) StepInputs(model, s, n);
  EXPECT_EQ(s.spikes.size(), n_spikes);
}

// The synchronous shortcut of RunWindow (one layer, inputs driven since step
// 0) must give what stepping gives: spikes, crossings, and the state after.
TEST(NetworkTest, SynchronousShortcutMatchesStepping) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(21);
  for (int trial = 0; trial < 30; ++trial) {
    Network net;
    net.layers.push_back(RandomWeights(rng, 14, 25, 0.0, 0.35));
    std::vector<int> driven{static_cast<int>(rng() % 25)};
    if (trial % 3 == 0) driven.push_back((driven[0] + 7) % 25);
    for (const bool stop_early : {true, false}) {
      NetworkState fast = MakeNetworkState(model, net);
      NetworkState slow = MakeNetworkState(model, net);
      for (int i : driven) fast.input.driven[static_cast<std::size_t>(i)] = slow.input.driven[static_cast<std::size_t>(i)] = 1;
      ResetWindow(fast);
      ResetWindow(slow);
      EXPECT_EQ(RunWindow(model, net, fast, stop_early), RunWindowStepped(model, net, slow, stop_early));
      EXPECT_EQ(fast.step, slow.step);
      const LayerState& a = fast.layers[0];
      const LayerState& b = slow.layers[0];
      EXPECT_EQ(a.first_step, b.first_step) << trial;
      ASSERT_EQ(a.spikes.size(), b.spikes.size());
      for (std::size_t k = 0; k < a.spikes.size(); ++k) {
        EXPECT_EQ(a.spikes[k].neuron, b.spikes[k].neuron);
        EXPECT_NEAR(a.spikes[k].time_ms, b.spikes[k].time_ms, 1e-2);  // stepping is float
        EXPECT_EQ(a.spikes[k].step, b.spikes[k].step);
        const std::int32_t i = a.spikes[k].neuron;
        EXPECT_EQ(a.first_ms[i], a.spikes[k].time_ms);
        EXPECT_NEAR(a.v_before[i], b.v_before[i], 1e-4);
        EXPECT_NEAR(a.v_at[i], b.v_at[i], 1e-4);
      }
      ASSERT_EQ(fast.input.spikes.size(), slow.input.spikes.size());
      for (std::size_t k = 0; k < fast.input.spikes.size(); ++k) {
        EXPECT_EQ(fast.input.spikes[k].neuron, slow.input.spikes[k].neuron);
        EXPECT_EQ(fast.input.spikes[k].step, slow.input.spikes[k].step);
      }
      EXPECT_LT((a.u0 - b.u0).lpNorm<Eigen::Infinity>(), 1e-4);
      EXPECT_LT((a.u1 - b.u1).lpNorm<Eigen::Infinity>(), 1e-4);
      EXPECT_LT((fast.input.v - slow.input.v).lpNorm<Eigen::Infinity>(), 1e-9);
      // Both continue identically.
      for (int n = 0; n < 30 && fast.step + 1 < model.window_steps(); ++n) {
        StepNetwork(model, net, fast);
        StepNetwork(model, net, slow);
      }
      EXPECT_EQ(fast.layers[0].first_step, slow.layers[0].first_step);
    }
  }
}

TEST(NetworkTest, RejectsShapesThatDoNotChain) {
  const LifModel model(LifParams{});
  Network net;
  EXPECT_THROW(Validate(net), std::invalid_argument);
  net.layers.push_back(Weights::Constant(4, 3, 0.1));
  net.layers.push_back(Weights::Constant(2, 5, 0.1));
  try {
    MakeNetworkState(model, net);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("layers: ", 0), 0u) << e.what();
  }
  net.layers[1] = Weights::Constant(2, 4, 0.1);
  net.layers[1](0, 0) = std::nan("");
  EXPECT_THROW(MakeNetworkState(model, net), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::snn
