#include "snn/gradients.h"

#include <algorithm>
#include <cassert>

namespace spikefly::snn {
namespace {

struct KernelPair {
  double k = 0.0;      // K(age)
  double slope = 0.0;  // K'(age)
};

// K and K' at step `step` of a presynaptic spike whose two trace factors at
// the end of its own step were r0, r1 (1 for on-grid spikes): its age is
// (step - pre.step) * dt plus its age at the end of its step, so both
// exponentials are a table entry times r. No exp() per pair.
KernelPair KernelOf(const LifModel& model, const Spike& pre, double r0, double r1, int step) {
  if (pre.step >= step) return {};
  const int k = step - pre.step;
  const double e0 = model.Decay0Pow(k) * r0, e1 = model.Decay1Pow(k) * r1;
  const double inv_kappa = 1.0 / model.kappa();
  return {(e0 - e1) * inv_kappa, (e1 / model.tau1_ms() - e0 / model.params().tau0_ms) * inv_kappa};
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
    if (l == 0) {
      // Inputs fire on the grid, many at the same steps: per input step m
      // the column dL/dW[:, j] is the same vector for every input j that
      // fired at m, built once over the post spikes (only those with an
      // adjoint; only neurons that fired have one).
      const std::vector<Spike>& pre = s.input.spikes;
      Vector& g = post.back_col;
      for (std::size_t a = 0; a < pre.size();) {
        const int m = pre[a].step;
        std::size_t b = a;
        while (b < pre.size() && pre[b].step == m) ++b;
        g.setZero();
        bool any = false;
        for (const Spike& sp : post.spikes) {
          const int i = sp.neuron;
          const double c = post.adjoint[i];
          if (c == 0.0 || sp.step <= m) continue;
          const double dv = post.v_at[i] - post.v_before[i];
          const double f = (p.theta - post.v_before[i]) / dv;
          const double scale = p.dt_ms / std::max(dv, min_dv);
          const int k = sp.step - m;
          const double kern = (1.0 - f) * model.KernelAtSteps(k - 1) + f * model.KernelAtSteps(k);
          g[i] = static_cast<Scalar>(c * scale * kern);
          any = true;
        }
        if (any)
          for (std::size_t q = a; q < b; ++q) grads[0].col(pre[q].neuron) -= g;
        a = b;
      }
      continue;
    }
    const LayerState& below = s.layers[l - 1];
    const std::vector<Spike>& pre = below.spikes;
    Eigen::VectorXd& pre_adjoint = s.layers[l - 1].adjoint;
    pre_adjoint.setZero();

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
        const double r0 = below.decay0_at[q.neuron], r1 = below.decay1_at[q.neuron];
        const KernelPair before = KernelOf(model, q, r0, r1, n - 1);
        const KernelPair at = KernelOf(model, q, r0, r1, n);
        const double k = (1.0 - f) * before.k + f * at.k;
        grads[l](i, q.neuron) -= static_cast<Scalar>(c * scale * k);
        const double slope = (1.0 - f) * before.slope + f * at.slope;
        pre_adjoint[q.neuron] += c * scale * static_cast<double>(w(i, q.neuron)) * slope;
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
