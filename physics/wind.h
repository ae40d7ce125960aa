// Wind on the UAV (window crossing): a steady wind drawn per episode plus
// gusts, an Ornstein-Uhlenbeck process per axis. The world turns the air
// velocity into a force on the UAV through its linear drag,
//   F = drag_n_per_mps * (v_air - v_uav),
// applied in Bullet with the flight controller's thrust (World::SetWind).
#ifndef SPIKEFLY_PHYSICS_WIND_H_
#define SPIKEFLY_PHYSICS_WIND_H_

#include <random>
#include <type_traits>

#include <Eigen/Core>

namespace spikefly::physics {

// The wind of an episode. Zero everywhere = calm air.
struct WindParams {
  double steady_lateral_max_mps = 2.0;   // steady wind along y, uniform in +-this per episode
  double steady_vertical_max_mps = 2.0;  // steady wind along z, uniform in +-this per episode
  double gust_std_mps = 0.3;             // stationary standard deviation of the gusts (each axis)
  double gust_tau_ms = 500.0;            // correlation time of the gusts
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindParams>
void VisitFields(Params& p, Visitor&& v) {
  v("steady_lateral_max_mps", p.steady_lateral_max_mps, "steady wind along y, uniform in +-this per episode");
  v("steady_vertical_max_mps", p.steady_vertical_max_mps, "steady wind along z, uniform in +-this per episode");
  v("gust_std_mps", p.gust_std_mps, "gusts: stationary standard deviation per axis (Ornstein-Uhlenbeck)");
  v("gust_tau_ms", p.gust_tau_ms, "gusts: correlation time");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const WindParams& p);

// One episode's air velocity. The steady part is drawn at Reset; every Step
// advances the gusts by the exact OU transition over dt:
//   g <- a g + std sqrt(1 - a^2) N(0, 1),  a = exp(-dt / tau),
// started from the stationary distribution.
class Wind {
 public:
  explicit Wind(const WindParams& p = {});
  void Reset(std::mt19937_64& rng);
  void Step(double dt_ms, std::mt19937_64& rng);
  // Air velocity now (world frame; x, the flight direction, stays calm).
  Eigen::Vector3d velocity() const { return steady_ + gust_; }
  Eigen::Vector3d steady() const { return steady_; }
  bool calm() const { return calm_; }

 private:
  WindParams params_;
  bool calm_ = true;
  Eigen::Vector3d steady_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d gust_ = Eigen::Vector3d::Zero();
  double last_dt_ms_ = -1.0;
  double a_ = 0.0, b_ = 0.0;  // OU transition for last_dt_ms_, computed once
};

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_WIND_H_
