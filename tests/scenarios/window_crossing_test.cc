// The window-crossing environment: perception against geometry over many
// random placements, the greedy gridworld policy flying through, the
// contract's errors and determinism.
#include <cstdio>
#include <cstring>
#include <vector>

#include <gtest/gtest.h>

#include "scenarios/window_crossing.h"

namespace spikefly::scenarios {
namespace {

TEST(WindowCrossingTest, PerceivedGridStateMatchesGeometryOver1000RandomPlacements) {
  WindowCrossing env;
  int seen = 0, correct = 0, start_matches = 0;
  constexpr int kPlacements = 1000;
  for (int i = 0; i < kPlacements; ++i) {
    const WindowObservation obs = env.Reset(static_cast<std::uint64_t>(i) + 1);
    seen += obs.window_seen;
    // The geometric state from the pinhole projection of the window centre.
    const auto px = env.camera().Project(env.world().camera_W(),
                                         physics::WindowCentreW(env.params().wall, env.window_yz()));
    ASSERT_TRUE(px);
    const physics::GridState truth = env.perception().StateOf(*px);
    start_matches += truth == env.start_cell();
    correct += obs.window_seen && obs.state == truth;
  }
  const double accuracy = static_cast<double>(correct) / kPlacements;
  std::printf("window perception: %d/%d correct (error rate %.2f%%), %d seen\n", correct, kPlacements,
              100.0 * (1.0 - accuracy), seen);
  EXPECT_GE(accuracy, 0.99);
  EXPECT_EQ(start_matches, kPlacements) << "the start cell is the geometric state";
}

TEST(WindowCrossingTest, GreedyGridPolicyFliesThroughInTheOptimalNumberOfMoves) {
  WindowCrossing env;
  int success = 0, optimal = 0;
  constexpr int kEpisodes = 40;
  for (int e = 0; e < kEpisodes; ++e) {
    WindowObservation obs = env.Reset(500 + static_cast<std::uint64_t>(e));
    WindowStep step;
    while (true) {
      const auto a = GreedyWindowAction(obs);
      ASSERT_TRUE(a) << "window lost in episode " << e;
      step = env.Step(*a);
      obs = step.observation;
      EXPECT_TRUE(step.info.perception_correct || step.terminated) << "episode " << e;
      if (step.terminated || step.truncated) break;
    }
    success += step.info.success;
    optimal += step.info.moves == step.info.optimal_moves;
    EXPECT_EQ(step.reward, step.info.success ? 1.0 : -1.0);
  }
  EXPECT_GE(success, kEpisodes - 1);
  EXPECT_EQ(optimal, kEpisodes);
}

TEST(WindowCrossingTest, ForwardIsRefusedOffCentre) {
  WindowCrossingParams p;
  p.wall.random_window = false;
  p.wall.window_y_m = 0.0;
  p.wall.window_z_m = 2.0;
  WindowCrossing env(p);
  // A start off the centre; forward is refused there.
  for (std::uint64_t seed = 1; seed < 100; ++seed) {
    const WindowObservation obs = env.Reset(seed);
    if (obs.state == physics::GridState{2, 2}) continue;
    try {
      env.Step(WindowAction::kForward);
      FAIL();
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind("action: forward is not allowed", 0), 0u) << e.what();
    }
    break;
  }
}

TEST(WindowCrossingTest, RejectsInvalidActionsAndMovesOffTheGrid) {
  WindowCrossing env;
  for (std::uint64_t seed = 1; seed < 200; ++seed) {
    const WindowObservation obs = env.Reset(seed);
    if (obs.state.col != 0) continue;
    try {
      env.Step(WindowAction::kLeft);
      FAIL() << "left from column 0";
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind("action: left is not allowed", 0), 0u) << e.what();
    }
    break;
  }
  try {
    env.Step(9);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("action: ", 0), 0u) << e.what();
  }
}

TEST(WindowCrossingTest, SameSeedGivesTheSameEpisode) {
  const auto record = [](std::uint64_t seed) {
    WindowCrossing env;
    WindowObservation obs = env.Reset(seed);
    std::vector<double> out;
    while (const auto a = GreedyWindowAction(obs)) {
      const WindowStep s = env.Step(*a);
      obs = s.observation;
      for (int k = 0; k < 3; ++k) out.push_back(s.info.uav.p_W[k]);
      out.push_back(static_cast<double>(cv::sum(obs.image)[0]));
      if (s.terminated || s.truncated) break;
    }
    return out;
  };
  const std::vector<double> a = record(9), b = record(9);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
}

TEST(WindowCrossingTest, RejectsBadParametersNamingTheField) {
  WindowCrossingParams p;
  p.episode.start_jitter_cells = 0.7;
  try {
    WindowCrossing env(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("start_jitter_cells: ", 0), 0u) << e.what();
  }
  p = WindowCrossingParams{};
  p.camera.pitch_deg = 10.0;
  EXPECT_THROW(WindowCrossing{p}, std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::scenarios
