// The window-crossing environment: on the clean task, perception against
// geometry over many random placements, the greedy gridworld policy flying
// through, the contract's errors and determinism; on the default (windy,
// varied, noisy) task, that the noisy image still parses and the wind
// pushes the UAV between cells.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "scenarios/window_crossing.h"

namespace spikefly::scenarios {
namespace {

TEST(WindowCrossingTest, PerceivedGridStateMatchesGeometryOver1000RandomPlacements) {
  WindowCrossing env(CleanWindowTask());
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
  WindowCrossing env(CleanWindowTask());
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
  WindowCrossingParams p = CleanWindowTask();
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
  WindowCrossing env(CleanWindowTask());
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
    WindowCrossing env(CleanWindowTask());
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
  WindowCrossingParams p = CleanWindowTask();
  p.episode.start_jitter_cells = 0.7;
  try {
    WindowCrossing env(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("start_jitter_cells: ", 0), 0u) << e.what();
  }
  p = CleanWindowTask();
  p.camera.pitch_deg = 10.0;
  EXPECT_THROW(WindowCrossing{p}, std::invalid_argument);
}

TEST(WindowCrossingTest, NoisyTexturedImageStillParses) {
  WindowCrossing env;  // the default task: noise, texture, uneven light, varied windows and walls
  WindowCrossingParams quiet = env.params();
  quiet.sensor.noise_std_gray = 0.0;
  WindowCrossing clean_image(quiet);
  int seen = 0, correct = 0;
  double sides_min = 1e9, sides_max = 0, dist_min = 1e9, dist_max = 0, noise2 = 0, confidence = 0;
  constexpr int kPlacements = 150;
  for (int i = 0; i < kPlacements; ++i) {
    const WindowObservation obs = env.Reset(static_cast<std::uint64_t>(i) + 1);
    const WindowInfo info = env.info();
    seen += obs.window_seen;
    correct += info.perception_correct;
    confidence += obs.confidence;
    sides_min = std::min(sides_min, env.wall().window_side_m);
    sides_max = std::max(sides_max, env.wall().window_side_m);
    dist_min = std::min(dist_min, env.wall().distance_m);
    dist_max = std::max(dist_max, env.wall().distance_m);
    EXPECT_TRUE(info.true_visible) << "placement " << i << ": the start must see the whole window";
    if (i < 20) {
      // Same placement without sensor noise: the difference is the noise.
      const WindowObservation q = clean_image.Reset(static_cast<std::uint64_t>(i) + 1);
      cv::Mat diff;
      cv::subtract(obs.image, q.image, diff, cv::noArray(), CV_64F);
      noise2 += cv::mean(diff.mul(diff))[0] / 20;
    }
  }
  std::printf("noisy window perception: %d/%d seen, %d correct, mean confidence %.2f, noise rms %.2f gray\n", seen,
              kPlacements, correct, confidence / kPlacements, std::sqrt(noise2));
  // Canny + contours sometimes errs on these images (that is the point of
  // the task), but most of them parse: 92% found, 88% right at the start
  // over 300 placements when measured.
  EXPECT_GE(seen, 0.85 * kPlacements);
  EXPECT_GE(correct, 0.8 * kPlacements);
  EXPECT_LT(correct, kPlacements) << "the default images should not be clean";
  EXPECT_NEAR(std::sqrt(noise2), env.params().sensor.noise_std_gray, 1.0);
  EXPECT_LT(sides_min, 0.85);
  EXPECT_GT(sides_max, 1.45);
  EXPECT_LT(dist_min, 3.2);
  EXPECT_GT(dist_max, 5.8);
}

TEST(WindowCrossingTest, WindPushesTheUavOffItsCell) {
  WindowCrossing env;
  double max_off = 0.0;
  int windy = 0;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    WindowObservation obs = env.Reset(seed);
    const Eigen::Vector3d start = env.info().uav.p_W;
    if (obs.state == physics::GridState{2, 2} || !obs.window_seen) continue;
    const auto a = GreedyWindowAction(obs);
    const WindowStep s = env.Step(*a);
    const double cell = env.params().perception.grid_cell_m;
    const Eigen::Vector3d moved = s.info.uav.p_W - start;
    // The move's nominal displacement is one cell along one axis.
    Eigen::Vector3d nominal = Eigen::Vector3d::Zero();
    if (*a == WindowAction::kUp) nominal.z() = cell;
    if (*a == WindowAction::kDown) nominal.z() = -cell;
    if (*a == WindowAction::kLeft) nominal.y() = cell;
    if (*a == WindowAction::kRight) nominal.y() = -cell;
    const double off = (moved - nominal).tail<2>().norm();
    max_off = std::max(max_off, off);
    windy += env.steady_wind().norm() > 1.0 && off > 0.1;
  }
  EXPECT_GT(max_off, 0.15) << "the wind must matter";
  EXPECT_GT(windy, 0);
}

TEST(WindowCrossingTest, RejectsBadVariationAndSensorFieldsNamingThem) {
  const auto expect_field = [](WindowCrossingParams p, const char* field) {
    try {
      WindowCrossing env(p);
      FAIL() << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind(std::string(field) + ": ", 0), 0u) << e.what();
    }
  };
  WindowCrossingParams p;
  p.episode.window_side_spread_m = 1.2;
  expect_field(p, "window_side_spread_m");
  p = WindowCrossingParams{};
  p.episode.distance_spread_m = 4.4;
  expect_field(p, "distance_spread_m");
  p = WindowCrossingParams{};
  p.sensor.noise_std_gray = -1;
  expect_field(p, "noise_std_gray");
  p = WindowCrossingParams{};
  p.wind.gust_std_mps = 50;
  expect_field(p, "gust_std_mps");
  p = WindowCrossingParams{};
  p.perception.blur_sigma_px = -0.5;
  expect_field(p, "blur_sigma_px");
  p = WindowCrossingParams{};
  p.episode.align_looks = 0;
  expect_field(p, "align_looks");
  p = WindowCrossingParams{};
  p.episode.start_yaw_max_deg = 40;
  expect_field(p, "start_yaw_max_deg");
  p = WindowCrossingParams{};
  p.perception.merge_split = 2;
  expect_field(p, "merge_split");
}

