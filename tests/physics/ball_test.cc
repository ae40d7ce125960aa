// The ball in a real Bullet world against the closed-form ballistic path and
// the quadratic drag law.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "physics/ball.h"
#include "physics/world.h"

namespace spikefly::physics {
namespace {

constexpr double kG = 9.81;

BallParams NoDrag() {
  BallParams b;
  b.drag_enabled = false;
  return b;
}

TEST(BallTest, FollowsTheClosedFormBallisticPathWithDragOff) {
  World world(WorldParams{});
  const Eigen::Vector3d p0(0.0, 0.0, 10.0), v0(3.0, 1.0, 2.0);
  world.AddBall(NoDrag(), p0, v0);
  double worst = 0.0;
  for (int n = 1; n <= 1000; ++n) {
    world.Step();
    const double t = n * 1e-3;
    const Eigen::Vector3d expected = p0 + v0 * t + Eigen::Vector3d(0, 0, -0.5 * kG * t * t);
    worst = std::max(worst, (world.ball().p_W - expected).norm());
  }
  EXPECT_LT(worst, 1e-3) << "after 1 s";
  EXPECT_LT(worst, 1e-9) << "leapfrog is exact for constant gravity";
  // The reported velocity is at the same instant as the position.
  EXPECT_NEAR((world.ball().v_W - (v0 + Eigen::Vector3d(0, 0, -kG))).norm(), 0.0, 1e-9);
}

// Reference: dv/dt = g - (k/m)|v|v by RK4 with a step 100 times finer.
Eigen::Vector3d DragReference(Eigen::Vector3d p, Eigen::Vector3d v, double k_per_kg, double t_end) {
  const Eigen::Vector3d g(0, 0, -kG);
  const auto acc = [&](const Eigen::Vector3d& u) -> Eigen::Vector3d { return g - k_per_kg * u.norm() * u; };
  const double h = 1e-5;
  for (double t = 0; t < t_end - 0.5 * h; t += h) {
    const Eigen::Vector3d k1v = acc(v), k1p = v;
    const Eigen::Vector3d k2v = acc(v + 0.5 * h * k1v), k2p = v + 0.5 * h * k1v;
    const Eigen::Vector3d k3v = acc(v + 0.5 * h * k2v), k3p = v + 0.5 * h * k2v;
    const Eigen::Vector3d k4v = acc(v + h * k3v), k4p = v + h * k3v;
    p += h / 6 * (k1p + 2 * k2p + 2 * k3p + k4p);
    v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
  }
  return p;
}

TEST(BallTest, DragSlowsItAsTheQuadraticLawSays) {
  BallParams drag;
  drag.drag_enabled = true;
  const double k_per_kg = DragConstant(drag) / drag.mass_kg;
  // 0.5 * 1.225 * 0.47 * pi * 0.123^2 / 0.6
  EXPECT_NEAR(k_per_kg, 0.5 * 1.225 * 0.47 * M_PI * 0.123 * 0.123 / 0.6, 1e-12);

  const Eigen::Vector3d p0(0.0, 0.0, 10.0), v0(8.0, 0.0, 3.0);
  World with(WorldParams{}), without(WorldParams{});
  with.AddBall(drag, p0, v0);
  without.AddBall(NoDrag(), p0, v0);
  for (int n = 0; n < 1000; ++n) {
    with.Step();
    without.Step();
  }
  const Eigen::Vector3d reference = DragReference(p0, v0, k_per_kg, 1.0);
  EXPECT_LT((with.ball().p_W - reference).norm(), 2e-3);
  // It falls short of the drag-free path, by about 0.3 m at 8 m/s.
  const double shortfall = without.ball().p_W.x() - with.ball().p_W.x();
  EXPECT_GT(shortfall, 0.2);
  EXPECT_LT(with.ball().v_W.x(), 8.0 * 0.96);
}

TEST(BallTest, AimedThrowPassesThroughTheAimPoint) {
  for (const bool drag_on : {false, true}) {
    BallParams b;
    b.drag_enabled = drag_on;
    const Eigen::Vector3d p0(4.0, 0.5, 1.2), aim(0.0, 0.0, 1.5);
    const Eigen::Vector3d v0 = AimThrow(b, kG, 1e-3, p0, aim, 4.0);
    EXPECT_NEAR(std::hypot(v0.x(), v0.y()), 4.0, drag_on ? 0.3 : 1e-12);
    World world(WorldParams{});
    world.AddBall(b, p0, v0);
    double closest = 1e9;
    for (int n = 0; n < 1500; ++n) {
      world.Step();
      closest = std::min(closest, (world.ball().p_W - aim).norm());
    }
    EXPECT_LT(closest, 5e-3) << (drag_on ? "with drag" : "without drag");
  }
}

TEST(BallTest, SampledThrowsStayInTheirRanges) {
  const BallParams b;
  std::mt19937_64 rng(3);
  const Eigen::Vector3d target(0, 0, 1.5);
  int harmless = 0;
  for (int i = 0; i < 200; ++i) {
    const Throw t = SampleThrow(b, kG, 1e-3, target, rng);
    EXPECT_GE(t.p0_W.x(), 3.0);
    EXPECT_LE(t.p0_W.x(), 5.0);
    EXPECT_LE(std::abs(t.p0_W.y()), 2.5);
    EXPECT_GE(t.release_ms, 300.0);
    EXPECT_LE(t.release_ms, 1500.0);
    const double miss = std::abs(t.aim_W.y() - target.y());
    if (t.harmless) {
      EXPECT_GT(miss, 0.7 - 0.6);
    } else {
      EXPECT_LT((t.aim_W - target).norm(), 0.6);  // 0.1 m noise: beyond 6 sigma
    }
    harmless += t.harmless;
  }
  EXPECT_GT(harmless, 40);  // 30% of 200
  EXPECT_LT(harmless, 80);
}

TEST(BallTest, RejectsBadParametersNamingTheField) {
  BallParams b;
  b.radius_m = -1.0;
  try {
    Validate(b);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("radius_m: ", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find("-1"), std::string::npos);
  }
  b = BallParams{};
  b.throw_speed_max_mps = 1.0;
  EXPECT_THROW(Validate(b), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::physics
