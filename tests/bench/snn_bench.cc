// Benchmarks of the spiking core (not tests: they print numbers).
//   build/tests/spikefly_bench [--benchmark_filter=...]
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "snn/network.h"

namespace spikefly::snn {
namespace {

Weights Uniform(std::mt19937_64& rng, int rows, int cols, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  Weights w(rows, cols);
  for (int c = 0; c < cols; ++c)
    for (int r = 0; r < rows; ++r) w(r, c) = u(rng);
  return w;
}

// One gridworld decision: 25 inputs of which one is driven, 14 spike-driven
// outputs (10 critic + 4 actor), a 560 ms window with early stop.
// kMode 0: RunWindow (the synchronous shortcut), 1: stepped, 2: event-driven.
template <int kMode>
void GridworldDecision(benchmark::State& state) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(1);
  Network net;
  net.layers.push_back(Uniform(rng, 14, 25, 0.10, 0.30));
  NetworkState s = MakeNetworkState(model, net);
  s.input.driven[12] = 1;
  long steps = 0;
  for (auto _ : state) {
    ResetWindow(s);
    steps += kMode == 1 ? RunWindowStepped(model, net, s)
             : kMode == 2 ? RunWindowEventDriven(model, net, s)
                          : RunWindow(model, net, s);
    benchmark::DoNotOptimize(s.layers[0].first_ms.data());
  }
  state.counters["steps/decision"] = benchmark::Counter(
      static_cast<double>(steps) / static_cast<double>(state.iterations()));
}
void BM_GridworldDecision(benchmark::State& state) { GridworldDecision<0>(state); }
BENCHMARK(BM_GridworldDecision);
// The same decision by stepping every 1 ms (the reference).
void BM_GridworldDecisionStepped(benchmark::State& state) { GridworldDecision<1>(state); }
BENCHMARK(BM_GridworldDecisionStepped);
// The same decision by the general event-driven solver (no shortcut).
void BM_GridworldDecisionEventDriven(benchmark::State& state) { GridworldDecision<2>(state); }
BENCHMARK(BM_GridworldDecisionEventDriven);

// One 1 ms step of a ball-sized network, 3072 inputs -> 256 hidden -> 4
// outputs, with state.range(0) input spikes arriving per step. Weights are
// small so the hidden layer keeps integrating (no early exit).
void BM_BallNetworkStep(benchmark::State& state) {
  const int spikes_per_ms = static_cast<int>(state.range(0));
  const LifModel model(LifParams{});
  std::mt19937_64 rng(2);
  const Weights w_ih = Uniform(rng, 256, 3072, -1e-4, 1e-4);
  const Weights w_ho = Uniform(rng, 4, 256, 0.0, 0.01);
  LayerState hidden = MakeLayerState(256);
  LayerState out = MakeLayerState(4);
  // Pre-drawn spike patterns, cycled: which inputs spike at each step.
  constexpr int kPatterns = 64;
  std::vector<std::vector<Spike>> patterns(kPatterns);
  std::uniform_int_distribution<int> pixel(0, 3071);
  for (auto& p : patterns)
    for (int k = 0; k < spikes_per_ms; ++k) p.push_back({pixel(rng), 0, 0.0});
  int step = 0;
  for (auto _ : state) {
    auto& pre = patterns[static_cast<std::size_t>(step % kPatterns)];
    for (Spike& sp : pre) {
      sp.step = step;
      sp.time_ms = step;
    }
    const std::size_t mark = hidden.spikes.size();
    StepLayer(model, w_ih, hidden, step, pre);
    StepLayer(model, w_ho, out, step,
              std::span<const Spike>(hidden.spikes.data() + mark, hidden.spikes.size() - mark));
    ++step;
    if (step == 100000) {
      ResetLayer(hidden);
      ResetLayer(out);
      step = 0;
    }
    benchmark::DoNotOptimize(hidden.u0.data());
  }
  state.counters["hidden_fired"] = hidden.n_fired;
}
BENCHMARK(BM_BallNetworkStep)->Arg(0)->Arg(10)->Arg(50);

}  // namespace
}  // namespace spikefly::snn

BENCHMARK_MAIN();