TEST(WindowCrossingTest, YawedStartTurnsTheCameraAndTheGridMappingUndoesIt) {
  WindowCrossing env;  // the default task: start heading uniform in +-10 degrees
  const physics::Camera facing(env.params().camera);
  double max_yaw = 0.0;
  int correct = 0;
  constexpr int kPlacements = 40;
  for (int i = 0; i < kPlacements; ++i) {
    const WindowObservation obs = env.Reset(static_cast<std::uint64_t>(i) + 1);
    const double yaw = env.yaw_deg();
    ASSERT_LE(std::abs(yaw), 10.0);
    max_yaw = std::max(max_yaw, std::abs(yaw));
    // The body in Bullet and the camera turn together; the camera is
    // camera_forward_m ahead along the heading.
    const double rad = yaw * std::numbers::pi / 180.0;
    EXPECT_DOUBLE_EQ(env.world().uav_yaw_rad(), rad);
    const Eigen::Vector3d cam = env.world().camera_W();
    EXPECT_NEAR((cam - env.world().uav().p_W).y(), env.params().uav.camera_forward_m * std::sin(rad), 1e-12);
    // The window in the turned image is shifted by about f tan(yaw) (to the
    // right for a heading towards +y); mapped back, it is where the camera
    // facing the wall sees it.
    const Eigen::Vector3d c = physics::WindowCentreW(env.wall(), env.window_yz());
    const Eigen::Vector2d in_image = *env.camera().Project(cam, c);
    const Eigen::Vector2d straight = *facing.Project(cam, c);
    EXPECT_NEAR((env.FacingWallPx(in_image) - straight).norm(), 0.0, 1e-9);
    const double shift = facing.focal_px() * std::tan(rad);
    EXPECT_NEAR(in_image.x() - straight.x(), shift, 0.35 * std::abs(shift) + 0.5) << "yaw " << yaw;
    EXPECT_EQ(env.info().true_state, env.perception().StateOf(straight));
    correct += env.info().perception_correct;
  }
  EXPECT_GT(max_yaw, 8.0);
  // At 10 degrees the shift is about 14 px, more than a grid cell at 6 m:
  // without the mapping back most outer states would be wrong.
  EXPECT_GE(correct, 0.8 * kPlacements);
}

