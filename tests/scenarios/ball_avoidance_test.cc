// The ball-avoidance environment: contract, clock, reward, determinism and
// the reference policies' success rates.
#include <algorithm>
#include <cmath>
#include <string>
#include <cstring>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "scenarios/ball_avoidance.h"
#include "scenarios/ball_policies.h"

namespace spikefly::scenarios {
namespace {

struct Outcome {
  bool success = false;
  bool hit = false;
  double ret = 0.0;
};

Outcome RunEpisode(BallAvoidance& env, BallPolicy& policy, std::uint64_t seed) {
  BallObservation obs = env.Reset(seed);
  policy.Reset(seed + 17);
  BallInfo info;
  info.uav = env.world().uav();
  info.ball = env.world().ball();
  BallStep step;
  do {
    step = env.Step(policy.Act(obs, info));
    obs = step.observation;
    info = step.info;
  } while (!step.terminated && !step.truncated);
  return {info.success, info.hit, info.episode_return};
}

double SuccessRate(BallPolicy& policy, int episodes) {
  BallAvoidance env;
  int ok = 0;
  for (int e = 0; e < episodes; ++e) ok += RunEpisode(env, policy, 1000 + static_cast<std::uint64_t>(e)).success;
  return static_cast<double>(ok) / episodes;
}

TEST(BallAvoidanceTest, OracleDodgesAlmostEveryThrowAndHoverDoesNot) {
  OraclePolicy oracle{BallAvoidanceParams{}};
  HoverPolicy hover;
  RandomPolicy random;
  const double oracle_rate = SuccessRate(oracle, 60);
  const double hover_rate = SuccessRate(hover, 200);
  const double random_rate = SuccessRate(random, 100);
  std::printf("success rates over seeds 1000..: oracle %.3f (60), hover %.3f (200), random %.3f (100)\n",
              oracle_rate, hover_rate, random_rate);
  EXPECT_GE(oracle_rate, 0.98);
  EXPECT_LE(hover_rate, 0.45) << "30% of the throws are harmless";
  EXPECT_GT(random_rate, hover_rate);
  EXPECT_LT(random_rate, oracle_rate);
}

TEST(BallAvoidanceTest, SameSeedGivesTheSameEpisodeBitForBit) {
  const auto record = [](std::uint64_t seed) {
    BallAvoidance env;
    RandomPolicy policy;
    BallObservation obs = env.Reset(seed);
    policy.Reset(seed);
    std::vector<double> out;
    BallStep step;
    BallInfo info;
    do {
      step = env.Step(policy.Act(obs, info));
      obs = step.observation;
      info = step.info;
      for (int k = 0; k < 3; ++k) {
        out.push_back(info.uav.p_W[k]);
        out.push_back(info.ball.p_W[k]);
      }
      out.push_back(step.reward);
      for (const auto& e : obs.events) out.push_back(e.pixel * 2.0 + e.polarity);
    } while (!step.terminated && !step.truncated);
    return out;
  };
  const std::vector<double> a = record(42), b = record(42), c = record(43);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
  EXPECT_NE(a, c);
}

TEST(BallAvoidanceTest, EpisodesRunOnTwoThreadsMatchTheSequentialOnes) {
  // One environment per thread, no shared state: same seeds, same returns.
  const auto returns = [](std::uint64_t first, int n) {
    BallAvoidance env;
    OraclePolicy policy{BallAvoidanceParams{}};
    std::vector<double> out;
    for (int e = 0; e < n; ++e) out.push_back(RunEpisode(env, policy, first + static_cast<std::uint64_t>(e)).ret);
    return out;
  };
  const std::vector<double> sequential = returns(200, 6);
  std::vector<double> a, b;
  std::thread ta([&] { a = returns(200, 6); });
  std::thread tb([&] { b = returns(200, 6); });
  ta.join();
  tb.join();
  EXPECT_EQ(a, sequential);
  EXPECT_EQ(b, sequential);
}

TEST(BallAvoidanceTest, SharesTheOneMillisecondClockAndFramesArriveAt31Fps) {
  BallAvoidanceParams p;
  p.ball.release_time_min_ms = p.ball.release_time_max_ms = 0.0;  // thrown at once
  BallAvoidance env(p);
  BallObservation obs = env.Reset(3);
  EXPECT_TRUE(obs.frame_ready);
  EXPECT_EQ(obs.frame_index, 0);
  EXPECT_TRUE(obs.events.empty()) << "no previous frame, no events";
  std::vector<double> frame_times;
  int events = 0;
  for (int n = 1; n <= 1000; ++n) {
    BallStep s = env.Step(BallAction::kHover);
    EXPECT_DOUBLE_EQ(s.observation.time_ms, n);
    if (s.observation.frame_ready) {
      frame_times.push_back(s.observation.frame_time_ms);
      events += static_cast<int>(s.observation.events.size());
    }
    if (s.terminated || s.truncated) break;
  }
  ASSERT_GE(frame_times.size(), 18u);
  for (std::size_t k = 0; k < frame_times.size(); ++k)
    EXPECT_EQ(frame_times[k], std::ceil((static_cast<double>(k) + 1) * 1000.0 / 31.0 - 1e-9)) << k;
  EXPECT_GT(events, 20) << "the flying ball makes events";
}

TEST(BallAvoidanceTest, RewardFallsWithDistanceAndAHitCancelsIt) {
  BallAvoidance env;
  EXPECT_DOUBLE_EQ(env.RewardBase(0.0), 1.0);
  EXPECT_NEAR(env.RewardBase(0.5), std::exp(-1.0), 1e-12);
  HoverPolicy hover;
  // Find a hit and check the final return: -(factor - 1) * gathered.
  for (std::uint64_t seed = 1; seed < 50; ++seed) {
    env.Reset(seed);
    if (env.current_throw().harmless) continue;
    double gathered = 0.0;
    BallStep s;
    do {
      s = env.Step(BallAction::kHover);
      if (!s.info.hit) {
        EXPECT_NEAR(s.reward, 1e-3 * env.RewardBase(s.info.distance_m), 1e-15);
        gathered += s.reward;
      }
    } while (!s.terminated && !s.truncated);
    if (!s.info.hit) continue;
    EXPECT_NEAR(s.reward, -2.0 * gathered, 1e-9);
    EXPECT_NEAR(s.info.episode_return, -gathered, 1e-9);
    EXPECT_TRUE(s.terminated);
    return;
  }
  FAIL() << "no hit in 49 hovering episodes";
}

TEST(BallAvoidanceTest, RejectsInvalidActionsAndStepsAfterTheEnd) {
  BallAvoidance env;
  env.Reset(1);
  try {
    env.Step(7);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("action: ", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find("7"), std::string::npos);
  }
  EXPECT_THROW(env.Step(static_cast<BallAction>(-1)), std::invalid_argument);
  BallStep s;
  do s = env.Step(2);
  while (!s.terminated && !s.truncated);
  EXPECT_THROW(env.Step(BallAction::kHover), std::logic_error);
}

TEST(BallAvoidanceTest, TheTimeLimitTruncatesTheEpisode) {
  BallAvoidanceParams p;
  p.episode.time_limit_ms = 100.0;
  BallAvoidance env(p);
  env.Reset(4);
  BallStep s;
  int steps = 0;
  do {
    s = env.Step(BallAction::kHover);
    ++steps;
  } while (!s.terminated && !s.truncated);
  EXPECT_TRUE(s.truncated);
  EXPECT_FALSE(s.terminated);
  EXPECT_EQ(steps, 100);
}

TEST(BallAvoidanceTest, ANonFiniteStateTruncatesTheEpisode) {
  BallAvoidance env;
  env.Reset(1);
  env.Step(BallAction::kLeft);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  env.mutable_world().SetBallState({nan, 0, 1}, {0, 0, 0});
  const BallStep s = env.Step(BallAction::kLeft);
  EXPECT_TRUE(s.truncated);
  EXPECT_FALSE(s.terminated);
  EXPECT_TRUE(s.info.non_finite);
  EXPECT_TRUE(env.done());
  EXPECT_THROW(env.Step(0), std::logic_error);
  // The environment is reusable.
  env.Reset(2);
  EXPECT_FALSE(env.Step(BallAction::kHover).truncated);
}

TEST(BallAvoidanceTest, RejectsBadParametersNamingTheField) {
  BallAvoidanceParams p;
  p.reward.hit_penalty_factor = 0.5;
  try {
    BallAvoidance env(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("hit_penalty_factor: ", 0), 0u) << e.what();
  }
  p = BallAvoidanceParams{};
  p.camera.width_px = 0;
  EXPECT_THROW(BallAvoidance{p}, std::invalid_argument);
}

std::string ErrorOf(const BallAvoidanceParams& p) {
  try {
    BallAvoidance env(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(BallAvoidanceTest, TheThrowFieldsAreValidatedNamingTheField) {
  BallAvoidanceParams p;
  p.ball.release_time_max_ms = 100.0;  // below the minimum 300
  EXPECT_EQ(ErrorOf(p).rfind("release_time_max_ms: ", 0), 0u) << ErrorOf(p);
  p = {};
  p.ball.release_time_min_ms = -1.0;
  EXPECT_EQ(ErrorOf(p).rfind("release_time_min_ms: ", 0), 0u) << ErrorOf(p);
  p = {};
  p.ball.harmless_fraction = 1.5;
  EXPECT_EQ(ErrorOf(p).rfind("harmless_fraction: ", 0), 0u) << ErrorOf(p);
  p = {};
  p.ball.harmless_miss_max_m = 0.5;
  EXPECT_EQ(ErrorOf(p).rfind("harmless_miss_max_m: ", 0), 0u) << ErrorOf(p);
  p = {};
  p.episode.after_outcome_ms = -1.0;
  EXPECT_EQ(ErrorOf(p).rfind("after_outcome_ms: ", 0), 0u) << ErrorOf(p);
  p = {};
  p.episode.stay_radius_m = 0.0;
  EXPECT_EQ(ErrorOf(p).rfind("stay_radius_m: ", 0), 0u) << ErrorOf(p);
}

TEST(BallAvoidanceTest, TheBallRestsInTheHandWithoutEventsUntilItsRelease) {
  BallAvoidance env;
  env.Reset(11);
  const physics::Throw th = env.current_throw();
  ASSERT_GE(th.release_ms, 300.0);
  ASSERT_LE(th.release_ms, 1500.0);
  BallStep s;
  int frames = 0;
  for (int n = 1; n < th.release_ms - 1; ++n) {
    s = env.Step(BallAction::kHover);
    EXPECT_FALSE(s.info.released);
    EXPECT_EQ(s.info.ball.p_W, th.p0_W) << n;
    if (s.observation.frame_ready) {
      ++frames;
      EXPECT_TRUE(s.observation.events.empty()) << "frame at " << n << " ms";
    }
  }
  EXPECT_GT(frames, 8);
  // In view: the ball in the hand projects into the image.
  EXPECT_TRUE(env.camera().Project(env.world().camera_W(), th.p0_W).has_value());
  int events = 0;
  for (int n = 0; n < 200 && !s.terminated; ++n) {
    s = env.Step(BallAction::kHover);
    if (s.observation.frame_ready) events += static_cast<int>(s.observation.events.size());
  }
  EXPECT_TRUE(s.info.released);
  EXPECT_GT(events, 10) << "the thrown ball makes events";
}

TEST(BallAvoidanceTest, HarmlessThrowsAreHarmlessForAHoveringUav) {
  BallAvoidance env;
  HoverPolicy hover;
  int harmless = 0;
  for (std::uint64_t seed = 1; harmless < 40 && seed < 400; ++seed) {
    env.Reset(seed);
    if (!env.current_throw().harmless) continue;
    ++harmless;
    const Outcome o = RunEpisode(env, hover, seed);
    EXPECT_TRUE(o.success) << "seed " << seed;
    EXPECT_FALSE(o.hit) << "seed " << seed;
    EXPECT_GT(o.ret, 0.0);
  }
  EXPECT_EQ(harmless, 40);
}

TEST(BallAvoidanceTest, TheEpisodeGoesOnAfterTheBallHasPassed) {
  BallAvoidance env;
  HoverPolicy hover;
  for (std::uint64_t seed = 1; seed < 100; ++seed) {
    env.Reset(seed);
    if (!env.current_throw().harmless) continue;
    BallStep s;
    do s = env.Step(BallAction::kHover);
    while (!s.terminated && !s.truncated);
    ASSERT_TRUE(s.info.success);
    ASSERT_GE(s.info.outcome_ms, 0.0);
    EXPECT_NEAR(s.observation.time_ms, s.info.outcome_ms + 1000.0, 1.0);
    return;
  }
  FAIL() << "no harmless throw";
}

TEST(BallAvoidanceTest, TheLateralModelFliesAsTheWorldDoes) {
  // The oracle's and the blind search's model against Bullet: same actions, same offsets.
  BallAvoidanceParams p;
  BallAvoidance env(p);
  env.Reset(5);
  UavLateralModel model(p);
  double y = 0.0, v = 0.0, worst = 0.0;
  for (int n = 0; n < 600; ++n) {
    const BallAction a = n < 150 ? BallAction::kLeft : n < 250 ? BallAction::kHover : model.Return(y, v);
    const BallStep s = env.Step(a);
    if (s.terminated || s.truncated) break;
    model.Step(a, y, v);
    worst = std::max(worst, std::abs(s.info.uav.p_W.y() - y));
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_LT(std::abs(y), 0.03) << "fly back returns to the start";
}

TEST(BallAvoidanceTest, HomeFliesBackToTheStartAsTheReferencePoliciesDo) {
  // The home action is the world's return-to-home: the same law (and the
  // same flight) as the blind policies' and the oracle's "fly back".
  BallAvoidanceParams p;
  BallAvoidance env(p), ref(p);
  env.Reset(5);
  ref.Reset(5);
  UavLateralModel model(p);
  double y = 0.0, v = 0.0, worst = 0.0, worst_model = 0.0;
  for (int n = 0; n < 900; ++n) {
    const BallAction a = n < 200 ? BallAction::kRight : BallAction::kHome;
    const BallInfo& before = ref.info();
    const BallAction r = n < 200 ? BallAction::kRight : model.Return(before.uav.p_W.y(), before.uav.v_W.y());
    const BallStep s = env.Step(a), t = ref.Step(r);
    if (s.terminated || s.truncated) break;
    model.Step(a, y, v);
    worst = std::max(worst, std::abs(s.info.uav.p_W.y() - t.info.uav.p_W.y()));
    worst_model = std::max(worst_model, std::abs(s.info.uav.p_W.y() - y));
  }
  EXPECT_EQ(worst, 0.0) << "home is ReturnToStart, step for step";
  EXPECT_LT(worst_model, 1e-6) << "the lateral model flies home as the world does";
  EXPECT_LT(std::abs(env.info().uav.p_W.y()), 0.02) << "back at the start";
  EXPECT_LT(std::abs(env.info().uav.v_W.y()), 0.05) << "and holding it";
  EXPECT_STREQ(BallActionName(BallAction::kHome), "home");
  // At the start home is hover.
  EXPECT_EQ(ReturnToStart(p.uav, 0.0, 0.0), BallAction::kHover);
}

// The expected length that balances MPI shares: the throw's own draws (the
// episode's generator), and within a few hundred ms of what a UAV that is
// not hit flies (the oracle's episodes run to the ball's pass + 1 s).
TEST(BallAvoidanceTest, ExpectedEpisodeLengthFollowsTheThrow) {
  const BallAvoidanceParams p;
  OraclePolicy oracle{p};
  BallAvoidance env(p);
  int close = 0, episodes = 0;
  double prev_expected = -1.0;
  bool varies = false;
  for (std::uint64_t seed = 2000; seed < 2012; ++seed) {
    std::mt19937_64 a(seed), b(seed);
    const physics::Throw drawn = physics::DrawThrow(p.ball, {0.0, 0.0, p.episode.altitude_m}, a);
    const physics::Throw thrown = physics::SampleThrow(p.ball, p.world.gravity_mps2, 1e-3, {0.0, 0.0, p.episode.altitude_m}, b);
    EXPECT_EQ(drawn.p0_W, thrown.p0_W);
    EXPECT_EQ(drawn.aim_W, thrown.aim_W);
    EXPECT_EQ(drawn.release_ms, thrown.release_ms);
    EXPECT_EQ(drawn.harmless, thrown.harmless);
    const double expected = ExpectedEpisodeMs(p, seed);
    EXPECT_GE(expected, p.episode.after_outcome_ms);
    EXPECT_LE(expected, p.episode.time_limit_ms);
    varies = varies || (prev_expected >= 0 && std::abs(expected - prev_expected) > 100.0);
    prev_expected = expected;
    env.Reset(seed);
    oracle.Reset(seed + 17);
    BallObservation obs = env.Reset(seed);
    BallInfo info;
    info.uav = env.world().uav();
    info.ball = env.world().ball();
    BallStep step;
    int ms = 0;
    do {
      step = env.Step(oracle.Act(obs, info));
      obs = step.observation;
      info = step.info;
      ++ms;
    } while (!step.terminated && !step.truncated);
    if (info.hit) continue;
    ++episodes;
    close += std::abs(ms - expected) <= 300.0 ? 1 : 0;
    std::printf("seed %d: %d ms flown, %.0f expected\n", static_cast<int>(seed), ms, expected);
  }
  EXPECT_TRUE(varies);
  EXPECT_GE(episodes, 10);
  EXPECT_GE(close, episodes - 1) << close << " of " << episodes << " within 300 ms";
}

}  // namespace
}  // namespace spikefly::scenarios
