// The event-driven window solver against the stepped reference on
// randomized windows: same grid steps of every first spike, interpolated
// times within 1e-9 ms and gradients within 1e-9 relative in the double
// build (float: to its rounding), for 1, 2 and 3 layers, with a bias input
// and with inputs that switch on and off mid-window.
#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include <gtest/gtest.h>

#include "snn/gradients.h"
#include "snn/hidden_actor_critic.h"
#include "snn/kernels.h"
#include "snn/network.h"
#include "tests/snn/test_util.h"

namespace spikefly::snn {
namespace {

constexpr bool kDouble = std::is_same_v<Scalar, double>;
// Interpolated times and relative gradient error allowed between the solvers.
constexpr double kTimeTol = kDouble ? 1e-9 : 2e-3;
constexpr double kGradTol = kDouble ? 1e-9 : 2e-2;

// An input switched on or off before step `step`.
struct Switch {
  int step;
  int input;
  bool on;
};

// Simulates a window with the switches applied, stepping or event-driven
// (one AdvanceWindow per stretch between switches).
NetworkState Run(const LifModel& model, const Network& net, const std::vector<int>& driven,
                 const std::vector<Switch>& switches, WindowSolver solver, const WindowStop& stop) {
  NetworkState s = MakeNetworkState(model, net);
  for (int i : driven) s.input.driven[static_cast<std::size_t>(i)] = 1;
  ResetWindow(s);
  std::size_t next = 0;
  const int last = model.window_steps() - 1;
  while (s.step < last && !StopHolds(s, stop)) {
    while (next < switches.size() && switches[next].step <= s.step + 1) {
      SetDriven(model, s.input, switches[next].input, switches[next].on, s.step + 1);
      ++next;
    }
    const int until = next < switches.size() ? switches[next].step - 1 : last;
    if (until <= s.step) continue;
    AdvanceWindow(model, net, s, until, stop, solver);
  }
  return s;
}


// Checks that two states are the same window; returns the spikes compared.
int ExpectSameWindow(const NetworkState& ev, const NetworkState& st, const std::string& what) {
  EXPECT_EQ(ev.step, st.step) << what;
  EXPECT_EQ(ev.input.spikes.size(), st.input.spikes.size()) << what;
  for (std::size_t k = 0; k < std::min(ev.input.spikes.size(), st.input.spikes.size()); ++k) {
    EXPECT_EQ(ev.input.spikes[k].neuron, st.input.spikes[k].neuron) << what;
    EXPECT_EQ(ev.input.spikes[k].step, st.input.spikes[k].step) << what;
  }
  EXPECT_LT((ev.input.v - st.input.v).lpNorm<Eigen::Infinity>(), 1e-9) << what;
  int compared = 0;
  for (std::size_t l = 0; l < st.layers.size(); ++l) {
    const LayerState& a = ev.layers[l];
    const LayerState& b = st.layers[l];
    EXPECT_EQ(a.first_step, b.first_step) << what << " layer " << l;
    EXPECT_EQ(a.n_fired, b.n_fired) << what << " layer " << l;
    if (a.spikes.size() != b.spikes.size()) continue;
    for (std::size_t k = 0; k < a.spikes.size(); ++k) {
      EXPECT_EQ(a.spikes[k].neuron, b.spikes[k].neuron) << what << " layer " << l << " spike " << k;
      EXPECT_EQ(a.spikes[k].step, b.spikes[k].step) << what << " layer " << l << " spike " << k;
      EXPECT_NEAR(a.spikes[k].time_ms, b.spikes[k].time_ms, kTimeTol) << what << " layer " << l << " spike " << k;
      ++compared;
    }
    const double scale = 1.0 + static_cast<double>(b.u0.cwiseAbs().maxCoeff());
    const double trace_tol = (kDouble ? 1e-11 : 1e-4) * scale;
    EXPECT_LT(static_cast<double>((a.u0 - b.u0).lpNorm<Eigen::Infinity>()), trace_tol) << what << " layer " << l;
    EXPECT_LT(static_cast<double>((a.u1 - b.u1).lpNorm<Eigen::Infinity>()), trace_tol) << what << " layer " << l;
    EXPECT_LT(static_cast<double>((a.v - b.v).lpNorm<Eigen::Infinity>()), trace_tol) << what << " layer " << l;
  }
  return compared;
}

// Gradients of a random weighting of the output times, both solvers.
void ExpectSameGradients(const LifModel& model, const Network& net, NetworkState& ev, NetworkState& st,
                         std::mt19937_64& rng, const std::string& what) {
  Eigen::VectorXd c(net.n_outputs());
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int o = 0; o < c.size(); ++o) c[o] = u(rng);
  std::vector<Weights> ga = ZeroGradients(net), gb = ZeroGradients(net);
  AccumulateSpikeTimeGradient(model, net, ev, c, ga);
  AccumulateSpikeTimeGradient(model, net, st, c, gb);
  for (std::size_t l = 0; l < net.layers.size(); ++l) {
    const double norm = static_cast<double>(gb[l].cwiseAbs().maxCoeff());
    for (Eigen::Index r = 0; r < gb[l].rows(); ++r)
      for (Eigen::Index k = 0; k < gb[l].cols(); ++k) {
        const auto a = static_cast<double>(ga[l](r, k)), b = static_cast<double>(gb[l](r, k));
        // Relative to the entry, or to the layer's largest for tiny entries.
        EXPECT_LT(std::abs(a - b), kGradTol * std::max(std::abs(b), 1e-3 * norm) + 1e-300)
            << what << " layer " << l << " dW(" << r << "," << k << ")";
      }
  }
}

struct Shape {
  std::vector<int> sizes;  // inputs, then each layer's neurons
};

Network RandomNetwork(std::mt19937_64& rng, const Shape& shape, double w_lo, double w_hi) {
  Network net;
  for (std::size_t l = 1; l < shape.sizes.size(); ++l) {
    // Deeper layers get fewer, stronger inputs, so that they fire.
    const double boost = l == 1 ? 1.0 : 8.0 / std::sqrt(static_cast<double>(shape.sizes[l - 1]));
    net.layers.push_back(testing::RandomWeights(rng, shape.sizes[l], shape.sizes[l - 1], w_lo * boost, w_hi * boost));
  }
  return net;
}

// Randomized windows of a network shape: some inputs driven from the start
// (input 0 always: a bias), some switched on and off mid-window.
void CompareSolvers(const Shape& shape, int trials, std::uint64_t seed, double w_lo, double w_hi) {
  LifParams lp;
  lp.window_ms = 200;
  const LifModel model(lp);
  std::mt19937_64 rng(seed);
  const int n_in = shape.sizes.front();
  int spikes = 0, fired_out = 0;
  for (int trial = 0; trial < trials; ++trial) {
    const Network net = RandomNetwork(rng, shape, w_lo, w_hi);
    std::vector<int> driven{0};
    for (int i = 1; i < n_in; ++i)
      if (rng() % 3 == 0) driven.push_back(i);
    std::vector<Switch> switches;
    if (trial % 2 == 1) {
      std::uniform_int_distribution<int> step(1, 120), input(1, n_in - 1);
      for (int k = 0; k < 4; ++k) switches.push_back({step(rng), input(rng), rng() % 3 != 0});
      std::sort(switches.begin(), switches.end(), [](const Switch& a, const Switch& b) { return a.step < b.step; });
    }
    WindowStop stops[3];
    stops[1].all_outputs = false;
    stops[2].all_outputs = false;
    stops[2].any_of_first = 1;
    for (int k = 0; k < 3; ++k) {
      const std::string what = "trial " + std::to_string(trial) + " stop " + std::to_string(k);
      NetworkState ev = Run(model, net, driven, switches, WindowSolver::kEventDriven, stops[k]);
      NetworkState st = Run(model, net, driven, switches, WindowSolver::kStepped, stops[k]);
      spikes += ExpectSameWindow(ev, st, what);
      fired_out += st.layers.back().n_fired;
      ExpectSameGradients(model, net, ev, st, rng, what);
      // Both continue identically by stepping.
      for (int n = 0; n < 5 && st.step + 1 < model.window_steps(); ++n) {
        StepNetwork(model, net, ev);
        StepNetwork(model, net, st);
      }
      ExpectSameWindow(ev, st, what + " continued");
    }
  }
  EXPECT_GT(spikes, trials * 5);
  EXPECT_GT(fired_out, trials);
}

TEST(EventWindowTest, OneLayerMatchesStepping) { CompareSolvers({{12, 8}}, 24, 101, -0.05, 0.35); }

TEST(EventWindowTest, TwoLayersMatchStepping) { CompareSolvers({{16, 24, 4}}, 24, 102, -0.05, 0.3); }

TEST(EventWindowTest, ThreeLayersMatchStepping) { CompareSolvers({{16, 24, 12, 3}}, 16, 103, -0.05, 0.3); }

TEST(EventWindowTest, NegativeAndStrongWeightsMatchStepping) {
  // Mixed signs: traces of either sign, potentials that dip and recover.
  CompareSolvers({{10, 20, 4}}, 20, 104, -0.6, 1.0);
}

// The synchronous start's crossing search (a binary search over a register
// table for stretches of at most 31 steps where the CPU has AVX-512, a count
// up to 64, a bisection beyond) and its counting sort, on a wide first layer
// (a count of neurons that is not a multiple of 16 or 4) whose summed
// weights cross at every step of the stretch, some never, some negative:
// every first step, time and the spike order as stepping gives them.
TEST(EventWindowTest, SynchronousStartCrossingsMatchSteppingOnEveryStretch) {
  LifParams lp;
  lp.window_ms = 200;
  const LifModel model(lp);
  std::mt19937_64 rng(105);
  Network net;
  const int n_in = 6, n_hidden = 203;
  net.layers.push_back(testing::RandomWeights(rng, n_hidden, n_in, -0.3, 1.2));
  // Rows scaled from 0.3x to 8x: crossings from the first steps to never.
  for (int i = 0; i < n_hidden; ++i)
    net.layers[0].row(i) *= static_cast<Scalar>(0.3 * std::pow(8.0 / 0.3, static_cast<double>(i) / n_hidden));
  net.layers.push_back(testing::RandomWeights(rng, 4, n_hidden, 0.0, 0.02));
  int compared = 0;
  for (const int last : {1, 7, 31, 32, 64, 65, 150}) {
    for (const bool two_layers : {false, true}) {
      Network n = net;
      if (!two_layers) n.layers.pop_back();
      WindowStop stop;
      stop.all_outputs = false;
      NetworkState ev = MakeNetworkState(model, n), st = MakeNetworkState(model, n);
      for (NetworkState* s : {&ev, &st}) {
        for (int i = 0; i < n_in; ++i) s->input.driven[static_cast<std::size_t>(i)] = 1;
        ResetWindow(*s);
      }
      AdvanceWindow(model, n, ev, last, stop, WindowSolver::kEventDriven);
      AdvanceWindow(model, n, st, last, stop, WindowSolver::kStepped);
      const std::string what = "last " + std::to_string(last) + (two_layers ? " two layers" : " one layer");
      compared += ExpectSameWindow(ev, st, what);
    }
  }
  EXPECT_GT(compared, 1500);
}

// The ball agent's network under both solvers: decisions, read-outs and TD
// updates agree.
TEST(EventWindowTest, HiddenActorCriticDecidesAndLearnsTheSameWithBothSolvers) {
  LifParams lif;
  lif.window_ms = 60;
  lif.tau_v_ms = 20;
  HiddenActorCriticParams p;
  p.n_hidden = 40;
  p.init_out_mean = 0.25;  // 40 hidden neurons must be able to drive an output
  HiddenActorCriticParams ps = p;
  ps.event_driven = 0;
  const int n_pixels = 300;
  HiddenActorCritic ev(lif, p, n_pixels), st(lif, ps, n_pixels);
  std::mt19937_64 rng(5);
  ev.InitWeights(rng);
  st.SetWeights(ev.network().layers);
  HiddenWindow we = ev.MakeWindow(), ws = st.MakeWindow();
  HiddenDecision de = ev.MakeDecision(), ds = st.MakeDecision();
  std::vector<Weights> ge = ZeroGradients(ev.network()), gs = ZeroGradients(st.network());
  std::vector<std::uint8_t> te(static_cast<std::size_t>(ev.n_inputs()), 0), ts = te;
  int decided = 0;
  for (int window = 0; window < 12; ++window) {
    std::vector<std::int32_t> pixels;
    std::uniform_int_distribution<int> pix(0, n_pixels - 1);
    for (int k = 0; k < 10 + 5 * window; ++k) pixels.push_back(pix(rng));
    ev.Begin(we, pixels);
    st.Begin(ws, pixels);
    const int step = ev.Decide(we);
    while (!st.ended(ws) && st.FirstActor(ws) < 0) st.Step(ws);
    EXPECT_EQ(step, ws.net.step) << window;
    EXPECT_EQ(ev.FirstActor(we), st.FirstActor(ws)) << window;
    decided += ev.FirstActor(we) >= 0;
    ev.Finish(we);
    st.Finish(ws);
    ev.Readout(we, de);
    st.Readout(ws, ds);
    EXPECT_EQ(de.action, ds.action);
    EXPECT_EQ(de.decision_step, ds.decision_step);
    EXPECT_EQ(de.hidden_fired, ds.hidden_fired);
    EXPECT_NEAR(de.value, ds.value, kDouble ? 1e-9 : 1e-4);
    for (std::size_t o = 0; o < de.first_ms.size(); ++o) EXPECT_NEAR(de.first_ms[o], ds.first_ms[o], kTimeTol);
    ev.AccumulateUpdate(we, de, window % 3, 0.3, ge, te);
    st.AccumulateUpdate(ws, ds, window % 3, 0.3, gs, ts);
  }
  EXPECT_GT(decided, 6);
  EXPECT_EQ(te, ts);
  for (std::size_t l = 0; l < ge.size(); ++l) {
    const double norm = static_cast<double>(gs[l].cwiseAbs().maxCoeff());
    ASSERT_GT(norm, 0.0);
    EXPECT_LT(static_cast<double>((ge[l] - gs[l]).cwiseAbs().maxCoeff()), (kDouble ? 1e-9 : 1e-3) * norm) << l;
  }
}

// A greedy window of the actor head alone (MakeWindow(true)) against the
// full window: the same action, decision step and actor spikes, bit for
// bit, in decisions taken before and after the event pixels switch off.
TEST(EventWindowTest, ActorOnlyWindowsDecideBitIdentically) {
  LifParams lif;
  lif.window_ms = 60;
  lif.tau_v_ms = 20;
  int late = 0, decided = 0;
  for (const double out_mean : {0.25, 0.08}) {
    HiddenActorCriticParams p;
    p.n_hidden = 40;
    p.init_out_mean = out_mean;  // weak outputs: some decisions after drive_ms
    const int n_pixels = 300;
    HiddenActorCritic ac(lif, p, n_pixels);
    std::mt19937_64 rng(11);
    ac.InitWeights(rng);
    HiddenWindow full = ac.MakeWindow(), actor = ac.MakeWindow(true);
    ASSERT_TRUE(actor.actor_only);
    HiddenDecision df = ac.MakeDecision(), da = ac.MakeDecision();
    for (int window = 0; window < 16; ++window) {
      std::vector<std::int32_t> pixels;
      std::uniform_int_distribution<int> pix(0, n_pixels - 1);
      for (int k = 0; k < 5 + 4 * window; ++k) pixels.push_back(pix(rng));
      ac.Begin(full, pixels);
      ac.Begin(actor, pixels);
      const int sf = ac.Decide(full), sa = ac.Decide(actor);
      EXPECT_EQ(sf, sa) << window;
      ac.Readout(full, df);
      ac.Readout(actor, da);
      EXPECT_EQ(df.action, da.action) << window;
      EXPECT_EQ(df.decision_step, da.decision_step) << window;
      EXPECT_EQ(df.policy, da.policy) << window;
      for (int a = 0; a < p.n_actions; ++a) EXPECT_EQ(df.first_ms[a], da.first_ms[a]) << window << " actor " << a;
      EXPECT_EQ(da.value, 0.0);
      const LayerState& hf = full.net.layers[0];
      const LayerState& ha = actor.net.layers[0];
      for (int i = 0; i < p.n_hidden; ++i) {
        EXPECT_EQ(hf.first_step[static_cast<std::size_t>(i)], ha.first_step[static_cast<std::size_t>(i)]) << i;
        if (ha.first_step[static_cast<std::size_t>(i)] >= 0) {
          EXPECT_EQ(hf.first_ms[i], ha.first_ms[i]) << i;
        }
      }
      decided += da.action >= 0;
      late += da.decision_step >= full.drive_steps || da.action < 0;
    }
    EXPECT_THROW(ac.Finish(actor), std::logic_error);
  }
  EXPECT_GT(decided, 16);
  EXPECT_GT(late, 2);
}

// The decision's first-layer pass (detail::DecisionCrossings): the fused
// AVX-512 pass (where this CPU has it) gives the bits of the search and the
// vectorised loop, on stretches of 1 to 31 steps and on 203 neurons whose
// summed weights cross from the first steps to never; the crossings are the
// synchronous start's (TrainCrossings: w * rmax > theta first at found).
TEST(EventWindowTest, DecisionCrossingsAreTheSameBitsOnEveryPath) {
  LifParams lp;
  const LifModel model(lp);
  std::mt19937_64 rng(17);
  // Weights that cross near a random step in [1, 40] (some never: negative).
  std::uniform_int_distribution<int> target(1, 40);
  std::uniform_real_distribution<double> jitter(0.97, 1.03);
  const double* rmax = model.train_response_max();
  const int m = 203;
  std::vector<Scalar> w(static_cast<std::size_t>(m));
  for (Scalar& x : w) x = static_cast<Scalar>(rng() % 10 == 0 ? -1.0 : lp.theta / rmax[target(rng)] * jitter(rng));
  for (const int n_hi : {1, 2, 7, 16, 31}) {
    std::vector<std::int32_t> found_a(208), found_b(208), entry_a(208), entry_b(208);
    std::vector<Scalar> e0a(208), e1a(208), e0b(208), e1b(208);
    DecisionScratch tables = MakeDecisionScratch(8, 32);
    const auto theta = static_cast<Scalar>(lp.theta);
    const auto xs = static_cast<Scalar>(lp.dt_ms / lp.tau0_ms);
    detail::DecisionCrossings(w.data(), found_a.data(), e0a.data(), e1a.data(), entry_a.data(), m, rmax,
                              model.train_response(), n_hi, theta, xs, true, tables);
    detail::DecisionCrossings(w.data(), found_b.data(), e0b.data(), e1b.data(), entry_b.data(), m, rmax,
                              model.train_response(), n_hi, theta, xs, false, tables);
    int crossed = 0;
    for (int i = 0; i < m; ++i) {
      const auto k = static_cast<std::size_t>(i);
      ASSERT_EQ(found_a[k], found_b[k]) << n_hi << " " << i;
      EXPECT_EQ(entry_a[k], entry_b[k]) << n_hi << " " << i;
      // The first step with w * rmax > theta in [1, n_hi] (products in Scalar).
      int expect = std::numeric_limits<std::int32_t>::max();
      for (int n = 1; n <= n_hi; ++n)
        if (w[k] * static_cast<Scalar>(rmax[n]) > theta) {
          expect = n;
          break;
        }
      EXPECT_EQ(found_a[k], expect) << n_hi << " " << i;
      if (found_a[k] > n_hi) {
        EXPECT_GE(entry_a[k], 4 * (n_hi + 1)) << n_hi << " " << i;  // a dump entry
        continue;
      }
      ++crossed;
      EXPECT_EQ(entry_a[k], (i % 4) * (n_hi + 1) + found_a[k]) << n_hi << " " << i;
      EXPECT_EQ(e0a[k], e0b[k]) << n_hi << " " << i;
      EXPECT_EQ(e1a[k], e1b[k]) << n_hi << " " << i;
      // The factor of the interpolated time, as the records compute it.
      const double v_prev = static_cast<double>(w[k]) * model.train_response()[found_a[k] - 1];
      const double v = static_cast<double>(w[k]) * model.train_response()[found_a[k]];
      const double t = (found_a[k] - 1 + (lp.theta - v_prev) / (v - v_prev)) * lp.dt_ms;
      EXPECT_NEAR(static_cast<double>(e0a[k]), model.SubstepDecay0(found_a[k] * lp.dt_ms - t), kDouble ? 1e-14 : 1e-6);
    }
    EXPECT_GT(crossed, n_hi >= 7 ? 20 : 0) << n_hi;
    EXPECT_LT(crossed, m) << n_hi;
  }
}

// Whether the two earliest fired actors of d are within tol of each other
// (then rounding may pick either).
bool NearTie(const HiddenDecision& d, int n_actions, double tol) {
  for (int a = 0; a < n_actions; ++a)
    for (int b = a + 1; b < n_actions; ++b) {
      const double ta = d.first_ms[static_cast<std::size_t>(a)], tb = d.first_ms[static_cast<std::size_t>(b)];
      if (ta >= 0.0 && tb >= 0.0 && std::abs(ta - tb) < tol) return true;
    }
  return false;
}

// Checks a decision against a reference's: the same action (but in a near
// tie), decision step and actors that fired, the times within kTimeTol.
void ExpectSameDecision(const HiddenDecision& d, const HiddenDecision& ref, int n_actions, const std::string& what) {
  EXPECT_EQ(d.decision_step, ref.decision_step) << what;
  if (!NearTie(ref, n_actions, 2 * kTimeTol)) {
    EXPECT_EQ(d.action, ref.action) << what;
  }
  for (int a = 0; a < n_actions; ++a) {
    const double t = d.first_ms[static_cast<std::size_t>(a)], tr = ref.first_ms[static_cast<std::size_t>(a)];
    EXPECT_EQ(t < 0.0, tr < 0.0) << what << " actor " << a;
    if (t >= 0.0 && tr >= 0.0) {
      EXPECT_NEAR(t, tr, kTimeTol) << what << " actor " << a;
    }
    EXPECT_NEAR(d.policy[static_cast<std::size_t>(a)], ref.policy[static_cast<std::size_t>(a)], kDouble ? 1e-9 : 5e-3)
        << what << " actor " << a;
  }
}

// The greedy decision window (MakeDecisionWindow: the decision alone, the
// output layer summed per step) against the actor-only window of the
// event-driven solver and against the stepped reference, on randomized
// windows: the same decision step, actors that fired, hidden neurons fired
// and action, the actors' times within 1e-9 ms in the double build (2e-3 ms
// in float). With and without the bias input, 2, 3 and 4 actors (2: the
// output weights have fewer than 4 rows), weak outputs (decisions after
// drive_ms: the event-driven fallback), all-silent hidden layers and windows
// without pixels. Windows completed afterwards (CompleteWindow) hold the
// actor-only window's state bit for bit.
TEST(EventWindowTest, DecisionWindowsDecideAsTheActorOnlyAndSteppedWindows) {
  LifParams lif;
  lif.window_ms = 60;
  lif.tau_v_ms = 20;
  struct Setup {
    int n_hidden, n_actions, bias_input;
    double out_mean, in_mean, bias_mean;
  };
  const Setup setups[] = {
      {40, 3, 1, 0.25, 0.0, 4.0},   // decisions well before drive_ms
      {40, 3, 1, 0.08, 0.0, 4.0},   // weak outputs: some decisions after it, some never
      {64, 2, 0, 0.3, 0.15, 0.0},   // no bias, 2 actors (3 output rows)
      {48, 4, 1, 0.2, 0.0, 3.0},    // 4 actors
      {32, 3, 1, 0.3, -1.0, -4.0},  // every hidden neuron silent
      {128, 3, 1, 0.1, 0.0, 4.0},   // 64-row blocks: the first layer's sums in registers
  };
  int fast = 0, fallback = 0, silent_hidden = 0, compared = 0;
  for (std::size_t c = 0; c < std::size(setups); ++c) {
    const Setup& u = setups[c];
    HiddenActorCriticParams p;
    p.n_hidden = u.n_hidden;
    p.n_actions = u.n_actions;
    p.bias_input = u.bias_input;
    p.init_out_mean = u.out_mean;
    p.init_in_mean = u.in_mean;
    p.init_bias_mean = u.bias_mean;
    HiddenActorCriticParams ps = p;
    ps.event_driven = 0;
    const int n_pixels = 300;
    HiddenActorCritic ac(lif, p, n_pixels), st(lif, ps, n_pixels);
    std::mt19937_64 rng(40 + c);
    ac.InitWeights(rng);
    st.SetWeights(ac.network().layers);
    HiddenWindow dec = ac.MakeDecisionWindow(), act = ac.MakeWindow(true), ref = st.MakeWindow();
    ASSERT_TRUE(dec.decision_only);
    HiddenDecision dd = ac.MakeDecision(), da = ac.MakeDecision(), ds = st.MakeDecision();
    for (int window = 0; window < 16; ++window) {
      const std::string what = "setup " + std::to_string(c) + " window " + std::to_string(window);
      std::vector<std::int32_t> pixels;
      std::uniform_int_distribution<int> pix(0, n_pixels - 1);
      const int count = window == 0 ? 0 : 4 + 5 * window;
      for (int k = 0; k < count; ++k) pixels.push_back(pix(rng));
      ac.Begin(dec, pixels);
      ac.Begin(act, pixels);
      st.Begin(ref, pixels);
      const int sd = ac.Decide(dec), sa = ac.Decide(act);
      while (!st.ended(ref) && st.FirstActor(ref) < 0) st.Step(ref);
      EXPECT_EQ(sd, sa) << what;
      EXPECT_EQ(sd, ref.net.step) << what;
      (dec.partial ? fast : fallback) += 1;
      if (dec.partial && window > 0) {
        // The first layer's summed weights: the synchronous start's bits.
        const Vector& sum = act.net.layers[0].add;
        for (int i = 0; i < p.n_hidden; ++i) EXPECT_EQ(dec.decision.add[i], sum[i]) << what << " neuron " << i;
      }
      ac.Readout(dec, dd);
      ac.Readout(act, da);
      st.Readout(ref, ds);
      ExpectSameDecision(dd, da, p.n_actions, what + " vs actor-only");
      ExpectSameDecision(dd, ds, p.n_actions, what + " vs stepped");
      EXPECT_EQ(dd.hidden_fired, da.hidden_fired) << what;
      EXPECT_EQ(dd.value, 0.0) << what;
      silent_hidden += da.hidden_fired == 0;
      ++compared;
      if (window % 3 == 0) {
        ac.CompleteWindow(dec);
        EXPECT_FALSE(dec.partial);
        for (std::size_t l = 0; l < 2; ++l) {
          EXPECT_EQ(dec.net.layers[l].first_step, act.net.layers[l].first_step) << what << " layer " << l;
          EXPECT_EQ(dec.net.layers[l].spikes.size(), act.net.layers[l].spikes.size()) << what << " layer " << l;
        }
        EXPECT_EQ(dec.net.input.spikes.size(), act.net.input.spikes.size()) << what;
        ac.Readout(dec, dd);
        EXPECT_EQ(dd.first_ms, da.first_ms) << what;
        EXPECT_EQ(dd.action, da.action) << what;
      }
    }
  }
  EXPECT_GT(fast, 30);
  EXPECT_GT(fallback, 8);
  EXPECT_GT(silent_hidden, 8);
  EXPECT_EQ(compared, 96);
}

}  // namespace
}  // namespace spikefly::snn
