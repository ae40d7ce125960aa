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

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "snn/lif.h"
#include "snn/network.h"

namespace spikefly::snn {

// The gradient of a weight matrix most of whose columns stay zero: the
// input layer's (one column per input neuron; a ball episode drives a few
// hundred of 12 299 inputs). Only the touched columns are stored, back to
// back in the order first touched; a column reads zero until touched.
// Storage, Clear, Add and the squared norm cost the touched columns, not
// the matrix. The storage grows (doubling) when more columns are touched
// than ever before and is kept by Clear: in steady state nothing is
// allocated. The arithmetic on a column is that of the same column of a
// dense matrix (the same Eigen column expressions), so sparse and dense
// sums agree bit for bit.
class SparseColumns {
 public:
  using Column = Weights::ColXpr;
  using ConstColumn = Weights::ConstColXpr;

  SparseColumns() = default;
  // A zero rows x cols matrix with room for `reserve` columns (clamped to cols).
  SparseColumns(int rows, int cols, int reserve = 0);

  int rows() const { return rows_; }
  int cols() const { return cols_; }
  // The touched columns, in the order first touched.
  std::span<const std::int32_t> touched() const { return touched_; }
  int n_touched() const { return static_cast<int>(touched_.size()); }
  bool has(int j) const { return slot_[static_cast<std::size_t>(j)] >= 0; }
  // Column j for writing, zeroed when first touched.
  Column col(int j) {
    std::int32_t& s = slot_[static_cast<std::size_t>(j)];
    if (s < 0) s = Touch(j, true);
    return data_.col(s);
  }
  // Column j's storage for writing; when it is first touched, `fresh` is
  // set and its entries are left unset: the caller writes every one of
  // them (as if it had been zero).
  Scalar* col_for_write(int j, bool& fresh) {
    std::int32_t& s = slot_[static_cast<std::size_t>(j)];
    fresh = s < 0;
    if (fresh) s = Touch(j, false);
    return data_.col(s).data();
  }
  // The k-th touched column (k < n_touched()).
  ConstColumn stored(int k) const { return data_.col(k); }
  // Column j's storage, or nullptr when untouched (zero).
  const Scalar* find(int j) const {
    const std::int32_t s = slot_[static_cast<std::size_t>(j)];
    return s < 0 ? nullptr : data_.col(s).data();
  }
  // Back to zero; keeps the storage.
  void Clear();
  // this += other, over other's touched columns (shapes must agree).
  void Add(const SparseColumns& other);
  // Sum of squares: per column in Scalar (Eigen's squaredNorm), the columns
  // added in double in ascending column order, as for a dense matrix whose
  // untouched columns are skipped: the same bits for the same sums,
  // whatever the threads or ranks.
  double SquaredNorm() const;
  // Columns the storage holds before it must grow.
  int capacity() const { return static_cast<int>(data_.cols()); }
  // The dense matrix (tests, tools).
  Weights ToDense() const;

 private:
  std::int32_t Touch(int j, bool zero);

  int rows_ = 0, cols_ = 0;
  std::vector<std::int32_t> slot_;     // (cols) storage column of a column, -1 = untouched
  std::vector<std::int32_t> touched_;  // touched columns, first-touch order (reserved to cols)
  Weights data_;                       // (rows x capacity) the touched columns' entries
};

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

// A vector added to some of the first layer's gradient columns after the
// backward pass (the learning step's recruit push): column j += push for
// every j of `cols` (no repeats).
struct ColumnPush {
  std::span<const std::int32_t> cols;
  const Scalar* push = nullptr;  // (rows of layer 0); nullptr: no push
};

// The last layer of a network whose weights are block-diagonal in two
// blocks: its rows [0, rows) read only the neurons [0, cols) of the layer
// below, its other rows only the neurons [cols, n); the weights outside the
// blocks are zero (the hidden actor-critic's output layer: the actors read
// the actor head, the critic the critic head). The backward pass then skips
// the pairs outside the blocks: their gradient entries are not written (the
// caller holds them at zero) and their adjoint terms, w = 0 times a finite
// number, would add +-0: the same bits. rows < 0: no block structure.
struct TopBlocks {
  int rows = -1;
  int cols = 0;
};

// The same with the first layer's gradient sparse (`first`, shaped like
// net.layers[0]) and the layers above dense (upper[l - 1] for layer l):
// the same additions on the same entries, so the same bits as the dense
// call's columns. With a push, first.col(j) += push.push for j in push.cols
// afterwards, fused into the backward pass's last write of the column where
// it has one ((c - g) + push: the same bits as the two passes). With
// `blocks`, the last layer's entries outside its blocks are left as they are.
void AccumulateSpikeTimeGradient(const LifModel& model, const Network& net, NetworkState& s,
                                 const Eigen::Ref<const Eigen::VectorXd>& dloss_dt, SparseColumns& first,
                                 std::span<Weights> upper, const ColumnPush& push = {},
                                 const TopBlocks& blocks = {});

// Gradient of one output's first spike time: grads = dt_o/dW (set, not
// accumulated). Returns false, leaving grads zero, when the output is silent.
bool FirstSpikeGradient(const LifModel& model, const Network& net, NetworkState& s, int output,
                        std::vector<Weights>& grads);

// Zero gradients shaped like the network's layers.
std::vector<Weights> ZeroGradients(const Network& net);

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_GRADIENTS_H_
