// The improved leaky integrate-and-fire neuron of Lu et al. (2022), §2, with
// the discretisation of docs/design.md §1: time advances in steps of dt_ms; at step
// n a spike-driven neuron sums the kernel contributions K((n - m) * dt) of the
// spikes it received at steps m < n and fires when V exceeds theta.
#ifndef SPIKEFLY_SNN_LIF_H_
#define SPIKEFLY_SNN_LIF_H_

#include <cmath>
#include <string>
#include <type_traits>
#include <vector>

namespace spikefly::snn {

// Timing semantics of a spiking network (docs/design.md §1, Table 1). Everything a
// reader of exported weights needs to rebuild the same network.
struct LifParams {
  double dt_ms = 1.0;         // simulation step
  double tau0_ms = 150.0;     // membrane integration constant (tau1 = tau0 / 4)
  double theta = 2.0;         // firing threshold
  double v_reset = -5.0;      // membrane potential right after a spike (< 0)
  double tau_r_ms = 50.0;     // time constant of the DC regression towards the stimulus
  double i_dc = 15.0;         // DC level of a driven input neuron
  double window_ms = 560.0;   // length of one decision window
  double tau_v_ms = 1000.0;   // decoding constant: value = exp(-t* / tau_v)
  double min_slope_per_ms = 1e-3;  // gradient guard: smallest dV/dt used at a crossing
};

// Calls v(name, field, comment) for every field of p, in declaration order.
// The one list of names that JSON, the CLI and the REST API share.
template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, LifParams>
void VisitFields(Params& p, Visitor&& v) {
  v("dt_ms", p.dt_ms, "simulation step");
  v("tau0_ms", p.tau0_ms, "membrane integration constant (tau1 = tau0/4)");
  v("theta", p.theta, "firing threshold");
  v("v_reset", p.v_reset, "membrane potential right after a spike");
  v("tau_r_ms", p.tau_r_ms, "DC regression time constant");
  v("i_dc", p.i_dc, "DC level of a driven input neuron");
  v("window_ms", p.window_ms, "decision window");
  v("tau_v_ms", p.tau_v_ms, "decoding constant: value = exp(-t*/tau_v)");
  v("min_slope_per_ms", p.min_slope_per_ms,
    "gradient guard: smallest dV/dt used when differentiating a crossing");
}

// Throws std::invalid_argument whose message starts with "<field>: " when p
// is not a usable configuration. Besides the ranges of single fields this
// rejects a kernel rising period that is not longer than the input
// interspike interval: first-spike time would then jump with the weights
// (paper, Fig. 3).
void Validate(const LifParams& p);

// The neuron model: validated parameters and the constants derived from them,
// computed once. Immutable; shared read-only by every thread.
class LifModel {
 public:
  // Validates p (see Validate) and derives the constants.
  explicit LifModel(const LifParams& p);

  const LifParams& params() const { return params_; }

  double tau1_ms() const { return params_.tau0_ms / 4.0; }
  // Normaliser of the kernel: max_s exp(-s/tau0) - exp(-s/tau1).
  double kappa() const { return kappa_; }
  // Time of the kernel's peak, the "rising period" s*.
  double rise_ms() const { return rise_ms_; }
  // Per-step decay factors of the two kernel traces and of the DC part.
  double decay0() const { return decay0_; }
  double decay1() const { return decay1_; }
  double dc_decay() const { return dc_decay_; }
  // Interspike interval of a driven input neuron: the closed form
  // tau_r * ln((I - V_reset) / (I - theta)) and its value on the step grid.
  double isi_ms() const { return isi_ms_; }
  int isi_steps() const { return isi_steps_; }
  // Number of steps of a decision window (steps 0 .. window_steps - 1).
  int window_steps() const { return window_steps_; }

