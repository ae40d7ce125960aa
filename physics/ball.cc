#include "physics/ball.h"

#include <cmath>
#include <numbers>

#include "physics/param_checks.h"

namespace spikefly::physics {

void Validate(const BallParams& p) {
  check::Positive("radius_m", p.radius_m);
  check::Positive("mass_kg", p.mass_kg);
  check::InRange("restitution", p.restitution, 0.0, 1.0);
  check::Positive("throw_distance_min_m", p.throw_distance_min_m);
  check::Ordered("throw_distance_max_m", p.throw_distance_min_m, p.throw_distance_max_m);
  if (!std::isfinite(p.throw_distance_max_m))
    check::Reject("throw_distance_max_m", p.throw_distance_max_m, "must be finite");
  check::NonNegative("throw_lateral_max_m", p.throw_lateral_max_m);
  if (!(p.release_height_min_m > p.radius_m) || !std::isfinite(p.release_height_min_m))
    check::Reject("release_height_min_m", p.release_height_min_m,
                  "must be above the ground by more than radius_m");
  check::Ordered("release_height_max_m", p.release_height_min_m, p.release_height_max_m);
  if (!std::isfinite(p.release_height_max_m))
    check::Reject("release_height_max_m", p.release_height_max_m, "must be finite");
  check::Positive("throw_speed_min_mps", p.throw_speed_min_mps);
  check::Ordered("throw_speed_max_mps", p.throw_speed_min_mps, p.throw_speed_max_mps);
  if (!std::isfinite(p.throw_speed_max_mps))
    check::Reject("throw_speed_max_mps", p.throw_speed_max_mps, "must be finite");
  check::NonNegative("aim_noise_m", p.aim_noise_m);
  check::NonNegative("release_time_min_ms", p.release_time_min_ms);
  check::Ordered("release_time_max_ms", p.release_time_min_ms, p.release_time_max_ms);
  if (!std::isfinite(p.release_time_max_ms))
    check::Reject("release_time_max_ms", p.release_time_max_ms, "must be finite");
  check::InRange("harmless_fraction", p.harmless_fraction, 0.0, 1.0);
  check::NonNegative("harmless_miss_min_m", p.harmless_miss_min_m);
  check::Ordered("harmless_miss_max_m", p.harmless_miss_min_m, p.harmless_miss_max_m);
  if (!std::isfinite(p.harmless_miss_max_m))
    check::Reject("harmless_miss_max_m", p.harmless_miss_max_m, "must be finite");
  check::NonNegative("drag_coefficient", p.drag_coefficient);
  check::NonNegative("air_density_kgpm3", p.air_density_kgpm3);
}

double DragConstant(const BallParams& p) {
  if (!p.drag_enabled) return 0.0;
  const double area = std::numbers::pi * p.radius_m * p.radius_m;
  return 0.5 * p.air_density_kgpm3 * p.drag_coefficient * area;
}

namespace {

// Where the world's integrator puts a ball launched at v0 after n steps.
// Same scheme as World: semi-implicit Euler with the velocity started half a
// step back (leapfrog), drag evaluated on the stored velocity.
Eigen::Vector3d Propagate(const Eigen::Vector3d& p0, const Eigen::Vector3d& v0, double g,
                          double k_per_kg, double dt, int n) {
  const Eigen::Vector3d g_W(0.0, 0.0, -g);
  Eigen::Vector3d p = p0;
  Eigen::Vector3d v = v0 - 0.5 * dt * g_W;
  for (int i = 0; i < n; ++i) {
    v += dt * (g_W - k_per_kg * v.norm() * v);
    p += dt * v;
  }
  return p;
}

}  // namespace

Eigen::Vector3d AimThrow(const BallParams& p, double gravity_mps2, double dt_s,
                         const Eigen::Vector3d& p0_W, const Eigen::Vector3d& aim_W,
                         double horizontal_speed_mps) {
  const Eigen::Vector3d d = aim_W - p0_W;
  const double horizontal = std::hypot(d.x(), d.y());
  const double t = horizontal / horizontal_speed_mps;
  Eigen::Vector3d v0(d.x() / t, d.y() / t, d.z() / t + 0.5 * gravity_mps2 * t);
  const double k_per_kg = DragConstant(p) / p.mass_kg;
  if (k_per_kg == 0.0) return v0;
  // Shooting: the miss at the arrival step, spread over the flight, corrects v0.
  const int n = static_cast<int>(std::lround(t / dt_s));
  const double t_grid = n * dt_s;
  for (int iter = 0; iter < 6; ++iter) {
    const Eigen::Vector3d miss = aim_W - Propagate(p0_W, v0, gravity_mps2, k_per_kg, dt_s, n);
    v0 += miss / t_grid;
    if (miss.norm() < 1e-5) break;
  }
  return v0;
}

Throw DrawThrow(const BallParams& p, const Eigen::Vector3d& target_W, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> distance(p.throw_distance_min_m, p.throw_distance_max_m);
  std::uniform_real_distribution<double> lateral(-p.throw_lateral_max_m, p.throw_lateral_max_m);
  std::uniform_real_distribution<double> height(p.release_height_min_m, p.release_height_max_m);
  std::uniform_real_distribution<double> speed(p.throw_speed_min_mps, p.throw_speed_max_mps);
  std::normal_distribution<double> noise(0.0, 1.0);
  Throw out;
  // Draw in a fixed order (argument evaluation order is unspecified).
  const double dx = distance(rng);
  const double dy = lateral(rng);
  const double z = height(rng);
  const double s = speed(rng);
  const double ny = noise(rng);
  const double nz = noise(rng);
  // Drawn after the paper's six, so its throws keep their streams.
  std::uniform_real_distribution<double> release(p.release_time_min_ms, p.release_time_max_ms);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> miss(p.harmless_miss_min_m, p.harmless_miss_max_m);
  const double release_ms = release(rng);
  const bool harmless = unit(rng) < p.harmless_fraction;
  const double side = unit(rng) < 0.5 ? 1.0 : -1.0;
  const double miss_m = miss(rng);
  out.p0_W = Eigen::Vector3d(target_W.x() + dx, target_W.y() + dy, z);
  out.aim_W = target_W + p.aim_noise_m * Eigen::Vector3d(0.0, ny, nz);
  if (harmless) out.aim_W.y() += side * miss_m;
  out.release_ms = release_ms;
  out.harmless = harmless;
  out.horizontal_speed_mps = s;
  return out;
}

Throw SampleThrow(const BallParams& p, double gravity_mps2, double dt_s,
                  const Eigen::Vector3d& target_W, std::mt19937_64& rng) {
  Throw out = DrawThrow(p, target_W, rng);
  out.v0_W = AimThrow(p, gravity_mps2, dt_s, out.p0_W, out.aim_W, out.horizontal_speed_mps);
  return out;
}

}  // namespace spikefly::physics
