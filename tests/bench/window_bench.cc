// Window crossing: training throughput (flights per second with 1 and 2
// worker threads), an evaluation flight per pilot (the same placements), and
// the compute of one spiking decision of the flight agent.
#include <array>
#include <cstdint>
#include <vector>

#include <benchmark/benchmark.h>

#include "server/engine/window_trainer.h"

namespace spikefly::engine {
namespace {

class DropSink final : public EventSink {
 public:
  void Publish(Event) override {}
};

WindowConfig BenchConfig(int threads) {
  WindowConfig c = WindowConfigFromJson(nlohmann::json::object());
  c.training.threads = threads;
  c.training.raster_every = 0;
  return c;
}

// One batch of 16 windy flights (Bullet, camera, Canny + contours, spiking
// decisions, TD updates, ordered reduce, apply) per iteration; arg = threads.
void BM_WindowTrainingBatch(benchmark::State& state) {
  WindowTrainer t(1, BenchConfig(static_cast<int>(state.range(0))), 1'000'000);
  DropSink sink;
  t.Advance(sink);  // warm-up
  for (auto _ : state) benchmark::DoNotOptimize(t.Advance(sink));
  state.counters["flights_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * 16), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WindowTrainingBatch)->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

// 8 held-out flights of one pilot on one thread (the same 8 placements for
// every pilot): 0 spiking, 1 gridworld actor, 2 scripted, 3 oracle.
void BM_WindowEvalFlights(benchmark::State& state) {
  const auto pilot = static_cast<WindowPilot>(state.range(0));
  WindowTrainer t(1, BenchConfig(1), 0);
  for (auto _ : state) benchmark::DoNotOptimize(t.EvaluatePilot(pilot, 7, 8));
  state.counters["flights_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * 8), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_WindowEvalFlights)->ArgName("pilot")->DenseRange(0, 3)->UseRealTime()->Unit(benchmark::kMillisecond);

// One decision of the flight agent (26 inputs, 10 critic + 5 actions): a
// perceived cell driven, the 560 ms window solved until every output fired.
void BM_WindowDecision(benchmark::State& state) {
  WindowTrainer t(1, BenchConfig(1), 0);
  const snn::ActorCritic& net = t.agent();
  snn::NetworkState st = net.MakeState();
  snn::Decision d = net.MakeDecision();
  std::vector<std::uint8_t> allowed(static_cast<std::size_t>(net.n_actions()), 1);
  int cell = 0;
  for (auto _ : state) {
    const std::array<int, 1> driven = {cell};
    net.Decide(st, driven, allowed, d);
    benchmark::DoNotOptimize(d.value);
    cell = (cell + 7) % 25;
  }
}
BENCHMARK(BM_WindowDecision)->Unit(benchmark::kNanosecond);

}  // namespace
}  // namespace spikefly::engine
