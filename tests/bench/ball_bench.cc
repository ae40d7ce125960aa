// Ball training throughput (episodes per second with 1 and 2 worker threads:
// the engine's scaling) and the compute of one decision, spiking vs
// conventional, on the same event frame.
#include <memory>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "server/engine/ball_agents.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/seeding.h"
#include "scenarios/ball_avoidance.h"

namespace spikefly::engine {
namespace {

// Sums the simulated time of the episodes a batch reports.
class EpisodeSink final : public EventSink {
 public:
  void Publish(Event e) override {
    if (e.type == "episode") simulated_ms += e.data.value("duration_ms", 0.0);
  }
  double simulated_ms = 0.0;
};

// The training run of the batch benchmarks: the default ball configuration
// (or the paper-easy throws, docs/configs/ball_paper_easy.json), seed 1, 16
// throws per batch, no validation or raster (they are not the training loop).
BallConfig BatchConfig(bool event_driven, int threads, bool paper_easy = false) {
  BallConfig c = BallDefaults("snn");
  if (paper_easy) {
    c.scenario = scenarios::PaperEasyBallParams();
    c.curriculum = c.scenario;
  }
  c.snn.event_driven = event_driven ? 1 : 0;
  c.training.threads = threads;
  c.training.episodes_per_batch = 16;
  c.training.raster_every = 0;
  c.training.validate_every = 0;
  c.training.eval_every = 0;
  return c;
}

// One batch of 16 episodes (physics, network, TD(lambda) updates, reduce,
// apply) per iteration; arg = worker threads.
void BallTrainingBatch(benchmark::State& state, bool event_driven, bool paper_easy) {
  BallTrainer t(1, BatchConfig(event_driven, static_cast<int>(state.range(0)), paper_easy), 1'000'000);
  EpisodeSink sink;
  t.Advance(sink);  // warm-up
  sink.simulated_ms = 0.0;
  for (auto _ : state) benchmark::DoNotOptimize(t.Advance(sink));
  const double episodes = static_cast<double>(state.iterations() * 16);
  state.SetItemsProcessed(state.iterations() * 16);
  state.counters["episodes_per_s"] = benchmark::Counter(episodes, benchmark::Counter::kIsRate);
  state.counters["sim_ms_per_episode"] = sink.simulated_ms / episodes;
}
void BM_BallTrainingBatch(benchmark::State& state) { BallTrainingBatch(state, true, false); }
BENCHMARK(BM_BallTrainingBatch)->ArgName("threads")->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
// The same with the stepped reference solver (snn.event_driven 0).
void BM_BallTrainingBatchStepped(benchmark::State& state) { BallTrainingBatch(state, false, false); }
BENCHMARK(BM_BallTrainingBatchStepped)->ArgName("threads")->Arg(1)->UseRealTime()->Unit(benchmark::kMillisecond);
// The same on the paper-easy throws (issue 15's first target).
void BM_BallTrainingBatchPaperEasy(benchmark::State& state) { BallTrainingBatch(state, true, true); }
BENCHMARK(BM_BallTrainingBatchPaperEasy)->ArgName("threads")->Arg(1)->UseRealTime()->Unit(benchmark::kMillisecond);

// The bare environment of the same batches: the throws the training
// benchmark's batches fly (the trainer's seeds of run 1, stream 1 =
// training, one after the other), physics at 1 kHz, camera, event coding
// and input encoding, the UAV hovering; no network. The baseline of the
// training loop's overhead (target: a training batch <= 2.5x this; on the
// paper-easy throws <= 2x).
void BallBareBatch(benchmark::State& state, bool paper_easy) {
  const BallConfig c = BatchConfig(true, 1, paper_easy);
  scenarios::BallAvoidance env(c.scenario);
  BallInputEncoder encoder(c.input, c.scenario.camera.width_px, c.scenario.camera.height_px);
  std::int64_t next = 16;  // the warm-up batch of the training benchmark took throws 0..15
  double simulated_ms = 0.0;
  for (auto _ : state) {
    for (std::int64_t e = next; e < next + 16; ++e) {
      scenarios::BallObservation obs = env.Reset(SeedFor(1, 1, static_cast<std::uint64_t>(e)));
      const double y0 = env.start_W().y();
      encoder.Reset();
      encoder.PushFrame(obs.events);
      for (;;) {
        const scenarios::BallStep step = env.Step(scenarios::BallAction::kHover);
        if (step.observation.frame_ready) {
          encoder.PushFrame(step.observation.events);
          benchmark::DoNotOptimize(encoder.Encode(step.info.uav.p_W.y() - y0, step.info.uav.v_W.y()).size());
        }
        if (step.terminated || step.truncated) {
          simulated_ms += step.observation.time_ms;
          break;
        }
      }
    }
    next += 16;
  }
  const double episodes = static_cast<double>(state.iterations() * 16);
  state.SetItemsProcessed(state.iterations() * 16);
  state.counters["episodes_per_s"] = benchmark::Counter(episodes, benchmark::Counter::kIsRate);
  state.counters["sim_ms_per_episode"] = simulated_ms / episodes;
}
void BM_BallBareBatch(benchmark::State& state) { BallBareBatch(state, false); }
BENCHMARK(BM_BallBareBatch)->UseRealTime()->Unit(benchmark::kMillisecond);
void BM_BallBareBatchPaperEasy(benchmark::State& state) { BallBareBatch(state, true); }
BENCHMARK(BM_BallBareBatchPaperEasy)->UseRealTime()->Unit(benchmark::kMillisecond);

// The learning step of one spiking learning window (the TD update, the
// backward pass through both heads, the recruit pushes) on a frame of 40
// event pixels: the window is opened, solved to its decision and run on
// (Finish(true)) once; each iteration accumulates its update into the
// episode's sparse gradient (cleared every 64 iterations, as an episode
// starts afresh). The per-window learning cost of the training batches.
void BM_BallLearningStep(benchmark::State& state) {
  const int n_pixels = 64 * 48;
  snn::LifParams lif = BallDefaults("snn").lif;
  snn::HiddenActorCriticParams p;
  std::unique_ptr<BallAgent> agent = MakeSpikingBallAgent(lif, p, n_pixels);
  std::mt19937_64 rng(1);
  agent->InitWeights(rng);
  auto worker = agent->MakeWorker(1);
  worker->SetLearning(true);
  std::vector<std::int32_t> events;
  std::uniform_int_distribution<int> pix(0, n_pixels - 1);
  for (int k = 0; k < 40; ++k) events.push_back(pix(rng));
  worker->Select(0);
  worker->Open(events);
  while (!worker->Tick(true, events)) {
  }
  const BallDecision& d = worker->Finish(true);
  const int action = d.greedy >= 0 ? d.greedy : 0;
  AgentGradient g = agent->MakeGradient();
  long n = 0;
  for (auto _ : state) {
    if (n++ % 64 == 0) g.Clear();
    worker->Learn(0, action, 0.5, g);
  }
  benchmark::DoNotOptimize(g.input.n_touched());
  state.counters["hidden_active"] = d.hidden_active;
}
BENCHMARK(BM_BallLearningStep)->Unit(benchmark::kMicrosecond);

// One greedy decision on a frame of 40 event pixels (the median frame of a
// throw has 10-60), as evaluation decides (SetLearning(false)): the spiking
// window solved to its first actor spike for the actor head alone (0:
// event-driven; 3: stepped every ms, the reference, both heads), or one
// forward pass of the MLP's actor head (1: dense, as a conventional network
// runs; 2: over the event pixels' columns only). 4 and 5: spiking
// (event-driven) and sparse MLP with both heads (the critic too), as a
// learning decision's forward pass.
void BM_BallDecision(benchmark::State& state) {
  const int n_pixels = 64 * 48;
  const auto arg = state.range(0);
  const bool spiking = arg == 0 || arg == 3 || arg == 4;
  std::unique_ptr<BallAgent> agent;
  if (spiking) {
    snn::LifParams lif = BallDefaults("snn").lif;
    snn::HiddenActorCriticParams p;
    p.event_driven = arg == 3 ? 0 : 1;
    agent = MakeSpikingBallAgent(lif, p, n_pixels);
  } else {
    MlpParams p;
    p.sparse_input = static_cast<int>(arg != 1);
    agent = MakeMlpBallAgent(p, n_pixels);
  }
  std::mt19937_64 rng(1);
  agent->InitWeights(rng);
  auto worker = agent->MakeWorker(2);
  worker->SetLearning(arg >= 4);
  std::vector<std::int32_t> events;  // active inputs: 40 event pixels
  std::uniform_int_distribution<int> pix(0, n_pixels - 1);
  for (int k = 0; k < 40; ++k) events.push_back(pix(rng));
  long steps = 0, hidden = 0;
  for (auto _ : state) {
    worker->Open(events);
    int ms = 0;
    while (!worker->Tick(true, events)) ++ms;
    steps += ms + 1;
    const BallDecision& d = worker->Finish(false);
    benchmark::DoNotOptimize(d.greedy);
    hidden += d.hidden_active;
  }
  const auto it = static_cast<double>(state.iterations());
  state.counters["sim_ms_per_decision"] = static_cast<double>(steps) / it;
  state.counters["hidden_active"] = static_cast<double>(hidden) / it;
}
BENCHMARK(BM_BallDecision)
    ->ArgName("agent_snn0_ann1_annsparse2_snnstepped3_snnboth4_annsparseboth5")
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Arg(3)
    ->Arg(4)
    ->Arg(5)
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace spikefly::engine
