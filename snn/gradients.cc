#include "snn/gradients.h"

#include <algorithm>
#include <cassert>

namespace spikefly::snn {
namespace {

struct KernelPair {
  double k = 0.0;      // K(age)
  double slope = 0.0;  // K'(age)
};

// K and K' of a presynaptic spike seen at step `step`. On-grid spikes (DC
// inputs) use the tables; interpolated ones are evaluated.
KernelPair KernelOf(const LifModel& model, const Spike& pre, int step) {
  if (pre.step >= step) return {};
  const double dt = model.params().dt_ms;
  if (pre.time_ms == pre.step * dt) {
    const int k = step - pre.step;
    return {model.KernelAtSteps(k), model.KernelSlopeAtSteps(k)};
  }
  const double age = step * dt - pre.time_ms;
  return {model.Kernel(age), model.KernelSlope(age)};
}

}  // namespace

std::vector<Weights> ZeroGradients(const Network& net) {
  std::vector<Weights> g;
  g.reserve(net.layers.size());
  for (const Weights& w : net.layers) g.push_back(Weights::Zero(w.rows(), w.cols()));
  return g;
}

void AccumulateSpikeTimeGradient(const LifModel& model, const Network& net, NetworkState& s,
                                 const Eigen::Ref<const Eigen::VectorXd>& dloss_dt,
                                 std::vector<Weights>& grads) {
  assert(grads.size() == net.layers.size());
  assert(dloss_dt.size() == net.n_outputs());
  const LifParams& p = model.params();
  const double min_dv = p.min_slope_per_ms * p.dt_ms;

  s.layers.back().adjoint = dloss_dt;
  for (std::size_t l = net.layers.size(); l-- > 0;) {
    LayerState& post = s.layers[l];
    const Weights& w = net.layers[l];
    const std::vector<Spike>& pre = l == 0 ? s.input.spikes : s.layers[l - 1].spikes;
    Eigen::VectorXd* pre_adjoint = l == 0 ? nullptr : &s.layers[l - 1].adjoint;
    if (pre_adjoint) pre_adjoint->setZero();

    for (const Spike& sp : post.spikes) {
      const int i = sp.neuron;
      const double c = post.adjoint[i];
      if (c == 0.0) continue;
      const int n = sp.step;
      const double dv = post.v_at[i] - post.v_before[i];
      const double f = (p.theta - post.v_before[i]) / dv;
      const double scale = p.dt_ms / std::max(dv, min_dv);
      for (const Spike& q : pre) {
        if (q.step >= n) break;  // spikes are in time order
        const KernelPair before = KernelOf(model, q, n - 1);
        const KernelPair at = KernelOf(model, q, n);
        const double k = (1.0 - f) * before.k + f * at.k;
        grads[l](i, q.neuron) -= static_cast<Scalar>(c * scale * k);
        if (pre_adjoint) {
          const double slope = (1.0 - f) * before.slope + f * at.slope;
          (*pre_adjoint)[q.neuron] += c * scale * static_cast<double>(w(i, q.neuron)) * slope;
        }
      }
    }
  }
}

bool FirstSpikeGradient(const LifModel& model, const Network& net, NetworkState& s, int output,
                        std::vector<Weights>& grads) {
  for (Weights& g : grads) g.setZero();
  if (s.layers.back().first_step[static_cast<std::size_t>(output)] < 0) return false;
  Eigen::VectorXd c = Eigen::VectorXd::Zero(net.n_outputs());
  c[output] = 1.0;
  AccumulateSpikeTimeGradient(model, net, s, c, grads);
  return true;
}

}  // namespace spikefly::snn
