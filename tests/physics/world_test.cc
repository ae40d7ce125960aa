// Contacts, throws and determinism of a real Bullet world.
#include <cstring>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "physics/world.h"

namespace spikefly::physics {
namespace {

constexpr double kG = 9.81;

TEST(WorldTest, BallTouchingTheUavIsAContactAndOneJustApartIsNot) {
  const UavParams uav;
  const BallParams ball;
  // Ball resting beside the UAV's +y face: 1 mm apart, then 1 mm into it.
  for (const double gap : {0.001, -0.001}) {
    WorldParams wp;
    wp.gravity_mps2 = 0.0;
    World world(wp);
    world.AddUav(uav, {0, 0, 1.5});
    world.AddBall(ball, {0, 0.5 * uav.span_m + ball.radius_m + gap, 1.5}, Eigen::Vector3d::Zero());
    world.Step();
    EXPECT_EQ(world.contacts().uav_ball, gap < 0) << "gap " << gap;
    EXPECT_FALSE(world.contacts().uav_wall);
    EXPECT_FALSE(world.contacts().uav_ground);
  }
}

TEST(WorldTest, UavFlyingIntoTheWallTouchesItAndThroughTheWindowDoesNot) {
  WallParams wall;
  wall.random_window = false;
  wall.window_y_m = 0.0;
  wall.window_z_m = 2.0;
  for (const double z : {2.0, 3.0}) {  // window centre, then solid wall
    World world(WorldParams{});
    world.AddWall(wall, {wall.window_y_m, wall.window_z_m});
    world.AddUav(UavParams{}, {0, 0, z});
    UavCommand cmd;
    cmd.p_ref_W = {0, 0, z};
    cmd.v_ref_W = {1.0, 0, 0};
    cmd.hold_position = {false, true, true};
    world.SetUavCommand(cmd);
    for (int n = 0; n < 6000 && world.uav().p_W.x() < 5.0; ++n) world.Step();
    EXPECT_EQ(world.contacts_ever().uav_wall, z == 3.0) << "z " << z;
    EXPECT_EQ(world.uav().p_W.x() >= 5.0, z == 2.0);
  }
}

TEST(WorldTest, BallLandingTouchesTheGround) {
  World world(WorldParams{});
  world.AddBall(BallParams{}, {0, 0, 1.0}, Eigen::Vector3d::Zero());
  int first = -1;
  for (int n = 0; n < 1000 && first < 0; ++n) {
    world.Step();
    if (world.contacts().ball_ground) first = n + 1;
  }
  // Free fall of (1 - r) m takes sqrt(2 * 0.877 / g) = 423 ms.
  EXPECT_NEAR(first, 423, 2);
}

TEST(WorldTest, AnUnnoisedThrowAtAHoveringUavHitsItEveryTime) {
  BallParams ball;
  ball.aim_noise_m = 0.0;
  ball.harmless_fraction = 0.0;  // every throw aimed at the start
  std::mt19937_64 rng(11);
  int hits = 0;
  constexpr int kThrows = 100;
  for (int i = 0; i < kThrows; ++i) {
    World world(WorldParams{});
    const Eigen::Vector3d start(0, 0, 1.5);
    world.AddUav(UavParams{}, start);
    const Throw t = SampleThrow(ball, kG, world.dt_s(), start, rng);
    world.AddBall(ball, t.p0_W, t.v0_W);
    for (int n = 0; n < 3000 && !world.contacts_ever().uav_ball && !world.contacts_ever().ball_ground; ++n)
      world.Step();
    hits += world.contacts_ever().uav_ball;
  }
  EXPECT_EQ(hits, kThrows);
}

std::vector<double> Trajectory(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  const Throw t = SampleThrow(BallParams{}, kG, world.dt_s(), {0, 0, 1.5}, rng);
  world.AddBall(BallParams{}, t.p0_W, t.v0_W);
  UavCommand cmd = world.uav_command();
  cmd.hold_position = {true, false, true};
  std::vector<double> out;
  for (int n = 0; n < 1500; ++n) {
    cmd.v_ref_W.y() = (n / 100) % 2 ? 3.0 : -1.0;
    world.SetUavCommand(cmd);
    world.Step();
    for (const BodyState& s : {world.uav(), world.ball()})
      for (int k = 0; k < 3; ++k) {
        out.push_back(s.p_W[k]);
        out.push_back(s.v_W[k]);
      }
  }
  return out;
}

TEST(WorldTest, SameSeedGivesTheSameTrajectoryBitForBit) {
  const std::vector<double> a = Trajectory(5), b = Trajectory(5), c = Trajectory(6);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
  EXPECT_NE(a, c);
}

TEST(WorldTest, BulletRayTestSeesTheBodies) {
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  world.AddBall(BallParams{}, {3, 0, 1.5}, Eigen::Vector3d::Zero());
  const Eigen::Vector3d from = world.camera_W();
  const auto hit = world.RayTest(from, from + Eigen::Vector3d(10, 0, 0));
  ASSERT_TRUE(hit);
  EXPECT_EQ(hit->body, BodyKind::kBall);
  EXPECT_NEAR(hit->distance_m, 3.0 - 0.123 - from.x(), 1e-3);
  const auto down = world.RayTest(from, from + Eigen::Vector3d(0, 0, -10));
  ASSERT_TRUE(down);
  EXPECT_EQ(down->body, BodyKind::kGround);
  EXPECT_NEAR(down->distance_m, 1.5, 1e-6);
}

}  // namespace
}  // namespace spikefly::physics
