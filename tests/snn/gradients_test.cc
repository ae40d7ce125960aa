#include "snn/gradients.h"

#include <cmath>
#include <cstring>
#include <random>
#include <type_traits>

#include <gtest/gtest.h>

#include "tests/snn/test_util.h"

namespace spikefly::snn {
namespace {

// Sparse columns against a dense matrix on random touched sets, touched in
// random order, summed over several gradients in a fixed order: the same
// bits, the same squared norm; Clear forgets every column.
TEST(SparseColumnsTest, SumsHaveTheDenseBits) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> value(0.0, 1.0);
  const int rows = 48, cols = 300;
  SparseColumns total(rows, cols);
  Weights dense_total = Weights::Zero(rows, cols);
  SparseColumns part(rows, cols, 1);
  for (int round = 0; round < 6; ++round) {
    part.Clear();
    Weights dense_part = Weights::Zero(rows, cols);
    const int n = 1 + static_cast<int>(rng() % 120);
    for (int k = 0; k < n; ++k) {
      const int c = static_cast<int>(rng() % cols);  // repeats add to the column
      Vector v(rows);
      for (int r = 0; r < rows; ++r) v[r] = static_cast<Scalar>(value(rng));
      part.col(c) += v;
      dense_part.col(c) += v;
    }
    Weights back = part.ToDense();
    EXPECT_EQ(std::memcmp(back.data(), dense_part.data(), sizeof(Scalar) * static_cast<std::size_t>(back.size())), 0);
    total.Add(part);
    dense_total += dense_part;  // whole matrices: untouched columns add exact zeros
  }
  const Weights back = total.ToDense();
  EXPECT_EQ(std::memcmp(back.data(), dense_total.data(), sizeof(Scalar) * static_cast<std::size_t>(back.size())), 0);
  // The norm: ascending columns, each column's squaredNorm in Scalar. (Not
  // compared bit for bit: where the compiler fuses Eigen's multiply-adds
  // depends on where the reduction is inlined; the trainer's norm is one
  // function, the same on every thread and rank.)
  double norm = 0.0;
  for (int c = 0; c < cols; ++c)
    if (total.has(c)) norm += static_cast<double>(dense_total.col(c).squaredNorm());
  EXPECT_NEAR(total.SquaredNorm(), norm, 1e-5 * norm);
  for (int c = 0; c < cols; ++c) EXPECT_EQ(total.find(c) != nullptr, total.has(c));
  EXPECT_LE(total.capacity(), cols);
  total.Clear();
  EXPECT_EQ(total.n_touched(), 0);
  EXPECT_EQ(total.ToDense().cwiseAbs().sum(), Scalar{0});
  EXPECT_EQ(total.col(3).cwiseAbs().sum(), Scalar{0});  // zero when touched again
}

using testing::RandomWeights;
using testing::Simulate;

// Compares every analytic dt_o/dW with central finite differences of the
// interpolated first spike time, skipping perturbations that move any
// crossing to another grid step (the time is only piecewise smooth there).
// Returns the number of entries compared.
int CheckAgainstFiniteDifferences(const LifModel& model, Network net, const std::vector<int>& driven) {
  NetworkState s = Simulate(model, net, driven, /*stop_early=*/false);
  std::vector<Weights> grads = ZeroGradients(net);
  // In double the check is tight. In float, traces carry ~1e-7 relative
  // noise, ~1e-5 ms in a crossing time: a step of 1e-3 keeps that below the
  // tolerance and the curvature of t(W) too.
  constexpr bool kDouble = std::is_same_v<Scalar, double>;
  const Scalar eps = kDouble ? Scalar(1e-6) : Scalar(1e-3);
  const double rel = kDouble ? 1e-5 : 2e-2;
  const double abs = kDouble ? 1e-5 : 5e-2;
  int compared = 0;
  for (int o = 0; o < net.n_outputs(); ++o) {
    if (!FirstSpikeGradient(model, net, s, o, grads)) continue;
    for (std::size_t l = 0; l < net.layers.size(); ++l) {
      for (int r = 0; r < net.layers[l].rows(); ++r) {
        for (int c = 0; c < net.layers[l].cols(); ++c) {
          const Scalar w0 = net.layers[l](r, c);
          const Scalar w_plus = w0 + eps, w_minus = w0 - eps;
          net.layers[l](r, c) = w_plus;
          const NetworkState sp = Simulate(model, net, driven, false);
          net.layers[l](r, c) = w_minus;
          const NetworkState sm = Simulate(model, net, driven, false);
          net.layers[l](r, c) = w0;
          // Same grid steps everywhere, or the finite difference is meaningless.
          bool same = true;
          for (std::size_t k = 0; k < s.layers.size(); ++k)
            same = same && sp.layers[k].first_step == s.layers[k].first_step &&
                   sm.layers[k].first_step == s.layers[k].first_step;
          if (!same) continue;
          const double fd = (sp.layers.back().first_ms[o] - sm.layers.back().first_ms[o]) /
                            static_cast<double>(w_plus - w_minus);
          const auto an = static_cast<double>(grads[l](r, c));
          EXPECT_NEAR(an, fd, abs + rel * std::abs(fd))
              << "output " << o << " layer " << l << " w(" << r << "," << c << ")";
          ++compared;
        }
      }
    }
  }
  return compared;
}

TEST(GradientTest, SingleLayerMatchesFiniteDifferences) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(3);
  int total = 0;
  for (int trial = 0; trial < 6; ++trial) {
    Network net;
    net.layers.push_back(RandomWeights(rng, 4, 6, 0.05, 0.45));
    total += CheckAgainstFiniteDifferences(model, net, {0, 1, 3, 4});
  }
  EXPECT_GT(total, 100);
}

