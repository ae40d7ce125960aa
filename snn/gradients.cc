#include "snn/gradients.h"

#include "snn/kernels.h"

#include <algorithm>
#include <cassert>

namespace spikefly::snn {

SparseColumns::SparseColumns(int rows, int cols, int reserve)
    : rows_(rows), cols_(cols), slot_(static_cast<std::size_t>(cols), -1),
      data_(rows, std::clamp(reserve, 0, cols)) {
  assert(rows >= 0 && cols >= 0);
  touched_.reserve(static_cast<std::size_t>(cols));
}

std::int32_t SparseColumns::Touch(int j, bool zero) {
  assert(j >= 0 && j < cols_);
  const auto s = static_cast<std::int32_t>(touched_.size());
  if (s == data_.cols()) {
    // Doubling: a few growths over a run, none once the storage holds the
    // most columns an episode (a batch, for a total) touches.
    const Eigen::Index grown = std::min<Eigen::Index>(cols_, std::max<Eigen::Index>(16, 2 * data_.cols()));
    data_.conservativeResize(Eigen::NoChange, grown);
  }
  touched_.push_back(j);
  if (zero) data_.col(s).setZero();
  return s;
}

void SparseColumns::Clear() {
  for (const std::int32_t j : touched_) slot_[static_cast<std::size_t>(j)] = -1;
  touched_.clear();
}

namespace {

// c += x, or c = 0 + x for a fresh column (entries unset, standing for zeros).
SPIKEFLY_CLONES
void AddColumn(Scalar* __restrict c, const Scalar* __restrict x, bool fresh, int n) {
  if (fresh) {
    for (int i = 0; i < n; ++i) c[i] = Scalar(0) + x[i];
  } else {
    for (int i = 0; i < n; ++i) c[i] += x[i];
  }
}

}  // namespace

void SparseColumns::Add(const SparseColumns& other) {
  assert(other.rows_ == rows_ && other.cols_ == cols_);
  // A column first touched here is written 0 + x in one pass (not zeroed,
  // then added to): the same bits.
  for (int k = 0; k < other.n_touched(); ++k) {
    bool fresh = false;
    Scalar* c = col_for_write(other.touched_[static_cast<std::size_t>(k)], fresh);
    AddColumn(c, other.data_.col(k).data(), fresh, rows_);
  }
}

double SparseColumns::SquaredNorm() const {
  double sum = 0.0;
  for (int j = 0; j < cols_; ++j) {
    const std::int32_t s = slot_[static_cast<std::size_t>(j)];
    if (s >= 0) sum += static_cast<double>(data_.col(s).squaredNorm());
  }
  return sum;
}

Weights SparseColumns::ToDense() const {
  Weights w = Weights::Zero(rows_, cols_);
  for (int k = 0; k < n_touched(); ++k) w.col(touched_[static_cast<std::size_t>(k)]) = data_.col(k);
  return w;
}

std::vector<Weights> ZeroGradients(const Network& net) {
  std::vector<Weights> g;
  g.reserve(net.layers.size());
  for (const Weights& w : net.layers) g.push_back(Weights::Zero(w.rows(), w.cols()));
  return g;
}

namespace {

// Doubles per post spike in LayerState::back_terms.
constexpr int kTerms = 6;

// CrossingTerms over every neuron at once, in vectors (a hidden layer most
// of whose neurons fired): the same two divisions for each neuron that
// fired, 0 for the others (never read: AddInputStepColumn masks silent
// neurons).
SPIKEFLY_CLONES
void CrossingTermsAll(double* __restrict f, double* __restrict scale, const double* __restrict v_before,
                      const double* __restrict v_at, const double* __restrict adjoint,
                      const std::int32_t* __restrict first_step, double theta, double dt, double min_dv, int n) {
  for (int i = 0; i < n; ++i) {
    const double dv = v_at[i] - v_before[i];
    const double fi = (theta - v_before[i]) / dv;
    const double si = adjoint[i] * dt / std::max(dv, min_dv);
    const bool fired = first_step[i] >= 0;
    f[i] = fired ? fi : 0.0;
    scale[i] = fired ? si : 0.0;
  }
}

// The crossing of each first spike of `post` that has an adjoint:
// f = (theta - V(n-1)) / dV and scale = adjoint * dt / max(dV, min_dV), so
// that dL/dW_j = -scale * K_j(t) and dL/dt_j = scale * W_j K'_j(t) with K,
// K' interpolated between the steps n-1 and n by f.
void CrossingTerms(const LifParams& p, LayerState& post) {
  const double min_dv = p.min_slope_per_ms * p.dt_ms;
  const auto n = static_cast<int>(post.first_step.size());
  if (4 * static_cast<int>(post.spikes.size()) >= n) {
    CrossingTermsAll(post.back_f.data(), post.back_scale.data(), post.v_before.data(), post.v_at.data(),
                     post.adjoint.data(), post.first_step.data(), p.theta, p.dt_ms, min_dv, n);
    return;
  }
  for (const Spike& sp : post.spikes) {
    const int i = sp.neuron;
    const double dv = post.v_at[i] - post.v_before[i];
    post.back_f[i] = (p.theta - post.v_before[i]) / dv;
    post.back_scale[i] = post.adjoint[i] * p.dt_ms / std::max(dv, min_dv);
  }
}

// g[i] += c_i K_i for every neuron i of the first layer that fired after
// input step m (first_step > m) with an adjoint (scale != 0), K_i the kernel
// of an input spike at m interpolated at i's crossing: the column of dL/dW
// shared by every input that fired at m. Over all neurons, masked (a silent
// neuron's entries are stale and never added), so that it vectorises.
// Returns whether some neuron contributed.
SPIKEFLY_CLONES
bool AddInputStepColumn(Scalar* __restrict g, const std::int32_t* __restrict first_step,
                        const double* __restrict scale, const double* __restrict frac,
                        const double* __restrict kernel, int m, int n) {
  int any = 0;
  for (int i = 0; i < n; ++i) {
    const int s = first_step[i];
    const int k = s - m > 1 ? s - m : 1;  // a valid table index on every lane
    const double c = scale[i], f = frac[i];
    const bool on = s > m && c != 0.0;
    const double kern = (1.0 - f) * kernel[k - 1] + f * kernel[k];
    g[i] += on ? static_cast<Scalar>(c * kern) : Scalar{0};
    any |= on ? 1 : 0;
  }
  return any != 0;
}

// Whether the input spikes [a, a_end) and [b, b_end) are the same neurons.
bool SameNeurons(const std::vector<Spike>& s, std::size_t a, std::size_t a_end, std::size_t b, std::size_t b_end) {
  if (a_end - a != b_end - b) return false;
  for (; a < a_end; ++a, ++b)
    if (s[a].neuron != s[b].neuron) return false;
  return true;
}

// c = c - g, or c = (c - g) + push (fused), or for a fresh column (whose
// entries are unset, standing for zeros) c = 0 - g, (0 - g) + push: the
// same operations in the same order as the separate passes.
SPIKEFLY_CLONES
void SubtractColumn(Scalar* __restrict c, const Scalar* __restrict g, const Scalar* __restrict push, bool fresh,
                    int n) {
  if (push == nullptr) {
    if (fresh) {
      for (int i = 0; i < n; ++i) c[i] = Scalar(0) - g[i];
    } else {
      for (int i = 0; i < n; ++i) c[i] -= g[i];
    }
  } else if (fresh) {
    for (int i = 0; i < n; ++i) c[i] = (Scalar(0) - g[i]) + push[i];
  } else {
    for (int i = 0; i < n; ++i) c[i] = (c[i] - g[i]) + push[i];
  }
}

// The first layer's dense gradient: columns of a Weights.
struct DenseInput {
  Weights& g;
  Scalar* col_for_write(int j, bool& fresh) {
    fresh = false;
    return g.col(j).data();
  }
};

// The backward pass; input.col_for_write(j, fresh) is the first layer's
// gradient column j, layer(l) layer l's (l >= 1) dense gradient; `push`
// (optional) is added to its columns (see ColumnPush), fused into the last
// write of each column by the input step loop; `blocks` (optional) the last
// layer's block structure (see TopBlocks).
template <class Input, class Layer>
void Accumulate(const LifModel& model, const Network& net, NetworkState& s,
                const Eigen::Ref<const Eigen::VectorXd>& dloss_dt, Input& input, Layer&& layer,
                const ColumnPush& push, const TopBlocks& blocks) {
  assert(dloss_dt.size() == net.n_outputs());
  const LifParams& p = model.params();
  const double inv_kappa = 1.0 / model.kappa();
  const double d0 = model.decay0(), d1 = model.decay1();
  const double inv_tau0 = 1.0 / p.tau0_ms, inv_tau1 = 1.0 / model.tau1_ms();

  s.layers.back().adjoint = dloss_dt;
  for (std::size_t l = net.layers.size(); l-- > 0;) {
    LayerState& post = s.layers[l];
    const Weights& w = net.layers[l];
    CrossingTerms(p, post);
    if (l == 0) {
      // Inputs fire on the grid, many at the same steps: per input step m
      // the column dL/dW[:, j] is the same vector for every input j that
      // fired at m, built once over the post spikes (only those with an
      // adjoint; only neurons that fired have one). Consecutive input steps
      // at which the same inputs fire (a synchronous train) are summed
      // before the columns are written.
      const std::vector<Spike>& pre = s.input.spikes;
      Vector& g = post.back_col;
      const auto rows = static_cast<int>(g.size());
      // mark[j] for a pushed column j: the index in `pre` of its last spike
      // (-2: none yet), then -3 once pushed; -1 for every other neuron.
      std::int32_t* mark = s.input.back_mark.data();
      const bool pushing = push.push != nullptr;
      if (pushing) {
        for (const std::int32_t j : push.cols) mark[j] = -2;
        for (std::size_t q = 0; q < pre.size(); ++q)
          if (mark[pre[q].neuron] != -1) mark[pre[q].neuron] = static_cast<std::int32_t>(q);
      }
      bool pending = false;
      std::size_t ga = 0, gb = 0;  // the input spikes whose columns g is for
      std::size_t ge = 0;          // the end of the last input step summed into g
      auto flush = [&] {
        if (pending) {
          for (std::size_t q = ga; q < gb; ++q) {
            const std::int32_t j = pre[q].neuron;
            // The column's last write: its last spike was summed into g.
            const bool last = pushing && mark[j] >= 0 && static_cast<std::size_t>(mark[j]) < ge;
            bool fresh = false;
            Scalar* c = input.col_for_write(j, fresh);
            SubtractColumn(c, g.data(), last ? push.push : nullptr, fresh, rows);
            if (last) mark[j] = -3;
          }
        }
        pending = false;
      };
      for (std::size_t a = 0; a < pre.size();) {
        const int m = pre[a].step;
        std::size_t b = a;
        while (b < pre.size() && pre[b].step == m) ++b;
        if (pending && !SameNeurons(pre, ga, gb, a, b)) flush();
        if (!pending) g.setZero();
        const bool any = AddInputStepColumn(g.data(), post.first_step.data(), post.back_scale.data(),
                                            post.back_f.data(), model.kernel_at_steps(), m,
                                            static_cast<int>(g.size()));
        if (any && !pending) {
          pending = true;
          ga = a;
          gb = b;
        }
        if (pending) ge = b;
        a = b;
      }
      flush();
      if (pushing) {
        // Columns without a fused push (no spike, or none written at their last spike).
        for (const std::int32_t j : push.cols) {
          if (mark[j] != -3) {
            bool fresh = false;
            Scalar* c = input.col_for_write(j, fresh);
            for (int i = 0; i < rows; ++i) c[i] = (fresh ? Scalar(0) : c[i]) + push.push[i];
          }
          mark[j] = -1;
        }
      }
      continue;
    }
    const LayerState& below = s.layers[l - 1];
    const std::vector<Spike>& pre = below.spikes;
    Eigen::VectorXd& pre_adjoint = s.layers[l - 1].adjoint;
    pre_adjoint.setZero();

    // Per post spike with an adjoint, the coefficients of its K and K' in
    // a presynaptic spike's two exponentials e0, e1 at step n - 1 (table
    // entry times the spike's trace factor): at step n they are e0 d0,
    // e1 d1, so the interpolated K and K' are linear in (e0, e1). A spike of
    // step n - 1 itself entered the traces after step n - 1 was tested:
    // only its term at step n counts ("last").
    int n_terms = 0;
    double* terms = post.back_terms.data();
    for (const Spike& sp : post.spikes) {
      const int i = sp.neuron;
      const double c = post.back_scale[i];
      if (c == 0.0) continue;
      const double f = post.back_f[i];
      const double a0 = 1.0 - f * (1.0 - d0), a1 = 1.0 - f * (1.0 - d1);
      double* t = terms + kTerms * n_terms++;
      t[0] = i;
      t[1] = sp.step;
      t[2] = c * inv_kappa * a0;          // K: k0 e0 - k1 e1
      t[3] = c * inv_kappa * a1;
      t[4] = c * inv_kappa * f * d0;      // the same for "last"
      t[5] = c * inv_kappa * f * d1;
    }
    if (n_terms == 0) continue;
    // A block-diagonal last layer: the terms of the first block's rows
    // first, then the others', each in spike order (the order in which a
    // presynaptic spike's adjoint sums them); a spike below reads the terms
    // of its block only.
    int split = n_terms;  // terms [0, split) read neurons [0, cols) below, [split, n_terms) the rest
    const bool two_blocks = blocks.rows >= 0 && l + 1 == net.layers.size();
    if (two_blocks) {
      split = 0;
      for (int t = 0; t < n_terms; ++t) {
        if (terms[kTerms * t] >= blocks.rows) continue;
        if (t != split) {
          double moved[kTerms];
          std::copy_n(terms + kTerms * t, kTerms, moved);
          std::copy_backward(terms + kTerms * split, terms + kTerms * t, terms + kTerms * (t + 1));
          std::copy_n(moved, kTerms, terms + kTerms * split);
        }
        ++split;
      }
    }
    int last_step = 0;  // a spike before it acts on some post spike
    for (int t = 0; t < n_terms; ++t) last_step = std::max(last_step, static_cast<int>(terms[kTerms * t + 1]));
    // The presynaptic spikes that act (those before last_step: spikes are in
    // time order), with what their terms read, listed by block without a
    // branch: the first block's from the front of the layer below's
    // back_terms (free until its own turn), the others' from its back. Each
    // list then runs over a fixed range of terms. Every spike is of another
    // neuron, so the order of the spikes does not matter: each adjoint and
    // gradient entry gets the same additions in the same order as before.
    double* list = s.layers[l - 1].back_terms.data();
    const int cap = static_cast<int>(below.first_step.size());
    int n_first = 0, n_other = 0;
    for (const Spike& q : pre) {
      if (q.step >= last_step) break;
      const bool first_block = !two_blocks || q.neuron < blocks.cols;
      double* e = list + 4 * (first_block ? n_first : cap - 1 - n_other);
      e[0] = q.neuron;
      e[1] = q.step;
      e[2] = below.decay0_at[q.neuron];
      e[3] = below.decay1_at[q.neuron];
      n_first += first_block ? 1 : 0;
      n_other += first_block ? 0 : 1;
    }
    // A spike's terms t_begin..t_end (a spike's gradient column and weight
    // column are contiguous).
    const auto run = [&](const double* e, int t_begin, int t_end) {
      const auto j = static_cast<int>(e[0]);
      const auto step = static_cast<int>(e[1]);
      const double r0 = e[2], r1 = e[3];
      Scalar* g_col = layer(l).col(j).data();
      const Scalar* w_col = w.col(j).data();
      double adj = 0.0;
      for (int t = t_begin; t < t_end; ++t) {
        const double* c = terms + kTerms * t;
        const int n = static_cast<int>(c[1]);
        if (step >= n) continue;
        const int k = n - 1 - step;
        const double e0 = model.Decay0Pow(k) * r0, e1 = model.Decay1Pow(k) * r1;
        const bool last = k == 0;
        const double k0 = last ? c[4] : c[2], k1 = last ? c[5] : c[3];
        const auto i = static_cast<int>(c[0]);
        g_col[i] -= static_cast<Scalar>(k0 * e0 - k1 * e1);
        adj += static_cast<double>(w_col[i]) * (k1 * inv_tau1 * e1 - k0 * inv_tau0 * e0);
      }
      pre_adjoint[j] += adj;
    };
    for (int q = 0; q < n_first; ++q) run(list + 4 * q, 0, split);
    for (int q = 0; q < n_other; ++q) run(list + 4 * (cap - 1 - q), split, n_terms);
  }
}

}  // namespace

void AccumulateSpikeTimeGradient(const LifModel& model, const Network& net, NetworkState& s,
                                 const Eigen::Ref<const Eigen::VectorXd>& dloss_dt,
                                 std::vector<Weights>& grads) {
  assert(grads.size() == net.layers.size());
  DenseInput input{grads[0]};
  Accumulate(
      model, net, s, dloss_dt, input, [&](std::size_t l) -> Weights& { return grads[l]; }, ColumnPush{},
      TopBlocks{});
}

void AccumulateSpikeTimeGradient(const LifModel& model, const Network& net, NetworkState& s,
                                 const Eigen::Ref<const Eigen::VectorXd>& dloss_dt, SparseColumns& first,
                                 std::span<Weights> upper, const ColumnPush& push, const TopBlocks& blocks) {
  assert(upper.size() + 1 == net.layers.size());
  assert(first.rows() == net.layers[0].rows() && first.cols() == net.layers[0].cols());
  assert(blocks.rows < 0 || (blocks.rows <= net.layers.back().rows() && blocks.cols <= net.layers.back().cols()));
  Accumulate(
      model, net, s, dloss_dt, first, [&](std::size_t l) -> Weights& { return upper[l - 1]; }, push, blocks);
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
