// Exact gradients of interpolated first-spike times with respect to the
// weights (docs/design.md §2), by implicit differentiation of the threshold
// crossing and the chain rule through the spike times of hidden layers.
//
// A neuron that first exceeds theta at step n crosses, by linear
// interpolation, at t = (n - 1 + f) * dt with f = (theta - V(n-1)) / dV,
// dV = V(n) - V(n-1). Its derivatives are the continuous-time formulas
//   dt/dW_j = -K_j(t) / Vdot(t),   dt/dt_j = W_j K'_j(t) / Vdot(t)
// with K and K' interpolated between the two steps and Vdot the secant
// slope dV / dt: the exact gradient of the time the simulation reports, so
// it agrees with finite differences of that time.
#ifndef SPIKEFLY_SNN_GRADIENTS_H_
#define SPIKEFLY_SNN_GRADIENTS_H_

#include <vector>

#include <Eigen/Core>

#include "snn/lif.h"
#include "snn/network.h"

namespace spikefly::snn {

// Adds to grads[l] (shaped like net.layers[l]) the gradient of
//   L = sum_o dloss_dt[o] * t_o
// over the output neurons o that fired in the window just simulated in s
// (silent outputs have no gradient). Hidden spikes reach L through every
// output that fired after them. Grazing crossings are guarded: the secant
// slope is bounded below by params().min_slope_per_ms. Uses s's scratch
// (LayerState::adjoint); allocates nothing.
void AccumulateSpikeTimeGradient(const LifModel& model, const Network& net, NetworkState& s,
                                 const Eigen::Ref<const Eigen::VectorXd>& dloss_dt,
                                 std::vector<Weights>& grads);

// Gradient of one output's first spike time: grads = dt_o/dW (set, not
// accumulated). Returns false, leaving grads zero, when the output is silent.
bool FirstSpikeGradient(const LifModel& model, const Network& net, NetworkState& s, int output,
                        std::vector<Weights>& grads);

// Zero gradients shaped like the network's layers.
std::vector<Weights> ZeroGradients(const Network& net);

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_GRADIENTS_H_