  // Kernel K(s) for s > 0 (0 otherwise), peak 1 at s = rise_ms().
  double Kernel(double s_ms) const {
    if (s_ms <= 0.0) return 0.0;
    return (std::exp(-s_ms / params_.tau0_ms) - std::exp(-s_ms / tau1_ms())) / kappa_;
  }
  // dK/ds for s > 0 (0 otherwise), per ms.
  double KernelSlope(double s_ms) const {
    if (s_ms <= 0.0) return 0.0;
    return (std::exp(-s_ms / tau1_ms()) / tau1_ms() -
            std::exp(-s_ms / params_.tau0_ms) / params_.tau0_ms) /
           kappa_;
  }
  // K(k * dt) and K'(k * dt) for 0 <= k <= window_steps() + 1, tabulated once:
  // on-grid spike ages need no exp().
  double KernelAtSteps(int k) const { return kernel_table_[static_cast<std::size_t>(k)]; }
  double KernelSlopeAtSteps(int k) const { return slope_table_[static_cast<std::size_t>(k)]; }
  // exp(-k dt / tau0) and exp(-k dt / tau1) for 0 <= k <= window_steps() + 1:
  // a trace k steps after an event, without stepping (event-driven windows).
  double Decay0Pow(int k) const { return decay0_pow_[static_cast<std::size_t>(k)]; }
  double Decay1Pow(int k) const { return decay1_pow_[static_cast<std::size_t>(k)]; }
  const double* decay0_pow() const { return decay0_pow_.data(); }
  const double* decay1_pow() const { return decay1_pow_.data(); }
  // exp(-age / tau0) and exp(-age / tau1) for a spike age 0 <= age <= dt (an
  // interpolated spike seen at the end of its step), to double precision
  // without calling exp() when age / tau is small.
  double SubstepDecay0(double age_ms) const { return ExpNeg(age_ms / params_.tau0_ms); }
  double SubstepDecay1(double age_ms) const { return ExpNeg(age_ms / tau1_ms()); }
  // The same from the first: exp(-age / tau1) = exp(-age / tau0)^4.
  static double SubstepDecay1From0(double decay0) {
    const double d2 = decay0 * decay0;
    return d2 * d2;
  }
  // Response to one regular input train (spikes at steps 0, isi, 2 isi, ...)
  // through weight 1, for 0 <= n <= window_steps(): the potential tested at
  // step n, its running maximum, and the two traces after step n.
  double TrainResponse(int n) const { return train_v_[static_cast<std::size_t>(n)]; }
  double TrainResponseMax(int n) const { return train_vmax_[static_cast<std::size_t>(n)]; }
  double TrainTrace0(int n) const { return train_a_[static_cast<std::size_t>(n)]; }
  double TrainTrace1(int n) const { return train_b_[static_cast<std::size_t>(n)]; }
  const double* train_response() const { return train_v_.data(); }
  const double* train_response_max() const { return train_vmax_.data(); }
  // First step n >= 1 of the window at which w * TrainResponse(n) > theta,
  // or -1 (w <= 0 never fires).
  int FirstTrainCrossing(double w) const;
  // The same crossing, linearly interpolated (ms), or -1.
  double TrainCrossingMs(double w) const;
  // DC potential of a driven input k steps after it fired (0 <= k < isi).
  double DcAfterSpike(int k) const { return dc_after_spike_[static_cast<std::size_t>(k)]; }
  // Decoded value of a first spike at t_ms; 0 for a silent neuron (t < 0).
  double Decode(double t_ms) const { return t_ms < 0.0 ? 0.0 : std::exp(-t_ms / params_.tau_v_ms); }

 private:
  // exp(-x) for x >= 0: a Taylor polynomial to x^7 below 0.02 (error < 6e-17), else std::exp.
  static double ExpNeg(double x) {
    if (!(x < 0.02)) return std::exp(-x);
    constexpr double kInv[] = {0.0, 1.0, 1.0 / 2, 1.0 / 3, 1.0 / 4, 1.0 / 5, 1.0 / 6, 1.0 / 7};
    double r = 1.0;
    for (int k = 7; k >= 1; --k) r = 1.0 - x * kInv[k] * r;
    return r;
  }

  LifParams params_;
  double kappa_ = 0.0;
  double rise_ms_ = 0.0;
  double decay0_ = 0.0;
  double decay1_ = 0.0;
  double dc_decay_ = 0.0;
  double isi_ms_ = 0.0;
  int isi_steps_ = 0;
  int window_steps_ = 0;
  std::vector<double> kernel_table_;
  std::vector<double> slope_table_;
  std::vector<double> decay0_pow_, decay1_pow_;
  std::vector<double> train_v_, train_vmax_, train_a_, train_b_;
  std::vector<double> dc_after_spike_;
};

}  // namespace spikefly::snn

#endif  // SPIKEFLY_SNN_LIF_H_
