// Counts heap allocations around a window simulation and a backward pass:
// after the state is made, neither may allocate.
#include <cstdlib>
#include <new>
#include <random>

#include <gtest/gtest.h>

#include "tests/allocation_counter.h"

#include "snn/gradients.h"
#include "snn/hidden_actor_critic.h"
#include "tests/snn/test_util.h"



namespace spikefly::snn {
namespace {

// The counter itself: without it linked in, the tests below would pass vacuously.
TEST(AllocationTest, TheCounterSeesOperatorNew) {
  const long before = HeapAllocations();
  void* p = ::operator new(64);  // a call, not a new-expression: cannot be elided
  ::operator delete(p);
  EXPECT_EQ(HeapAllocations() - before, 1);
}

TEST(AllocationTest, WindowSimulationAndBackwardPassAllocateNothing) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(1);
  Network net;
  net.layers.push_back(testing::RandomWeights(rng, 64, 300, 0.0, 0.05));
  net.layers.push_back(testing::RandomWeights(rng, 4, 64, 0.2, 0.8));
  NetworkState s = MakeNetworkState(model, net);
  std::vector<Weights> grads = ZeroGradients(net);
  Eigen::VectorXd c = Eigen::VectorXd::Ones(4);
  for (int i = 0; i < 300; i += 3) s.input.driven[static_cast<std::size_t>(i)] = 1;

  const long before = spikefly::HeapAllocations();
  int fired = 0;
  for (int window = 0; window < 20; ++window) {
    ResetWindow(s);
    // Switch some inputs on and off mid-window, as camera events do.
    for (int n = 0; n < model.window_steps(); ++n) {
      if (n % 33 == 5) SetDriven(model, s.input, (n * 7 + window) % 300, n % 2 == 0, n);
      StepNetwork(model, net, s);
    }
    AccumulateSpikeTimeGradient(model, net, s, c, grads);
    fired += s.layers.back().n_fired;
  }
  EXPECT_EQ(spikefly::HeapAllocations() - before, 0);
  EXPECT_GT(fired, 0);
}

TEST(AllocationTest, EventDrivenWindowsAllocateNothing) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(1);
  Network net;
  net.layers.push_back(testing::RandomWeights(rng, 64, 300, 0.0, 0.05));
  net.layers.push_back(testing::RandomWeights(rng, 4, 64, 0.2, 0.8));
  NetworkState s = MakeNetworkState(model, net);
  for (int i = 0; i < 300; i += 3) s.input.driven[static_cast<std::size_t>(i)] = 1;

  const long before = spikefly::HeapAllocations();
  int fired = 0;
  for (int window = 0; window < 20; ++window) {
    ResetWindow(s);
    for (int n = 0; n < model.window_steps(); n += 33) {
      if (n > 0) SetDriven(model, s.input, (n * 7 + window) % 300, n % 2 == 0, n);
      AdvanceWindow(model, net, s, n + 32, WindowStop{false, 0}, WindowSolver::kEventDriven);
    }
    fired += s.layers.back().n_fired;
  }
  EXPECT_EQ(spikefly::HeapAllocations() - before, 0);
  EXPECT_GT(fired, 0);
}

// A ball-sized agent (64 x 48 event pixels, 60 ms windows) with one window
// and one decision, and the changing event pixels of window k.
struct BallWindows {
  static LifParams Lif() {
    LifParams lif;
    lif.window_ms = 60;
    return lif;
  }
  HiddenActorCritic ac{Lif(), HiddenActorCriticParams{}, 64 * 48};
  HiddenWindow w;
  HiddenDecision d;
  std::vector<std::int32_t> pixels;

  BallWindows() {
    std::mt19937_64 rng(2);
    ac.InitWeights(rng);
    w = ac.MakeWindow();
    d = ac.MakeDecision();
    pixels.reserve(200);
  }
  // Opens window k on 40 + k event pixels.
  void Begin(int k) {
    pixels.clear();
    for (int i = 0; i < 40 + k; ++i) pixels.push_back((i * 37 + k * 11) % (64 * 48));
    ac.Begin(w, pixels);
  }
};

