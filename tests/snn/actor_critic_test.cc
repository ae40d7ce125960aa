// The gridworld actor-critic: every term of its update is the exact
// gradient of the objective it claims to follow, checked against central
// finite differences (tight in the double build), and the silent-neuron
// stand-ins are the authors' (docs/design.md §2).
#include "snn/actor_critic.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <random>
#include <span>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>

#include "snn/gradients.h"

namespace spikefly::snn {
namespace {

constexpr int kInputs = 6;
constexpr int kActions = 4;
constexpr int kDriven = 2;
constexpr bool kDouble = std::is_same_v<Scalar, double>;

struct Fixture {
  LifParams lif;
  ActorCriticParams p;
  std::array<std::uint8_t, kActions> allowed{1, 1, 0, 1};
  Fixture() {
    lif.tau_v_ms = 500;
    p.n_critic = 3;
    p.alpha = 0.7;
    p.beta = 0.3;
    p.policy_temperature_ms = 40;
    p.value_one_ms = 100;
  }
  // Weights under which every neuron fires late in the window, from input kDriven.
  Weights Weights0() const {
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> critic(0.2, 0.25), actor(0.21, 0.26);
    Weights w = Weights::Zero(p.n_critic + kActions, kInputs);
    for (int r = 0; r < w.rows(); ++r)
      for (int c = 0; c < w.cols(); ++c) w(r, c) = static_cast<Scalar>(r < p.n_critic ? critic(rng) : actor(rng));
    return w;
  }
};

struct Run {
  NetworkState st;
  Decision d;
};

Run DecideWith(const Fixture& f, const ActorCriticParams& p, const Weights& w) {
  ActorCritic ac(f.lif, p, kInputs, kActions);
  ac.SetWeights(w);
  Run r{ac.MakeState(), ac.MakeDecision()};
  const int input[1] = {kDriven};
  ac.Decide(r.st, input, f.allowed, r.d);
  return r;
}

// Compares the update with central differences of `objective(decision)` over
// every weight from the driven input (the others get no update), skipping
// perturbations that move a spike to another grid step. Returns the entries
// compared with a nonzero gradient.
template <class Objective>
int CheckUpdate(const Fixture& f, const ActorCriticParams& p, const std::vector<Weights>& update, Objective objective) {
  const Weights w0 = f.Weights0();
  const Run base = DecideWith(f, p, w0);
  // Late in the window t*(w) is steep (~10^3 ms per unit weight): in float
  // a step small enough to stay on one grid step leaves ~1e-3 noise.
  const double eps = kDouble ? 1e-6 : 1e-4;
  const double rel = kDouble ? 1e-5 : 1e-1, abs = kDouble ? 1e-9 : 1e-3;
  int nonzero = 0;
  for (int r = 0; r < w0.rows(); ++r) {
    for (int c = 0; c < w0.cols(); ++c) {
      if (c != kDriven) {
        EXPECT_EQ(update[0](r, c), Scalar{0}) << "(" << r << "," << c << ")";
        continue;
      }
      if (r >= p.n_critic && !f.allowed[static_cast<std::size_t>(r - p.n_critic)]) continue;
      Weights plus = w0, minus = w0;
      plus(r, c) += static_cast<Scalar>(eps);
      minus(r, c) -= static_cast<Scalar>(eps);
      const Run rp = DecideWith(f, p, plus), rm = DecideWith(f, p, minus);
      if (rp.st.layers[0].first_step != base.st.layers[0].first_step ||
          rm.st.layers[0].first_step != base.st.layers[0].first_step)
        continue;
      const double fd = (objective(rp.d) - objective(rm.d)) / static_cast<double>(plus(r, c) - minus(r, c));
      const auto an = static_cast<double>(update[0](r, c));
      EXPECT_NEAR(an, fd, abs + rel * std::abs(fd)) << "(" << r << "," << c << ")";
      nonzero += std::abs(fd) > 1e-9 ? 1 : 0;
    }
  }
  return nonzero;
}


// The update for a decision of the fixture with these parameters.
std::vector<Weights> UpdateOf(const Fixture& f, const ActorCriticParams& p, std::span<const double> deltas, int action,
                              std::span<const double> action_deltas = {}) {
  ActorCritic ac(f.lif, p, kInputs, kActions);
  ac.SetWeights(f.Weights0());
  Run r{ac.MakeState(), ac.MakeDecision()};
  const int input[1] = {kDriven};
  ac.Decide(r.st, input, f.allowed, r.d);
  for (int o = 0; o < p.n_critic + kActions; ++o) {
    if (o >= p.n_critic && !f.allowed[static_cast<std::size_t>(o - p.n_critic)]) continue;
    EXPECT_GT(r.d.first_ms[static_cast<std::size_t>(o)], p.value_one_ms) << "output " << o << " must fire, unclipped";
  }
  std::vector<Weights> update = ZeroGradients(ac.network());
  ac.AccumulateUpdate(r.st, r.d, f.allowed, action, deltas, update, action_deltas);
  return update;
}

TEST(ActorCriticTest, CriticStepIsTheGradientOfEachNeuronsValue) {
  Fixture f;
  ActorCriticParams p = f.p;
  p.beta = 0;
  const std::vector<double> deltas = {0.3, -0.5, 0.8};
  const auto update = UpdateOf(f, p, deltas, 0);
  const int n = CheckUpdate(f, p, update, [&](const Decision& d) {
    double j = 0;
    for (int c = 0; c < p.n_critic; ++c) j += p.alpha * deltas[static_cast<std::size_t>(c)] * d.values[static_cast<std::size_t>(c)];
    return j;
  });
  EXPECT_GE(n, kDouble ? p.n_critic : p.n_critic - 1);  // float: one may change grid step
}

TEST(ActorCriticTest, SampledActorStepIsTheGradientOfLogPolicy) {
  Fixture f;
  ActorCriticParams p = f.p;
  p.alpha = 0;
  const std::vector<double> deltas = {0.2, 0.5, 0.5};  // the actor follows their mean, 0.4
  const int action = 1;
  const auto update = UpdateOf(f, p, deltas, action);
  const int n = CheckUpdate(f, p, update, [&](const Decision& d) {
    return p.beta * 0.4 * std::log(d.policy[static_cast<std::size_t>(action)]);
  });
  EXPECT_EQ(n, 3);  // the three allowed actors
}

TEST(ActorCriticTest, EntropyAndUniformPriorStepsAreTheirGradients) {
  Fixture f;
  ActorCriticParams p = f.p;
  p.alpha = 0;
  p.entropy_bonus = 0.2;
  p.uniform_prior = 0.1;
  const std::vector<double> deltas = {0.0, 0.0, 0.0};
  const auto update = UpdateOf(f, p, deltas, 0);
  const int n = CheckUpdate(f, p, update, [&](const Decision& d) {
    double h = 0, prior = 0;
    for (int a = 0; a < kActions; ++a) {
      const double pa = d.policy[static_cast<std::size_t>(a)];
      if (!f.allowed[static_cast<std::size_t>(a)]) continue;
      h -= pa * std::log(pa);
      prior += std::log(pa) / 3.0;
    }
    return p.beta * (p.entropy_bonus * h + p.uniform_prior * prior);
  });
  EXPECT_EQ(n, 3);
}

TEST(ActorCriticTest, ExpectedActorStepIsTheGradientOfTheExpectedTdError) {
  Fixture f;
  ActorCriticParams p = f.p;
  p.alpha = 0;
  const std::vector<double> deltas = {0.0, 0.0, 0.0};
  const std::vector<double> action_deltas = {0.5, -0.2, 0.0, 0.1};
  const auto update = UpdateOf(f, p, deltas, 0, action_deltas);
  const int n = CheckUpdate(f, p, update, [&](const Decision& d) {
    double j = 0;
    for (int a = 0; a < kActions; ++a) j += d.policy[static_cast<std::size_t>(a)] * action_deltas[static_cast<std::size_t>(a)];
    return p.beta * j;
  });
  EXPECT_EQ(n, 3);
}

// The authors' rules: a silent critic neuron moves by alpha * delta_c * 2.5,
// signed by its own TD error; with every allowed actor silent only the
// chosen move's neuron moves, by beta * delta.
TEST(ActorCriticTest, SilentNeuronsTakeTheAuthorsStandIns) {
  Fixture f;
  ActorCritic ac(f.lif, f.p, kInputs, kActions);
  ac.SetWeights(Weights::Constant(f.p.n_critic + kActions, kInputs, Scalar(0.12)));
  NetworkState st = ac.MakeState();
  Decision d = ac.MakeDecision();
  const int input[1] = {kDriven};
  ac.Decide(st, input, f.allowed, d);
  for (const double t : d.first_ms) ASSERT_LT(t, 0.0);
  EXPECT_DOUBLE_EQ(d.policy[0], 1.0 / 3);
  EXPECT_EQ(d.policy[2], 0.0);
  const std::vector<double> deltas = {0.2, -0.1, 0.5};
  std::vector<Weights> update = ZeroGradients(ac.network());
  const int action = 3;
  ac.AccumulateUpdate(st, d, f.allowed, action, deltas, update);
  const double tol = kDouble ? 1e-12 : 1e-6;
  for (int c = 0; c < f.p.n_critic; ++c)
    EXPECT_NEAR(update[0](c, kDriven), f.p.alpha * deltas[static_cast<std::size_t>(c)] * 2.5, tol);
  for (int a = 0; a < kActions; ++a)
    EXPECT_NEAR(update[0](f.p.n_critic + a, kDriven), a == action ? f.p.beta * (0.6 / 3) : 0.0, tol) << a;
  update[0].col(kDriven).setZero();
  EXPECT_EQ(update[0].norm(), Scalar{0});  // nothing from inputs that were not driven
}

TEST(ActorCriticTest, TdErrorsArePerCriticNeuronOrTheMeans) {
  Fixture f;
  ActorCritic ac(f.lif, f.p, kInputs, kActions);
  Decision d = ac.MakeDecision(), next = ac.MakeDecision();
  d.values = {0.5, 0.6, 0.7};
  d.value = 0.6;
  next.values = {0.8, 0.9, 1.0};
  next.value = 0.9;
  std::vector<double> deltas(3);
  ac.TdErrors(d, 0.0, &next, deltas);
  EXPECT_DOUBLE_EQ(deltas[0], 0.9 * 0.8 - 0.5);
  EXPECT_DOUBLE_EQ(deltas[2], 0.9 * 1.0 - 0.7);
  ac.TdErrors(d, 1.0, nullptr, deltas);
  EXPECT_DOUBLE_EQ(deltas[1], 1.0 - 0.6);
  ActorCriticParams mean = f.p;
  mean.per_neuron_td = false;
  ActorCritic am(f.lif, mean, kInputs, kActions);
  am.TdErrors(d, 0.0, &next, deltas);
  for (const double x : deltas) EXPECT_DOUBLE_EQ(x, 0.9 * 0.9 - 0.6);
}

}  // namespace
}  // namespace spikefly::snn

