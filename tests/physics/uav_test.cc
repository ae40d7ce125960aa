// The UAV's flight controller in a real Bullet world: speed limit, bounded
// acceleration, altitude hold, position moves.
#include <cmath>

#include <gtest/gtest.h>

#include "physics/uav.h"
#include "physics/world.h"

namespace spikefly::physics {
namespace {

TEST(UavTest, VelocityControllerReachesAndNeverExceedsTheSpeedLimit) {
  const UavParams p;
  World world(WorldParams{});
  world.AddUav(p, {0, 0, 1.5});
  UavCommand cmd;
  cmd.p_ref_W = {0, 0, 1.5};
  cmd.hold_position = {true, false, true};
  double top_speed = 0.0, top_accel = 0.0, lowest = 1e9, highest = -1e9;
  Eigen::Vector3d v_prev = world.uav().v_W;
  bool reached = false;
  for (int n = 0; n < 4000; ++n) {
    // Full speed left, then right, then a hard stop: the worst reversals.
    cmd.v_ref_W.y() = n < 1500 ? 3.0 : n < 3000 ? -10.0 : 0.0;  // asks for more than allowed
    world.SetUavCommand(cmd);
    world.Step();
    const BodyState s = world.uav();
    top_speed = std::max(top_speed, s.v_W.norm());
    top_accel = std::max(top_accel, (s.v_W - v_prev).norm() / 1e-3);
    v_prev = s.v_W;
    if (n < 1500 && s.v_W.y() > 3.0 - 1e-6) reached = true;
    lowest = std::min(lowest, s.p_W.z());
    highest = std::max(highest, s.p_W.z());
  }
  EXPECT_TRUE(reached);
  EXPECT_LE(top_speed, p.max_speed_mps + 1e-9);
  EXPECT_LE(top_accel, p.max_accel_mps2 + 1e-6);
  // Altitude hold: the lateral manoeuvres do not move it vertically.
  EXPECT_NEAR(lowest, 1.5, 1e-6);
  EXPECT_NEAR(highest, 1.5, 1e-6);
  EXPECT_NEAR(world.uav().v_W.norm(), 0.0, 1e-3);
}

TEST(UavTest, AltitudeHoldRecoversFromAnOffset) {
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.0});
  UavCommand cmd;
  cmd.p_ref_W = {0, 0, 2.0};
  world.SetUavCommand(cmd);
  double highest = 0.0;
  for (int n = 0; n < 3000; ++n) {
    world.Step();
    highest = std::max(highest, world.uav().p_W.z());
  }
  EXPECT_NEAR(world.uav().p_W.z(), 2.0, 1e-3);
  EXPECT_LT(highest, 2.0 + 1e-3) << "the cascade is overdamped: no overshoot";
}

TEST(UavTest, ControllerMathClipsSpeedAndAcceleration) {
  UavParams p;
  UavCommand cmd;
  cmd.hold_position = {false, false, false};
  cmd.v_ref_W = {100, 0, 0};
  const Eigen::Vector3d a = ControlAcceleration(p, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), cmd);
  EXPECT_NEAR(a.norm(), p.max_accel_mps2, 1e-12);
  cmd.v_ref_W = {0.1, 0, 0};
  const Eigen::Vector3d small = ControlAcceleration(p, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), cmd);
  EXPECT_NEAR(small.x(), p.velocity_gain_per_s * 0.1, 1e-12);
}

TEST(UavTest, RejectsAGainThatWouldOvershootWithinAStep) {
  UavParams p;
  p.velocity_gain_per_s = 2000.0;
  try {
    Validate(p, 1e-3);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("velocity_gain_per_s: ", 0), 0u) << e.what();
  }
}

}  // namespace
}  // namespace spikefly::physics