// The ball agent's decision loop: windows opened on changing event pixels,
// stepped to the first actor spike, run on, and their TD updates.
TEST(AllocationTest, HiddenActorCriticWindowsAndUpdatesAllocateNothing) {
  BallWindows b;
  HiddenActorCritic& ac = b.ac;
  HiddenWindow& w = b.w;
  HiddenDecision& d = b.d;
  std::vector<Weights> grads = {Weights::Zero(ac.network().layers[0].rows(), ac.network().layers[0].cols()),
                                Weights::Zero(ac.network().layers[1].rows(), ac.network().layers[1].cols())};
  std::vector<std::uint8_t> touched(static_cast<std::size_t>(ac.n_inputs()), 0);

  // Both solvers; the read-out into the caller's decision is counted too.
  for (const bool stepped : {false, true}) {
    const long before = spikefly::HeapAllocations();
    int decisions = 0;
    for (int window = 0; window < 20; ++window) {
      b.Begin(window);
      if (stepped) {
        while (!ac.ended(w) && ac.FirstActor(w) < 0) ac.Step(w);
      } else {
        ac.Decide(w);
      }
      decisions += ac.FirstActor(w) >= 0 ? 1 : 0;
      ac.Finish(w);
      ac.Readout(w, d);
      ac.AccumulateUpdate(w, d, 0, 0.1, grads, touched);
    }
    EXPECT_EQ(spikefly::HeapAllocations() - before, 0) << (stepped ? "stepped" : "event-driven");
    EXPECT_GT(decisions, 0);
  }
}

// Greedy decision windows (MakeDecisionWindow): the decision-only solve,
// its event-driven fallback (weak outputs: some decisions after drive_ms)
// and CompleteWindow, with the read-out into the caller's decision.
TEST(AllocationTest, DecisionWindowsAllocateNothing) {
  LifParams lif;
  lif.window_ms = 60;
  HiddenActorCriticParams p;
  p.init_out_mean = 0.02;
  HiddenActorCritic ac(lif, p, 64 * 48);
  std::mt19937_64 rng(3);
  ac.InitWeights(rng);
  HiddenWindow w = ac.MakeDecisionWindow();
  HiddenDecision d = ac.MakeDecision();
  std::vector<std::int32_t> pixels;
  pixels.reserve(200);
  const long before = spikefly::HeapAllocations();
  int partial = 0, decisions = 0;
  for (int window = 0; window < 30; ++window) {
    pixels.clear();
    for (int i = 0; i < 10 + 6 * window; ++i) pixels.push_back((i * 37 + window * 11) % (64 * 48));
    ac.Begin(w, pixels);
    ac.Decide(w);
    partial += w.partial ? 1 : 0;
    ac.Readout(w, d);
    decisions += d.action >= 0 ? 1 : 0;
    if (window % 4 == 0) ac.CompleteWindow(w);
  }
  EXPECT_EQ(spikefly::HeapAllocations() - before, 0);
  EXPECT_GT(partial, 0);
  EXPECT_LT(partial, 30);
  EXPECT_GT(decisions, 0);
}

// The sparse first-layer gradient: once its storage holds the columns
// (a warm-up round of the same windows), updates and Clear allocate nothing.
TEST(AllocationTest, SparseUpdatesAllocateNothingOnceSized) {
  BallWindows b;
  HiddenActorCritic& ac = b.ac;
  HiddenWindow& w = b.w;
  HiddenDecision& d = b.d;
  const auto& layers = ac.network().layers;
  SparseColumns g0(static_cast<int>(layers[0].rows()), static_cast<int>(layers[0].cols()));
  Weights g1 = Weights::Zero(layers[1].rows(), layers[1].cols());
  for (int round = 0; round < 2; ++round) {
    const long before = spikefly::HeapAllocations();
    g0.Clear();
    for (int window = 0; window < 10; ++window) {
      b.Begin(window);
      ac.Decide(w);
      ac.Finish(w);
      ac.Readout(w, d);
      ac.AccumulateUpdate(w, d, 0, 0.1, g0, g1);
    }
    if (round == 1) {
      EXPECT_EQ(spikefly::HeapAllocations() - before, 0);
    }
  }
  EXPECT_GT(g0.n_touched(), 40);
}

}  // namespace
}  // namespace spikefly::snn