TEST(GradientTest, ThroughAHiddenLayerMatchesFiniteDifferences) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(5);
  int total = 0, hidden_entries = 0;
  for (int trial = 0; trial < 6; ++trial) {
    Network net;
    net.layers.push_back(RandomWeights(rng, 6, 7, 0.1, 0.5));
    net.layers.push_back(RandomWeights(rng, 3, 6, 0.2, 0.9));
    NetworkState s = Simulate(model, net, {0, 2, 3, 6}, false);
    ASSERT_GT(s.layers[0].n_fired, 1) << trial;
    // Count non-zero gradients into the first layer: the chain rule reached it.
    std::vector<Weights> g = ZeroGradients(net);
    for (int o = 0; o < 3; ++o)
      if (FirstSpikeGradient(model, net, s, o, g)) hidden_entries += static_cast<int>((g[0].array() != 0).count());
    total += CheckAgainstFiniteDifferences(model, net, {0, 2, 3, 6});
  }
  EXPECT_GT(total, 300);
  EXPECT_GT(hidden_entries, 50);
}

TEST(GradientTest, ThreeLayersMatchFiniteDifferences) {
  const LifModel model(LifParams{});
  std::mt19937_64 rng(9);
  Network net;
  net.layers.push_back(RandomWeights(rng, 5, 5, 0.2, 0.6));
  net.layers.push_back(RandomWeights(rng, 4, 5, 0.3, 0.9));
  net.layers.push_back(RandomWeights(rng, 2, 4, 0.5, 1.2));
  EXPECT_GT(CheckAgainstFiniteDifferences(model, net, {0, 1, 2, 4}), 40);
}

TEST(GradientTest, LargerWeightsFireEarlierAndSilentOutputsHaveNoGradient) {
  const LifModel model(LifParams{});
  Network net;
  net.layers.push_back(Weights(2, 2));
  net.layers[0] << 0.5, 0.4, 0.01, 0.01;  // output 1 stays silent
  NetworkState s = Simulate(model, net, {0, 1}, false);
  std::vector<Weights> g = ZeroGradients(net);
  ASSERT_TRUE(FirstSpikeGradient(model, net, s, 0, g));
  EXPECT_LT(g[0](0, 0), 0.0);
  EXPECT_LT(g[0](0, 1), 0.0);
  EXPECT_EQ(g[0](1, 0), 0.0);
  EXPECT_FALSE(FirstSpikeGradient(model, net, s, 1, g));
  EXPECT_EQ(g[0].squaredNorm(), 0.0);
}

TEST(GradientTest, GrazingCrossingIsBoundedByTheGuard) {
  // Find the weight at which the neuron barely crosses theta: there the
  // secant slope is tiny and the raw gradient would blow up.
  LifParams p;
  p.min_slope_per_ms = 0.01;
  const LifModel model(p);
  double lo = 0.05, hi = 0.5;  // silent at lo, fires at hi
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    Network net;
    net.layers.push_back(Weights::Constant(1, 1, mid));
    (Simulate(model, net, {0}).layers[0].n_fired ? hi : lo) = mid;
  }
  Network net;
  net.layers.push_back(Weights::Constant(1, 1, hi));
  NetworkState s = Simulate(model, net, {0});
  ASSERT_EQ(s.layers[0].n_fired, 1);
  std::vector<Weights> g = ZeroGradients(net);
  ASSERT_TRUE(FirstSpikeGradient(model, net, s, 0, g));
  // |dt/dW| <= dt * K / (min_slope * dt) <= 1 / min_slope (K <= 1, kernel sum <= spikes).
  const double bound = static_cast<double>(s.input.spikes.size()) / p.min_slope_per_ms;
  EXPECT_TRUE(std::isfinite(g[0](0, 0)));
  EXPECT_LT(g[0](0, 0), 0.0);
  EXPECT_LE(std::abs(g[0](0, 0)), bound);
}

}  // namespace
}  // namespace spikefly::snn
