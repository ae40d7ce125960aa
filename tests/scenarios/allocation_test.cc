// Counts heap allocations (operator new) around a whole ball-avoidance
// episode after Reset: Step, with its physics, frames and events, allocates
// nothing.
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "tests/allocation_counter.h"

#include "scenarios/ball_avoidance.h"
#include "scenarios/ball_policies.h"



namespace spikefly::scenarios {
namespace {

TEST(AllocationTest, BallEpisodeStepsAllocateNothing) {
  // The environment's steps (the planning oracle is a reference tool that
  // allocates its plans; constant policies exercise the dodging paths).
  BallAvoidance env;
  ConstantPolicy left{BallAction::kLeft};
  HoverPolicy hover;
  for (BallPolicy* policy : {static_cast<BallPolicy*>(&left), static_cast<BallPolicy*>(&hover)}) {
    BallObservation obs = env.Reset(77);
    BallInfo info;
    info.uav = env.world().uav();
    info.ball = env.world().ball();
    const long before = spikefly::HeapAllocations();
    int steps = 0, frames = 0;
    BallStep s;
    do {
      s = env.Step(policy->Act(obs, info));
      obs = s.observation;
      info = s.info;
      ++steps;
      frames += obs.frame_ready;
    } while (!s.terminated && !s.truncated);
    EXPECT_EQ(spikefly::HeapAllocations() - before, 0) << steps << " steps, " << frames << " frames";
    EXPECT_GT(frames, 20);
  }
}

}  // namespace
}  // namespace spikefly::scenarios
