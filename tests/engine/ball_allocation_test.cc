// Counts heap allocations (operator new) around whole training episodes of
// the ball trainer (RunBallEpisode: physics, camera, events, every decision
// window, its learning continuation and TD(lambda) update): beyond what the
// environment's Reset allocates (a fresh Bullet world), an episode allocates
// a fixed few result buffers, however many decisions it makes.
#include <random>

#include <gtest/gtest.h>

#include "server/engine/ball_agents.h"
#include "server/engine/ball_trainer.h"
#include "tests/allocation_counter.h"

namespace spikefly::engine {
namespace {

TEST(BallAllocationTest, TrainingEpisodesAllocateOnlyTheirResultBuffers) {
  for (const char* kind : {"snn", "ann"}) {
    const BallConfig c = BallDefaults(kind);
    const int n_pixels = c.scenario.camera.width_px * c.scenario.camera.height_px;
    BallInputEncoder encoder(c.input, n_pixels);
    std::unique_ptr<BallAgent> agent = std::string(kind) == "snn"
                                           ? MakeSpikingBallAgent(c.lif, c.snn, encoder.n_inputs())
                                           : MakeMlpBallAgent(c.ann, encoder.n_inputs());
    std::mt19937_64 rng(3);
    agent->InitWeights(rng);
    auto worker = agent->MakeWorker(c.training.decision_slots);
    AgentGradient g = agent->MakeGradient();
    scenarios::BallAvoidance env(c.scenario);
    const double horizon = c.training.discount_horizon_ms, lambda = c.training.lambda;
    RunBallEpisode(*agent, *worker, encoder, env, 1, horizon, lambda, &g);  // warm-up: buffers reach their size

    for (std::uint64_t seed = 2; seed < 5; ++seed) {
      long before = HeapAllocations();
      env.Reset(seed);
      const long reset = HeapAllocations() - before;
      g.Clear();
      before = HeapAllocations();
      const BallEpisodeResult r = RunBallEpisode(*agent, *worker, encoder, env, seed, horizon, lambda, &g);
      const long episode = HeapAllocations() - before;
      EXPECT_GT(r.decisions, 20) << kind;
      // The decision-time histogram, the pending-decision list and the
      // critic diagnosis's reward and value lists.
      EXPECT_LE(episode - reset, 4) << kind << " seed " << seed << ": " << r.decisions << " decisions";
    }
  }
}

}  // namespace
}  // namespace spikefly::engine