namespace spikefly::snn {
namespace {

// Continuity, measured: one driven input (a gridworld state) and one output
// over the actor's weight range [actor_w_min, actor_w_max]. Late in the
// window the summed input ripples with the 22 ms input interval, so where the
// threshold meets a ripple's top t*(w) jumps: t* is piecewise continuous,
// not continuous (docs/design.md, "Continuity"). The scan records the largest
// jump between neighbouring weights 1e-5 apart and where jumps occur.
TEST(ContinuityTest, FirstSpikeTimeJumpsLateInTheWindowByAtMostTheDocumentedAmount) {
  const LifModel model(LifParams{});
  const ActorCriticParams p;
  Network net;
  net.layers.push_back(Weights::Zero(1, 1));
  NetworkState s = MakeNetworkState(model, net);
  s.input.driven[0] = 1;
  double last_t = -1.0, largest = 0.0, largest_at = 0.0, first_fire = -1.0, last_jump_at = 0.0, last_jump_t = 0.0;
  int jumps = 0;  // jumps of more than 2 ms (a smooth step of 1e-5 moves t* by < 0.1 ms)
  constexpr double kStep = 1e-5;
  for (double w = p.actor_w_min; w <= p.actor_w_max; w += kStep) {
    net.layers[0](0, 0) = static_cast<Scalar>(w);
    ResetWindow(s);
    RunWindow(model, net, s);
    if (s.layers[0].first_step[0] < 0) continue;
    const double t = s.layers[0].first_ms[0];
    if (first_fire < 0.0) first_fire = w;
    if (last_t >= 0.0 && last_t - t > 2.0) {
      ++jumps;
      last_jump_at = w;
      last_jump_t = t;
      if (last_t - t > largest) {
        largest = last_t - t;
        largest_at = w;
      }
    }
    last_t = t;
  }
  // The documented figures (docs/design.md): fires from w = 0.1898, 14
  // jumps of more than 2 ms, the largest 15.6 ms (at w = 0.19061, t* from
  // 555 to 539 ms), none above w = 0.237 (t* below 260 ms is smooth).
  EXPECT_NEAR(first_fire, 0.1898, 2e-4);
  EXPECT_GE(jumps, 10);
  EXPECT_GT(largest, 15.0);
  EXPECT_LE(largest, 16.5) << "at w = " << largest_at;
  EXPECT_LT(last_jump_at, 0.237);
  EXPECT_GT(last_jump_t, 260.0);
  RecordProperty("largest_jump_ms", std::to_string(largest));
  std::printf("largest jump %.3f ms at w = %.5f; %d jumps > 2 ms, the last at w = %.5f (to t* = %.1f ms); "
              "fires from w = %.5f\n", largest, largest_at, jumps, last_jump_at, last_jump_t, first_fire);
}

}  // namespace
}  // namespace spikefly::snn
