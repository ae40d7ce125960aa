// Wind on the UAV against closed forms: a free body (no thrust) in a steady
// wind relaxes to the air speed with the time constant m / k of its linear
// drag; the gusts have the Ornstein-Uhlenbeck spread and correlation asked for.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "physics/wind.h"
#include "physics/world.h"

namespace spikefly::physics {
namespace {

TEST(WindTest, SteadyWindMovesAFreeBodyAsTheDragLawSays) {
  WorldParams wp;
  wp.gravity_mps2 = 0.0;  // only the wind acts
  World world(wp);
  UavParams u;
  u.drag_n_per_mps = 0.6;
  world.AddUav(u, {0.0, 0.0, 2.0});
  UavCommand free_body;
  free_body.thrust_on = false;
  world.SetUavCommand(free_body);
  const Eigen::Vector3d w(0.0, 1.5, -0.8);
  world.SetWind(w);
  // m dv/dt = k (w - v): v(t) = w (1 - e^{-t/tau}), p(t) = p0 + w (t - tau (1 - e^{-t/tau})), tau = m / k.
  const double tau = u.mass_kg / u.drag_n_per_mps;
  for (int step = 1; step <= 3000; ++step) {
    world.Step();
    if (step % 500 != 0) continue;
    const double t = step * 1e-3;
    const double e = std::exp(-t / tau);
    const BodyState s = world.uav();
    const Eigen::Vector3d v = w * (1.0 - e);
    const Eigen::Vector3d p = Eigen::Vector3d(0, 0, 2.0) + w * (t - tau * (1.0 - e));
    // Semi-implicit Euler at 1 ms: errors of order dt / tau of the change.
    EXPECT_NEAR((s.v_W - v).norm(), 0.0, 2e-3 * w.norm()) << "t = " << t;
    EXPECT_NEAR((s.p_W - p).norm(), 0.0, 2e-3 * w.norm()) << "t = " << t;
  }
  // Calm air and no drag: the body keeps still.
  World calm(wp);
  calm.AddUav(UavParams{}, {0.0, 0.0, 2.0});
  calm.SetUavCommand(free_body);
  calm.SetWind(w);  // no drag coefficient: no force
  for (int i = 0; i < 500; ++i) calm.Step();
  EXPECT_LT(calm.uav().v_W.norm(), 1e-12);
}

TEST(WindTest, HoveringUavSitsOffItsTargetByTheControllersSteadyStateError) {
  // The position hold has no integrator: the wind's acceleration a = k w / m
  // is balanced at an offset a / (K_v K_p) downwind.
  WorldParams wp;
  World world(wp);
  UavParams u;
  u.drag_n_per_mps = 0.6;
  u.velocity_gain_per_s = 3.0;
  u.position_gain_per_s = 1.0;
  const Eigen::Vector3d target(0.0, 0.0, 2.0);
  world.AddUav(u, target);
  const Eigen::Vector3d w(0.0, 2.0, 0.0);
  world.SetWind(w);
  for (int i = 0; i < 20000; ++i) world.Step();
  const double expected = u.drag_n_per_mps * w.y() / u.mass_kg / (u.velocity_gain_per_s * u.position_gain_per_s);
  EXPECT_NEAR(world.uav().p_W.y() - target.y(), expected, 1e-3);
  EXPECT_NEAR(world.uav().p_W.z(), target.z(), 1e-3);
}

TEST(WindTest, GustsHaveTheirStationarySpreadAndCorrelationTime) {
  WindParams p;
  p.steady_lateral_max_mps = 0.0;
  p.steady_vertical_max_mps = 0.0;
  p.gust_std_mps = 0.3;
  p.gust_tau_ms = 200.0;
  Wind wind(p);
  std::mt19937_64 rng(3);
  wind.Reset(rng);
  double sum2 = 0.0, lag = 0.0;
  const int n = 400000, k = 200;  // lag k = tau steps of 1 ms
  std::vector<double> y(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    wind.Step(1.0, rng);
    y[static_cast<std::size_t>(i)] = wind.velocity().y();
    sum2 += y[static_cast<std::size_t>(i)] * y[static_cast<std::size_t>(i)];
  }
  for (int i = 0; i + k < n; ++i) lag += y[static_cast<std::size_t>(i)] * y[static_cast<std::size_t>(i + k)];
  const double var = sum2 / n;
  EXPECT_NEAR(std::sqrt(var), 0.3, 0.03);
  EXPECT_NEAR(lag / (n - k) / var, std::exp(-1.0), 0.08);  // autocorrelation at one tau
  EXPECT_EQ(wind.velocity().x(), 0.0);
}

TEST(WindTest, RejectsBadParametersNamingTheField) {
  WindParams p;
  p.gust_tau_ms = 0.0;
  try {
    Wind w(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("gust_tau_ms: ", 0), 0u) << e.what();
  }
  UavParams u;
  u.drag_n_per_mps = -1.0;
  try {
    Validate(u, 1e-3);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("drag_n_per_mps: ", 0), 0u) << e.what();
  }
}

}  // namespace
}  // namespace spikefly::physics