TEST(WindowCrossingTest, DiagonalAndCentringMovesFlyWhereTheySay) {
  WindowCrossing env(CleanWindowTask());  // calm air, stiff hold
  const double cell = env.params().perception.grid_cell_m;
  int diagonals = 0, centred = 0;
  for (std::uint64_t seed = 1; seed <= 40 && (diagonals < 3 || centred < 3); ++seed) {
    WindowObservation obs = env.Reset(seed);
    if (!obs.window_seen || obs.state.row == 2 || obs.state.col == 2) continue;
    const int dr = obs.state.row < 2 ? 1 : -1, dc = obs.state.col < 2 ? 1 : -1;
    const Eigen::Vector3d start = env.info().uav.p_W;
    if (diagonals < 3) {
      // A diagonal: one cell on both axes (down = -z, right = -y), one move.
      const WindowStep s = env.StepCells(dr, dc, false);
      EXPECT_EQ(s.info.moves, 1);
      EXPECT_NEAR(s.info.uav.p_W.y() - start.y(), -dc * cell, 0.03);
      EXPECT_NEAR(s.info.uav.p_W.z() - start.z(), -dr * cell, 0.03);
      ++diagonals;
    } else {
      // Centring: the window ends at the centre of the cell reached.
      const WindowStep s = env.StepCells(dr, dc, true);
      ASSERT_TRUE(s.observation.window_seen);
      EXPECT_EQ(s.observation.state, (physics::GridState{obs.state.row + dr, obs.state.col + dc}));
      const Eigen::Vector2d o = s.observation.offset_cells;
      EXPECT_LT((o - o.array().round().matrix()).cwiseAbs().maxCoeff(), 0.15) << o.transpose();  // started up to 0.3 off
      ++centred;
    }
  }
  EXPECT_EQ(diagonals, 3);
  EXPECT_EQ(centred, 3);
  env.Reset(1);
  const auto expect_field = [&](int dr, int dc, const char* field) {
    try {
      env.StepCells(dr, dc, false);
      FAIL() << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind(std::string(field) + ": ", 0), 0u) << e.what();
    }
  };
  expect_field(2, 0, "d_row");
  expect_field(0, -3, "d_col");
  expect_field(0, 0, "d_col");
}

TEST(WindowCrossingTest, ForwardOnMemoryCrossesAWindowFlownOutOfView) {
  // Calm air, stiff hold, a plain wall: the UAV sees the window, flies 4 m
  // further to the side (two moves) so that it leaves the view, and crosses
  // on its memory: the last sighting, corrected by its own displacement since.
  WindowCrossingParams p = CleanWindowTask();
  WindowCrossing env(p);
  int crossed = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    WindowObservation obs = env.Reset(seed);
    ASSERT_TRUE(obs.window_seen);
    EXPECT_TRUE(env.remembers_window());
    // Seen now: forward is Step(kForward)'s.
    EXPECT_THROW(env.StepForwardOnMemory(), std::logic_error);
    const double away = env.info().uav.p_W.y() >= env.window_yz().x() ? 1.0 : -1.0;  // +y is left
    WindowStep s = env.StepOffset(Eigen::Vector2d(2.0 * away, 0.0));
    s = env.StepOffset(Eigen::Vector2d(2.0 * away, 0.0));
    ASSERT_FALSE(s.observation.window_seen) << "seed " << seed;
    s = env.StepForwardOnMemory();
    EXPECT_TRUE(s.terminated);
    EXPECT_TRUE(s.info.success) << "seed " << seed << " contact " << s.info.wall_contact;
    crossed += s.info.success;
  }
  EXPECT_EQ(crossed, 4);
}

}  // namespace
}  // namespace spikefly::scenarios
