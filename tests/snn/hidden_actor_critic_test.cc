// The hidden-layer actor-critic: its TD update is the exact gradient of
//   L(W) = alpha * delta * V(W) + beta * delta * log pi(a | W)
// (delta held fixed) through the hidden layer, checked against central
// finite differences; the block structure holds; a window allocates nothing.
#include "snn/hidden_actor_critic.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <type_traits>

#include <gtest/gtest.h>

namespace spikefly::snn {
namespace {

struct Fixture {
  LifParams lif;
  HiddenActorCriticParams p;
  std::vector<std::int32_t> pixels = {0, 2, 3, 5, 7, 8, 10};
  Fixture() {
    lif.window_ms = 150;
    lif.tau_v_ms = 40;
    p.n_hidden = 5;
    p.alpha = 0.7;
    p.beta = 0.3;
    p.value_one_ms = 0;
    p.policy_temperature_ms = 6;
    p.recruit_hidden = 0;
    p.recruit_output = 0;
  }
  // Weights under which every neuron fires inside the window.
  std::vector<Weights> Weights0(std::mt19937_64& rng) const {
    std::uniform_real_distribution<double> in(0.2, 0.9), bias(0.5, 1.0), out(0.6, 1.0);
    Weights w0(2 * p.n_hidden, 12 + 1), w1(p.n_actions + 1, 2 * p.n_hidden);
    for (int r = 0; r < w0.rows(); ++r)
      for (int c = 0; c < w0.cols(); ++c) w0(r, c) = static_cast<Scalar>(c < 12 ? in(rng) : bias(rng));
    for (int r = 0; r < w1.rows(); ++r)
      for (int c = 0; c < w1.cols(); ++c) w1(r, c) = static_cast<Scalar>(out(rng));
    return {w0, w1};
  }
};

// Runs the window to its end; returns the decision.
HiddenDecision RunToEnd(const HiddenActorCritic& ac, HiddenWindow& w, std::span<const std::int32_t> pixels) {
  ac.Begin(w, pixels);
  ac.Finish(w);
  return ac.Readout(w);
}

// The imitation step's gradient into dense blocks, checked against the
// sparse form's bits (the same step into SparseColumns + a dense layer 1).
std::vector<Weights> ImitationStep(const HiddenActorCritic& ac, HiddenWindow& w, const HiddenDecision& d,
                                   int label, double weight, double temperature, double critic_delta) {
  const auto& layers = ac.network().layers;
  std::vector<Weights> grads = {Weights::Zero(layers[0].rows(), layers[0].cols()),
                                Weights::Zero(layers[1].rows(), layers[1].cols())};
  ac.AccumulateImitation(w, d, label, weight, temperature, critic_delta, grads);
  SparseColumns g0(static_cast<int>(layers[0].rows()), static_cast<int>(layers[0].cols()), 2);
  Weights g1 = Weights::Zero(layers[1].rows(), layers[1].cols());
  ac.AccumulateImitation(w, d, label, weight, temperature, critic_delta, g0, g1);
  const Weights g0_dense = g0.ToDense();
  EXPECT_EQ(std::memcmp(g0_dense.data(), grads[0].data(), sizeof(Scalar) * static_cast<std::size_t>(grads[0].size())), 0);
  EXPECT_EQ(std::memcmp(g1.data(), grads[1].data(), sizeof(Scalar) * static_cast<std::size_t>(g1.size())), 0);
  return grads;
}

// log softmax(-t / temperature)[label] over the actors' first-spike times.
double LogSoftmaxOfLabel(const HiddenDecision& x, int n_actions, int label, double temperature) {
  double t_min = 1e300, total = 0;
  for (int b = 0; b < n_actions; ++b) t_min = std::min(t_min, x.first_ms[static_cast<std::size_t>(b)]);
  for (int b = 0; b < n_actions; ++b) total += std::exp(-(x.first_ms[static_cast<std::size_t>(b)] - t_min) / temperature);
  return -(x.first_ms[static_cast<std::size_t>(label)] - t_min) / temperature - std::log(total);
}

// Checks `grads` (what the update accumulated for `objective` at ac's
// weights) against central finite differences, entry by entry; an entry
// whose perturbation moves a first-spike step is skipped (the objective is
// not smooth there). With zeros_stay_zero, a weight held at zero by the
// block structure must get no update. Both layers, both heads: most
// entries compared, many nonzero.
template <class Objective>
void ExpectCentralDifferences(const Fixture& f, const HiddenActorCritic& ac, const HiddenWindow& w,
                              const std::vector<Weights>& grads, Objective&& objective, bool zeros_stay_zero) {
  constexpr bool kDouble = std::is_same_v<Scalar, double>;
  const double eps = kDouble ? 1e-6 : 1e-3;
  const double rel = kDouble ? 1e-4 : 5e-2, abs = kDouble ? 1e-7 : 2e-3;
  int compared = 0, nonzero = 0;
  const std::vector<Weights> base = ac.network().layers;
  HiddenWindow wp = ac.MakeWindow(), wm = ac.MakeWindow();
  for (std::size_t l = 0; l < base.size(); ++l) {
    for (int r = 0; r < base[l].rows(); ++r) {
      for (int c = 0; c < base[l].cols(); ++c) {
        if (base[l](r, c) == Scalar{0}) {
          if (zeros_stay_zero) {
            EXPECT_EQ(grads[l](r, c), Scalar{0}) << "layer " << l << " (" << r << "," << c << ")";
          }
          continue;
        }
        std::vector<Weights> plus = base, minus = base;
        plus[l](r, c) += static_cast<Scalar>(eps);
        minus[l](r, c) -= static_cast<Scalar>(eps);
        HiddenActorCritic ap(f.lif, f.p, 12), am(f.lif, f.p, 12);
        ap.SetWeights(plus);
        am.SetWeights(minus);
        const HiddenDecision dp = RunToEnd(ap, wp, f.pixels), dm = RunToEnd(am, wm, f.pixels);
        bool same = true;
        for (std::size_t k = 0; k < 2; ++k)
          same = same && wp.net.layers[k].first_step == w.net.layers[k].first_step &&
                 wm.net.layers[k].first_step == w.net.layers[k].first_step;
        if (!same) continue;
        const double fd = (objective(dp) - objective(dm)) / (2 * eps);
        EXPECT_NEAR(static_cast<double>(grads[l](r, c)), fd, abs + rel * std::abs(fd))
            << "layer " << l << " (" << r << "," << c << ")";
        ++compared;
        nonzero += std::abs(fd) > 1e-6 ? 1 : 0;
      }
    }
  }
  EXPECT_GT(compared, 100);
  EXPECT_GT(nonzero, 50);
}

TEST(HiddenActorCriticTest, UpdateIsTheGradientOfValueAndLogPolicy) {
  Fixture f;
  std::mt19937_64 rng(7);
  HiddenActorCritic ac(f.lif, f.p, 12);
  ac.SetWeights(f.Weights0(rng));
  HiddenWindow w = ac.MakeWindow();
  const HiddenDecision d = RunToEnd(ac, w, f.pixels);
  ASSERT_EQ(w.net.layers[1].n_fired, f.p.n_actions + 1) << "every output must fire for the check";
  ASSERT_GT(w.net.layers[0].n_fired, 2 * f.p.n_hidden - 2);
  const int action = 1;
  const double delta = 0.8;
  std::vector<Weights> grads = {Weights::Zero(ac.network().layers[0].rows(), ac.network().layers[0].cols()),
                                Weights::Zero(ac.network().layers[1].rows(), ac.network().layers[1].cols())};
  std::vector<std::uint8_t> touched(static_cast<std::size_t>(ac.n_inputs()), 0);
  ac.AccumulateUpdate(w, d, action, delta, grads, touched);

  auto objective = [&](const HiddenDecision& x) {
    return f.p.alpha * delta * x.value + f.p.beta * delta * std::log(x.policy[static_cast<std::size_t>(action)]);
  };
  ExpectCentralDifferences(f, ac, w, grads, objective, /*zeros_stay_zero=*/true);
  // Touched columns: the driven pixels and the bias.
  for (const std::int32_t j : f.pixels) EXPECT_EQ(touched[static_cast<std::size_t>(j)], 1);
  EXPECT_EQ(touched[12], 1);
  EXPECT_EQ(touched[1], 0);
}

// The other terms: the entropy bonus (beta * entropy_bonus * H), the
// latency push (-latency_weight * sum_b t_b while late) and the critic's
// stand-in at the value clip. A critic spike before value_one_ms reads the
// clipped value_max; when delta < 0 it still moves, along the gradient of
// the decoding continued below value_one_ms by its tangent,
//   V_ext(t) = value_max - (value_max - value_min) (t - value_one_ms) / tau_v.
TEST(HiddenActorCriticTest, EntropyLatencyAndValueClipStandInAreTheirGradients) {
  Fixture f;
  f.p.entropy_bonus = 0.3;
  f.p.latency_weight = 0.01;
  f.p.latency_target_ms = 0;            // every decision is late
  f.p.value_one_ms = f.lif.window_ms;   // every critic spike is clipped
  std::mt19937_64 rng(7);
  HiddenActorCritic ac(f.lif, f.p, 12);
  ac.SetWeights(f.Weights0(rng));
  HiddenWindow w = ac.MakeWindow();
  const HiddenDecision d = RunToEnd(ac, w, f.pixels);
  ASSERT_EQ(w.net.layers[1].n_fired, f.p.n_actions + 1);
  ASSERT_DOUBLE_EQ(d.value, f.p.value_max);
  const int action = 2;
  const double delta = -0.6;  // the value must fall: the stand-in applies
  std::vector<Weights> grads = {Weights::Zero(ac.network().layers[0].rows(), ac.network().layers[0].cols()),
                                Weights::Zero(ac.network().layers[1].rows(), ac.network().layers[1].cols())};
  std::vector<std::uint8_t> touched(static_cast<std::size_t>(ac.n_inputs()), 0);
  ac.AccumulateUpdate(w, d, action, delta, grads, touched);

  const double tau_v = f.lif.tau_v_ms;
  auto objective = [&](const HiddenDecision& x) {
    const double t_c = x.first_ms[static_cast<std::size_t>(f.p.n_actions)];
    const double v_ext = f.p.value_max - (f.p.value_max - f.p.value_min) * (t_c - f.p.value_one_ms) / tau_v;
    double h = 0, t_sum = 0;
    for (int b = 0; b < f.p.n_actions; ++b) {
      const double pb = x.policy[static_cast<std::size_t>(b)];
      if (pb > 0) h -= pb * std::log(pb);
      t_sum += x.first_ms[static_cast<std::size_t>(b)];
    }
    return f.p.alpha * delta * v_ext + f.p.beta * delta * std::log(x.policy[static_cast<std::size_t>(action)]) +
           f.p.beta * f.p.entropy_bonus * h - f.p.latency_weight * t_sum;
  };
  ExpectCentralDifferences(f, ac, w, grads, objective, /*zeros_stay_zero=*/false);
}

// The imitation step (AccumulateImitation) is the gradient of
//   alpha * critic_delta * V + weight * log softmax(-t / T)[label]
// over the actors that fired, checked against central finite differences;
// the sparse form has the dense bits; a silent label gets the push alone.
TEST(HiddenActorCriticTest, ImitationStepIsTheGradientOfTheLabelsLogSoftmax) {
  Fixture f;
  std::mt19937_64 rng(7);
  HiddenActorCritic ac(f.lif, f.p, 12);
  ac.SetWeights(f.Weights0(rng));
  HiddenWindow w = ac.MakeWindow();
  const HiddenDecision d = RunToEnd(ac, w, f.pixels);
  ASSERT_EQ(w.net.layers[1].n_fired, f.p.n_actions + 1) << "every output must fire for the check";
  const int label = d.action == 0 ? 1 : 0;
  const double weight = 0.4, temperature = 3.0, critic_delta = 0.5;
  ASSERT_NE(d.action, label) << "the label is not already first: both directions of the step are exercised";
  const auto& layers = ac.network().layers;
  const std::vector<Weights> grads = ImitationStep(ac, w, d, label, weight, temperature, critic_delta);
  auto objective = [&](const HiddenDecision& x) {
    return f.p.alpha * critic_delta * x.value + weight * LogSoftmaxOfLabel(x, f.p.n_actions, label, temperature);
  };
  ExpectCentralDifferences(f, ac, w, grads, objective, /*zeros_stay_zero=*/true);

  // A silent label: no spike-time gradient, its weights from the fired actor
  // hidden neurons pushed up by imitation_silent_push * weight, nothing else.
  HiddenDecision silent = d;
  silent.first_ms[static_cast<std::size_t>(label)] = -1.0;
  HiddenActorCriticParams q = f.p;
  q.imitation_silent_push = 0.25;
  q.alpha = 0.0;
  HiddenActorCritic aq(f.lif, q, 12);
  aq.SetWeights(layers);
  HiddenWindow wq = aq.MakeWindow();
  RunToEnd(aq, wq, f.pixels);
  std::vector<Weights> gs = {Weights::Zero(layers[0].rows(), layers[0].cols()),
                             Weights::Zero(layers[1].rows(), layers[1].cols())};
  aq.AccumulateImitation(wq, silent, label, weight, temperature, critic_delta, gs);
  EXPECT_EQ(gs[0].cwiseAbs().sum(), Scalar{0});
  int pushed = 0;
  for (int r = 0; r < gs[1].rows(); ++r)
    for (int c = 0; c < gs[1].cols(); ++c) {
      const bool fired = wq.net.layers[0].first_step[static_cast<std::size_t>(c)] >= 0;
      const Scalar want = r == label && c < q.n_hidden && fired ? static_cast<Scalar>(0.25 * weight) : Scalar{0};
      EXPECT_EQ(gs[1](r, c), want) << "(" << r << "," << c << ")";
      pushed += want != Scalar{0};
    }
  EXPECT_GT(pushed, 0);
}

// The imitation step's latency push (imitation_latency_weight, while the
// decision is later than latency_target_ms) is the gradient of
//   - imitation_latency_weight * weight * sum of the fired actors' times
// added to the objective above; sparse = dense bits; off (0) and a decision
// earlier than the target leave the step's bits as they were.
TEST(HiddenActorCriticTest, ImitationLatencyPushIsItsGradient) {
  Fixture f;
  f.p.imitation_latency_weight = 0.7;
  f.p.latency_target_ms = 0;  // every decision is late
  std::mt19937_64 rng(7);
  HiddenActorCritic ac(f.lif, f.p, 12);
  ac.SetWeights(f.Weights0(rng));
  HiddenWindow w = ac.MakeWindow();
  const HiddenDecision d = RunToEnd(ac, w, f.pixels);
  ASSERT_EQ(w.net.layers[1].n_fired, f.p.n_actions + 1) << "every output must fire for the check";
  const int label = d.action == 0 ? 1 : 0;
  const double weight = 0.4, temperature = 3.0, critic_delta = 0.5;
  const auto& layers = ac.network().layers;
  auto zeros = [&] {
    return std::vector<Weights>{Weights::Zero(layers[0].rows(), layers[0].cols()),
                                Weights::Zero(layers[1].rows(), layers[1].cols())};
  };
  const std::vector<Weights> grads = ImitationStep(ac, w, d, label, weight, temperature, critic_delta);
  auto objective = [&](const HiddenDecision& x) {
    double t_sum = 0;
    for (int b = 0; b < f.p.n_actions; ++b) t_sum += x.first_ms[static_cast<std::size_t>(b)];
    return f.p.alpha * critic_delta * x.value + weight * LogSoftmaxOfLabel(x, f.p.n_actions, label, temperature) -
           f.p.imitation_latency_weight * weight * t_sum;
  };
  ExpectCentralDifferences(f, ac, w, grads, objective, /*zeros_stay_zero=*/true);

  // Off, or a decision at or before the target: the step without the push, bit for bit.
  HiddenActorCriticParams off = f.p, early = f.p;
  off.imitation_latency_weight = 0;
  early.latency_target_ms = d.first_ms[static_cast<std::size_t>(d.action)] + 1.0;
  std::vector<Weights> g_off = zeros(), g_early = zeros();
  HiddenActorCritic a_off(f.lif, off, 12), a_early(f.lif, early, 12);
  a_off.SetWeights(layers);
  a_early.SetWeights(layers);
  HiddenWindow w_off = a_off.MakeWindow(), w_early = a_early.MakeWindow();
  const HiddenDecision d_off = RunToEnd(a_off, w_off, f.pixels), d_early = RunToEnd(a_early, w_early, f.pixels);
  a_off.AccumulateImitation(w_off, d_off, label, weight, temperature, critic_delta, g_off);
  a_early.AccumulateImitation(w_early, d_early, label, weight, temperature, critic_delta, g_early);
  for (std::size_t l = 0; l < 2; ++l) {
    EXPECT_EQ(std::memcmp(g_off[l].data(), g_early[l].data(), sizeof(Scalar) * static_cast<std::size_t>(g_off[l].size())), 0);
    EXPECT_GT((g_off[l] - grads[l]).cwiseAbs().sum(), Scalar{0}) << "the push changes layer " << l;
  }
}

// The sparse first-layer gradient (only the written columns stored) holds
// the dense gradient's bits, summed over windows with different pixels, and
// the sparse update gives the dense update's weights bit for bit.
TEST(HiddenActorCriticTest, SparseUpdateHasTheDenseBits) {
  LifParams lif;
  lif.window_ms = 60;
  HiddenActorCriticParams p;
  p.n_hidden = 32;
  const int n_pixels = 400;
  HiddenActorCritic ac(lif, p, n_pixels), dense_ac(lif, p, n_pixels);
  std::mt19937_64 rng(11);
  ac.InitWeights(rng);
  dense_ac.SetWeights(ac.network().layers);
  const auto& layers = ac.network().layers;
  std::vector<Weights> grads = {Weights::Zero(layers[0].rows(), layers[0].cols()),
                                Weights::Zero(layers[1].rows(), layers[1].cols())};
  std::vector<std::uint8_t> touched(static_cast<std::size_t>(ac.n_inputs()), 0);
  SparseColumns g0(static_cast<int>(layers[0].rows()), static_cast<int>(layers[0].cols()), 4);
  Weights g1 = Weights::Zero(layers[1].rows(), layers[1].cols());
  HiddenWindow w = ac.MakeWindow();
  HiddenDecision d = ac.MakeDecision();
  std::vector<std::int32_t> pixels;
  for (int window = 0; window < 12; ++window) {
    pixels.clear();
    for (int k = 0; k < 30 + 3 * window; ++k) pixels.push_back(static_cast<std::int32_t>(rng() % n_pixels));
    ac.Begin(w, pixels);
    ac.Decide(w);
    ac.Finish(w);
    ac.Readout(w, d);
    const double delta = window % 2 ? 0.4 : -0.3;
    ac.AccumulateUpdate(w, d, window % 3, delta, grads, touched);
    ac.AccumulateUpdate(w, d, window % 3, delta, g0, g1);
  }
  ASSERT_GT(g0.n_touched(), 100);
  EXPECT_GT(g0.capacity(), 4);  // grew
  const Weights sparse_dense = g0.ToDense();
  EXPECT_EQ(std::memcmp(sparse_dense.data(), grads[0].data(), sizeof(Scalar) * static_cast<std::size_t>(grads[0].size())), 0);
  EXPECT_EQ(std::memcmp(g1.data(), grads[1].data(), sizeof(Scalar) * static_cast<std::size_t>(g1.size())), 0);
  // Every stored column was marked by the dense call (which may mark more: inputs it wrote zeros to).
  for (const std::int32_t c : g0.touched()) EXPECT_TRUE(touched[static_cast<std::size_t>(c)]) << c;
  EXPECT_GT(grads[0].cwiseAbs().sum(), Scalar{0});
  ac.ApplyUpdate(g0, g1, 0.7);
  dense_ac.ApplyUpdate(grads, 0.7, touched);
  for (std::size_t l = 0; l < 2; ++l)
    EXPECT_EQ(std::memcmp(ac.network().layers[l].data(), dense_ac.network().layers[l].data(),
                          sizeof(Scalar) * static_cast<std::size_t>(layers[l].size())),
              0)
        << "layer " << l;
  // Cleared: zero, no column stored, the storage kept.
  const int capacity = g0.capacity();
  g0.Clear();
  EXPECT_EQ(g0.n_touched(), 0);
  EXPECT_EQ(g0.capacity(), capacity);
  EXPECT_EQ(g0.find(pixels[0]), nullptr);
  EXPECT_EQ(g0.SquaredNorm(), 0.0);
}

TEST(HiddenActorCriticTest, FirstActorDecidesAndBlocksHold) {
  Fixture f;
  std::mt19937_64 rng(3);
  HiddenActorCritic ac(f.lif, f.p, 12);
  ac.SetWeights(f.Weights0(rng));
  const Weights& w1 = ac.network().layers[1];
  EXPECT_EQ(w1.topRightCorner(f.p.n_actions, f.p.n_hidden).norm(), Scalar{0});
  EXPECT_EQ(w1.bottomLeftCorner(1, f.p.n_hidden).norm(), Scalar{0});
  HiddenWindow w = ac.MakeWindow();
  ac.Begin(w, f.pixels);
  int decided_at = -1;
  while (!ac.ended(w)) {
    const int step = ac.Step(w);
    if (ac.FirstActor(w) >= 0) {
      decided_at = step;
      break;
    }
  }
  ASSERT_GE(decided_at, 2);  // two layers: an output needs at least two steps
  const HiddenDecision early = ac.Readout(w);
  EXPECT_EQ(early.decision_step, decided_at);
  ac.Finish(w);
  const HiddenDecision full = ac.Readout(w);
  EXPECT_EQ(full.action, early.action);  // running on does not change the decision
  double total = 0;
  for (const double p : full.policy) total += p;
  EXPECT_NEAR(total, 1.0, 1e-12);
}

TEST(HiddenActorCriticTest, RejectsBadParametersNamingTheField) {
  HiddenActorCriticParams p;
  p.n_hidden = 0;
  try {
    Validate(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("n_hidden: ", 0), 0u) << e.what();
  }
  p = {};
  p.value_max = p.value_min;
  EXPECT_THROW(Validate(p), std::invalid_argument);
  p = {};
  p.imitation_silent_push = -0.1;
  try {
    Validate(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("imitation_silent_push: ", 0), 0u) << e.what();
  }
  p = {};
  p.imitation_latency_weight = -0.1;
  try {
    Validate(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("imitation_latency_weight: ", 0), 0u) << e.what();
  }
}

}  // namespace
}  // namespace spikefly::snn
