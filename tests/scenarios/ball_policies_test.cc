// The camera-only policy (CameraPolicy): what it reads, its blob
// measurement, its perception (BallTracker), its settings' validation.
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "scenarios/ball_policies.h"

namespace spikefly::scenarios {
namespace {

TEST(BallCameraPolicyTest, BlobIsTheEventsCentroidAndExtent) {
  // Events at (row, col) (10, 20), (10, 22), (11, 21) of a 64-wide frame.
  const std::vector<physics::PixelEvent> events = {{10 * 64 + 20, 1}, {10 * 64 + 22, -1}, {11 * 64 + 21, 1}};
  const BallBlob b = MeasureBlob(events, 64, 48);
  EXPECT_EQ(b.events, 3);
  EXPECT_DOUBLE_EQ(b.u_px, 21.5);
  EXPECT_DOUBLE_EQ(b.v_px, 10.0 + 0.5 + 1.0 / 3.0);
  EXPECT_EQ(b.width_px, 3);
  EXPECT_EQ(b.height_px, 2);
  EXPECT_FALSE(b.touches_border);
  const std::vector<physics::PixelEvent> top = {{5, 1}};
  EXPECT_TRUE(MeasureBlob(top, 64, 48).touches_border);
  EXPECT_EQ(MeasureBlob({}, 64, 48).events, 0);
}

// Its decisions are a function of the event frames and the odometry only:
// given the true state, or one whose ball, throw and outcome are garbage,
// or only (events, y, v) through Decide, it takes the same action at every
// millisecond. And it sees: it leaves for the aimed throws and stays for
// the harmless ones of these seeds.
TEST(BallCameraPolicyTest, DecidesFromEventsAndOdometryOnly) {
  const BallAvoidanceParams p;
  BallAvoidance env(p);
  CameraPolicy truth(p), garbage(p), bare(p);
  int aimed = 0, harmless = 0;
  for (const std::uint64_t seed : {1, 3, 6, 7}) {
    BallObservation obs = env.Reset(seed);
    truth.Reset(seed);
    garbage.Reset(seed);
    bare.Reset(seed);
    BallInfo info = env.info();
    int steps = 0, moves = 0;
    for (;;) {
      BallInfo fake;  // only the UAV's own state is true
      fake.uav.p_W = info.uav.p_W;
      fake.uav.v_W = info.uav.v_W;
      fake.ball.p_W = Eigen::Vector3d(-7.0, 11.0, 0.3 * steps);
      fake.ball.v_W = Eigen::Vector3d(1.0, -2.0, 3.0);
      fake.released = steps % 2 == 0;
      fake.harmless = !info.harmless;
      fake.hit = fake.success = steps % 3 == 0;
      const BallAction a = truth.Act(obs, info);
      ASSERT_EQ(garbage.Act(obs, fake), a) << "seed " << seed << " step " << steps;
      ASSERT_EQ(bare.Decide(obs, info.uav.p_W.y(), info.uav.v_W.y()), a) << "seed " << seed << " step " << steps;
      ASSERT_EQ(garbage.returning(), truth.returning());
      moves += a != BallAction::kHover;
      const BallStep st = env.Step(a);
      obs = st.observation;
      info = st.info;
      ++steps;
      if (st.terminated || st.truncated) break;
    }
    EXPECT_TRUE(info.success) << "seed " << seed;
    if (info.harmless) {
      ++harmless;
      EXPECT_LT(info.max_distance_m, p.episode.stay_radius_m) << "seed " << seed << ": stays for a harmless throw";
    } else {
      ++aimed;
      EXPECT_GT(moves, 0) << "seed " << seed << ": dodges an aimed throw";
    }
  }
  EXPECT_EQ(aimed, 3);
  EXPECT_EQ(harmless, 1);
}

// Its perception is BallTracker's: a tracker fed the same frames and
// odometry holds the policy's estimate bit for bit at every millisecond,
// through a flight the policy flies (it dodges); no estimate before the
// ball is seen; a reset forgets the ball.
TEST(BallCameraPolicyTest, ItsPerceptionIsTheTracker) {
  const BallAvoidanceParams p;
  BallAvoidance env(p);
  CameraPolicy policy(p);
  BallTracker tracker(p);
  for (const std::uint64_t seed : {3, 2}) {
    BallObservation obs = env.Reset(seed);
    policy.Reset(seed);
    tracker.Reset();
    EXPECT_FALSE(tracker.estimate().valid);
    EXPECT_FALSE(tracker.seen());
    BallInfo info = env.info();
    bool seen = false;
    int estimates = 0;
    for (;;) {
      const BallAction a = policy.Act(obs, info);
      if (obs.frame_ready) tracker.AddFrame(obs.events, obs.frame_time_ms, info.uav.p_W.y(), info.uav.v_W.y());
      seen = seen || !obs.events.empty();
      if (!seen) {
        EXPECT_FALSE(tracker.seen());
      }
      const BallEstimate& want = policy.estimate();
      const BallEstimate& got = tracker.estimate();
      ASSERT_EQ(got.valid, want.valid);
      ASSERT_EQ(got.frames, want.frames);
      ASSERT_EQ(got.p_W, want.p_W) << "seed " << seed << " at " << obs.time_ms;
      ASSERT_EQ(got.v_W, want.v_W);
      ASSERT_EQ(tracker.released(), policy.released());
      estimates += got.valid ? 1 : 0;
      const BallStep st = env.Step(a);
      obs = st.observation;
      info = st.info;
      if (st.terminated || st.truncated) break;
    }
    EXPECT_GT(estimates, 300) << "seed " << seed;
    EXPECT_GE(tracker.estimate().frames, 10);
  }
}

TEST(BallCameraPolicyTest, BadSettingsAreRejectedNamingTheField) {
  const BallAvoidanceParams p;
  auto message = [&](auto edit) {
    BallCameraParams c;
    edit(c);
    try {
      CameraPolicy policy(p, c);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message([](BallCameraParams&) {}), "accepted");
  EXPECT_EQ(message([](BallCameraParams& c) { c.min_events = 0; }).rfind("min_events: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.size_scale = 0.0; }).rfind("size_scale: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.size_motion = -1.0; }).rfind("size_motion: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.rise_px = 0.0; }).rfind("rise_px: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.min_frames = 1; }).rfind("min_frames: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.max_frames = 2; }).rfind("max_frames: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.bearing_sigma_px = 0.0; }).rfind("bearing_sigma_px: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.size_sigma_px = -1.0; }).rfind("size_sigma_px: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.fit_iterations = 0; }).rfind("fit_iterations: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.margin_m = -0.1; }).rfind("margin_m: ", 0), 0u);
  EXPECT_EQ(message([](BallCameraParams& c) { c.lead_ms = -5; }).rfind("lead_ms: ", 0), 0u);
  EXPECT_NE(MakeBallPolicy("camera", p), nullptr);
  try {
    MakeBallPolicy("eyes", p);
    ADD_FAILURE() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("camera"), std::string::npos);
  }
  BallCameraParams bad;
  bad.max_frames = 1;
  EXPECT_THROW(BallTracker(p, bad), std::invalid_argument);
  BallOracleParams o;
  o.start_lead_ms = -1;
  EXPECT_THROW(OraclePolicy(p, o), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::scenarios
