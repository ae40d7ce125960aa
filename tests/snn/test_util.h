// Helpers shared by the snn tests: small random networks and a reference
// simulation that sums the spike history directly (no traces).
#ifndef SPIKEFLY_TESTS_SNN_TEST_UTIL_H_
#define SPIKEFLY_TESTS_SNN_TEST_UTIL_H_

#include <random>
#include <vector>

#include "snn/lif.h"
#include "snn/network.h"

namespace spikefly::snn::testing {

// Weights uniform in [lo, hi), (rows x cols).
inline Weights RandomWeights(std::mt19937_64& rng, int rows, int cols, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  Weights w(rows, cols);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) w(r, c) = u(rng);
  return w;
}

// Runs net for a full window with the given inputs driven; returns the state.
inline NetworkState Simulate(const LifModel& model, const Network& net,
                             const std::vector<int>& driven, bool stop_early = true) {
  NetworkState s = MakeNetworkState(model, net);
  for (int i : driven) s.input.driven[static_cast<std::size_t>(i)] = 1;
  ResetWindow(s);
  RunWindow(model, net, s, stop_early);
  return s;
}

// Reference semantics of docs/design.md §1: V(n) = sum over presynaptic spikes
// emitted at steps m < n of W_j * K(n*dt - t_j); first n with V > theta.
// Returns the first spikes (grid step and interpolated time) of a layer.
inline std::vector<Spike> ReferenceLayer(const LifModel& model, const Weights& w,
                                         const std::vector<Spike>& pre, int window_steps) {
  const LifParams& p = model.params();
  std::vector<Spike> out;
  for (int i = 0; i < w.rows(); ++i) {
    double v_prev = 0.0;
    for (int n = 0; n < window_steps; ++n) {
      double v = 0.0;
      for (const Spike& q : pre)
        if (q.step < n) v += static_cast<double>(w(i, q.neuron)) * model.Kernel(n * p.dt_ms - q.time_ms);
      if (v > p.theta) {
        out.push_back({i, n, (n - 1 + (p.theta - v_prev) / (v - v_prev)) * p.dt_ms});
        break;
      }
      v_prev = v;
    }
  }
  return out;
}

}  // namespace spikefly::snn::testing

#endif  // SPIKEFLY_TESTS_SNN_TEST_UTIL_H_
