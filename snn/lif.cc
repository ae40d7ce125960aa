#include "snn/lif.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "snn/param_checks.h"

namespace spikefly::snn {
namespace {

using check::Positive;
using check::Reject;

// Steps from a reset to the next spike of a neuron driven at i_dc, by the
// same recurrence the simulation runs, so the two can never disagree.
int GridInterspikeSteps(const LifParams& p, double dc_decay) {
  double v = p.v_reset;
  for (int k = 1; k < 1'000'000; ++k) {
    v = p.i_dc + (v - p.i_dc) * dc_decay;
    if (v > p.theta) return k;
  }
  return -1;
}

}  // namespace

// Time constants beyond this (about 2.8 hours) are mistakes, and their
// exponentials lose all precision.
constexpr double kMaxTimeConstantMs = 1e7;

void Validate(const LifParams& p) {
  Positive("dt_ms", p.dt_ms);
  if (p.dt_ms < 1e-3) Reject("dt_ms", p.dt_ms, "must be at least 0.001 ms (one microsecond)");
  Positive("tau0_ms", p.tau0_ms);
  if (p.tau0_ms > kMaxTimeConstantMs) Reject("tau0_ms", p.tau0_ms, "must be at most 1e7 ms");
  Positive("theta", p.theta);
  if (!std::isfinite(p.v_reset) || p.v_reset >= 0.0)
    Reject("v_reset", p.v_reset, "must be a finite number < 0");
  Positive("tau_r_ms", p.tau_r_ms);
  if (p.tau_r_ms > kMaxTimeConstantMs) Reject("tau_r_ms", p.tau_r_ms, "must be at most 1e7 ms");
  if (!std::isfinite(p.i_dc) || p.i_dc <= p.theta) {
    std::ostringstream why;
    why << "must exceed theta = " << p.theta << ", else a driven input never fires";
    Reject("i_dc", p.i_dc, why.str());
  }
  Positive("window_ms", p.window_ms);
  if (p.window_ms < p.dt_ms) Reject("window_ms", p.window_ms, "must be at least one step (dt_ms)");
  if (p.window_ms / p.dt_ms > 1e7) Reject("window_ms", p.window_ms, "must be at most 1e7 steps");
  Positive("tau_v_ms", p.tau_v_ms);
  if (p.tau_v_ms > kMaxTimeConstantMs) Reject("tau_v_ms", p.tau_v_ms, "must be at most 1e7 ms");
  Positive("min_slope_per_ms", p.min_slope_per_ms);

  // Rising period against the interspike interval on the step grid.
  const double tau1 = p.tau0_ms / 4.0;
  const double rise = p.tau0_ms * tau1 / (p.tau0_ms - tau1) * std::log(p.tau0_ms / tau1);
  const int isi_steps = GridInterspikeSteps(p, std::exp(-p.dt_ms / p.tau_r_ms));
  const double isi = isi_steps * p.dt_ms;
  if (isi_steps < 0 || rise <= isi) {
    std::ostringstream why;
    why << "kernel rising period s* = " << rise << " ms must be longer than the input "
        << "interspike interval " << isi << " ms (tau_r_ms = " << p.tau_r_ms
        << ", i_dc = " << p.i_dc << "), else first-spike time jumps with the weights";
    Reject("tau0_ms", p.tau0_ms, why.str());
  }
}

LifModel::LifModel(const LifParams& p) : params_(p) {
  Validate(p);
  const double tau0 = p.tau0_ms;
  const double tau1 = tau1_ms();
  rise_ms_ = tau0 * tau1 / (tau0 - tau1) * std::log(tau0 / tau1);
  kappa_ = std::exp(-rise_ms_ / tau0) - std::exp(-rise_ms_ / tau1);
  decay0_ = std::exp(-p.dt_ms / tau0);
  decay1_ = std::exp(-p.dt_ms / tau1);
  dc_decay_ = std::exp(-p.dt_ms / p.tau_r_ms);
  isi_ms_ = p.tau_r_ms * std::log((p.i_dc - p.v_reset) / (p.i_dc - p.theta));
  isi_steps_ = GridInterspikeSteps(p, dc_decay_);
  window_steps_ = static_cast<int>(std::llround(p.window_ms / p.dt_ms));
  for (int k = 0; k <= window_steps_ + 1; ++k) {
    kernel_table_.push_back(Kernel(k * p.dt_ms));
    slope_table_.push_back(KernelSlope(k * p.dt_ms));
    decay0_pow_.push_back(std::exp(-k * p.dt_ms / tau0));
    decay1_pow_.push_back(std::exp(-k * p.dt_ms / tau1));
  }
  // The regular train, stepped exactly as a layer steps it.
  double a = 0.0, b = 0.0, vmax = 0.0;
  for (int n = 0; n <= window_steps_; ++n) {
    a *= decay0_;
    b *= decay1_;
    const double v = (a - b) / kappa_;
    vmax = std::max(vmax, v);
    train_v_.push_back(v);
    train_vmax_.push_back(vmax);
    if (n % isi_steps_ == 0) {
      a += 1.0;
      b += 1.0;
    }
    train_a_.push_back(a);
    train_b_.push_back(b);
  }
  double v = p.v_reset;
  dc_after_spike_.push_back(v);
  for (int k = 1; k < isi_steps_; ++k) {
    v = p.i_dc + (v - p.i_dc) * dc_decay_;
    dc_after_spike_.push_back(v);
  }
}

int LifModel::FirstTrainCrossing(double w) const {
  if (!(w > 0.0)) return -1;
  const double target = params_.theta / w;
  // train_vmax_ is non-decreasing: the first n with vmax(n) > target is the
  // first crossing (there vmax(n) = v(n)).
  const auto it = std::upper_bound(train_vmax_.begin() + 1, train_vmax_.begin() + window_steps_, target);
  if (it == train_vmax_.begin() + window_steps_) return -1;
  return static_cast<int>(it - train_vmax_.begin());
}

double LifModel::TrainCrossingMs(double w) const {
  const int n = FirstTrainCrossing(w);
  if (n < 0) return -1.0;
  const double v_prev = w * TrainResponse(n - 1);
  const double v = w * TrainResponse(n);
  return (n - 1 + (params_.theta - v_prev) / (v - v_prev)) * params_.dt_ms;
}

}  // namespace spikefly::snn
