#include "physics/wind.h"

#include <cmath>

#include "physics/param_checks.h"

namespace spikefly::physics {

void Validate(const WindParams& p) {
  check::InRange("steady_lateral_max_mps", p.steady_lateral_max_mps, 0.0, 20.0);
  check::InRange("steady_vertical_max_mps", p.steady_vertical_max_mps, 0.0, 20.0);
  check::InRange("gust_std_mps", p.gust_std_mps, 0.0, 10.0);
  check::InRange("gust_tau_ms", p.gust_tau_ms, 1.0, 1e6);
}

Wind::Wind(const WindParams& p) : params_(p) {
  Validate(p);
  calm_ = p.steady_lateral_max_mps == 0.0 && p.steady_vertical_max_mps == 0.0 && p.gust_std_mps == 0.0;
}

void Wind::Reset(std::mt19937_64& rng) {
  steady_.setZero();
  gust_.setZero();
  if (calm_) return;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  steady_.y() = params_.steady_lateral_max_mps * u(rng);
  steady_.z() = params_.steady_vertical_max_mps * u(rng);
  std::normal_distribution<double> n(0.0, params_.gust_std_mps);
  if (params_.gust_std_mps > 0.0) {
    gust_.y() = n(rng);
    gust_.z() = n(rng);
  }
}

void Wind::Step(double dt_ms, std::mt19937_64& rng) {
  if (params_.gust_std_mps == 0.0) return;
  if (dt_ms != last_dt_ms_) {
    last_dt_ms_ = dt_ms;
    a_ = std::exp(-dt_ms / params_.gust_tau_ms);
    b_ = params_.gust_std_mps * std::sqrt(1.0 - a_ * a_);
  }
  std::normal_distribution<double> n(0.0, 1.0);
  gust_.y() = a_ * gust_.y() + b_ * n(rng);
  gust_.z() = a_ * gust_.z() + b_ * n(rng);
}

}  // namespace spikefly::physics
