// Ball training throughput (episodes per second with 1 and 2 worker threads:
// the engine's scaling) and the compute of one decision, spiking vs
// conventional, on the same event frame.
#include <memory>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "server/engine/ball_agents.h"
#include "server/engine/ball_trainer.h"

namespace spikefly::engine {
namespace {

class DropSink final : public EventSink {
 public:
  void Publish(Event) override {}
};

// One batch of 16 episodes (physics, network, TD(lambda) updates, reduce,
// apply) per iteration; arg = worker threads.
void BallTrainingBatch(benchmark::State& state, bool event_driven) {
  BallConfig c = BallDefaults("snn");
  c.snn.event_driven = event_driven ? 1 : 0;
  c.training.threads = static_cast<int>(state.range(0));
  c.training.episodes_per_batch = 16;
  c.training.raster_every = 0;
  c.training.validate_every = 0;  // the training loop alone (the default validates every 5 batches)
  BallTrainer t(1, c, 1'000'000);
  DropSink sink;
  t.Advance(sink);  // warm-up
  for (auto _ : state) benchmark::DoNotOptimize(t.Advance(sink));
  state.SetItemsProcessed(state.iterations() * 16);
  state.counters["episodes_per_s"] = benchmark::Counter(static_cast<double>(state.iterations() * 16),
                                                        benchmark::Counter::kIsRate);
}
void BM_BallTrainingBatch(benchmark::State& state) { BallTrainingBatch(state, true); }
BENCHMARK(BM_BallTrainingBatch)->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
// The same with the stepped reference solver (snn.event_driven 0).
void BM_BallTrainingBatchStepped(benchmark::State& state) { BallTrainingBatch(state, false); }
BENCHMARK(BM_BallTrainingBatchStepped)->ArgName("threads")->Arg(1)->UseRealTime()->Unit(benchmark::kMillisecond);

// One greedy decision on a frame of 40 event pixels (the median frame of a
// throw has 10-60): the spiking window solved to its first actor spike
// (0: event-driven, 3: stepped every ms, the reference), or one forward pass
// of the MLP (1: dense, as a conventional network runs; 2: over the event
// pixels' columns only).
void BM_BallDecision(benchmark::State& state) {
  const int n_pixels = 64 * 48;
  std::unique_ptr<BallAgent> agent;
  if (state.range(0) == 0 || state.range(0) == 3) {
    snn::LifParams lif = BallDefaults("snn").lif;
    snn::HiddenActorCriticParams p;
    p.event_driven = state.range(0) == 0 ? 1 : 0;
    agent = MakeSpikingBallAgent(lif, p, n_pixels);
  } else {
    MlpParams p;
    p.sparse_input = static_cast<int>(state.range(0) == 2);
    agent = MakeMlpBallAgent(p, n_pixels);
  }
  std::mt19937_64 rng(1);
  agent->InitWeights(rng);
  auto worker = agent->MakeWorker(2);
  std::vector<std::int32_t> events;  // active inputs: 40 event pixels
  std::uniform_int_distribution<int> pix(0, n_pixels - 1);
  for (int k = 0; k < 40; ++k) events.push_back(pix(rng));
  long steps = 0;
  for (auto _ : state) {
    worker->Open(events);
    int ms = 0;
    while (!worker->Tick(true, events)) ++ms;
    steps += ms + 1;
    benchmark::DoNotOptimize(worker->Finish(false).greedy);
  }
  state.counters["sim_ms_per_decision"] = static_cast<double>(steps) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_BallDecision)
    ->ArgName("agent_snn0_ann1_annsparse2_snnstepped3")
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace spikefly::engine
