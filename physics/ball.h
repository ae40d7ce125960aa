// The basketball and how it is thrown (paper §4.3): it rests in the
// thrower's hand 3-5 m in front of the UAV (visible, still: no events) until
// a random release time, then leaves at 3-5 m/s (the horizontal speed; the
// vertical component follows from aiming), from up to 2.5 m to either side
// (throws arrive at up to ~40 degrees), aimed through the UAV's initial
// position plus aim noise, or, for a share of harmless throws, to pass
// 0.7-1.5 m beside it; under gravity and optional quadratic drag. The
// paper's easy throws (released at once, from +-1 m, all aimed at the UAV)
// are the config `paper-easy` (docs/scenarios.md).
#ifndef SPIKEFLY_PHYSICS_BALL_H_
#define SPIKEFLY_PHYSICS_BALL_H_

#include <random>
#include <type_traits>

#include <Eigen/Core>

namespace spikefly::physics {

// The ball's body and the distribution of its throws.
struct BallParams {
  double radius_m = 0.123;              // standard basketball
  double mass_kg = 0.6;                 // standard basketball
  double restitution = 0.7;             // bounce (ground and walls)
  double throw_distance_min_m = 3.0;    // release point ahead of the UAV (along x), at least
  double throw_distance_max_m = 5.0;    // release point ahead of the UAV (along x), at most
  double throw_lateral_max_m = 2.5;     // release point sideways, uniform in +-this
  double release_height_min_m = 1.0;    // release height above the ground, at least
  double release_height_max_m = 2.0;    // release height above the ground, at most
  double throw_speed_min_mps = 3.0;     // horizontal speed of the throw, at least
  double throw_speed_max_mps = 5.0;     // horizontal speed of the throw, at most
  double aim_noise_m = 0.1;             // std dev of the aim point around the target (y and z)
  double release_time_min_ms = 300.0;   // the ball rests in the hand until a time uniform in
  double release_time_max_ms = 1500.0;  // [min, max] after the episode's start
  double harmless_fraction = 0.3;       // share of throws aimed to pass beside the UAV
  double harmless_miss_min_m = 0.7;     // ... their aim point is this far to one side, at least
  double harmless_miss_max_m = 1.5;     // ... at most
  bool drag_enabled = true;             // quadratic air drag on the ball
  double drag_coefficient = 0.47;       // of a sphere
  double air_density_kgpm3 = 1.225;     // sea level
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallParams>
void VisitFields(Params& p, Visitor&& v) {
  v("radius_m", p.radius_m, "ball radius (basketball 0.123)");
  v("mass_kg", p.mass_kg, "ball mass (basketball 0.6)");
  v("restitution", p.restitution, "bounce on the ground and walls");
  v("throw_distance_min_m", p.throw_distance_min_m, "release point ahead of the UAV, at least");
  v("throw_distance_max_m", p.throw_distance_max_m, "release point ahead of the UAV, at most");
  v("throw_lateral_max_m", p.throw_lateral_max_m, "release point sideways, uniform in +-this");
  v("release_height_min_m", p.release_height_min_m, "release height above ground, at least");
  v("release_height_max_m", p.release_height_max_m, "release height above ground, at most");
  v("throw_speed_min_mps", p.throw_speed_min_mps, "horizontal speed of the throw, at least");
  v("throw_speed_max_mps", p.throw_speed_max_mps, "horizontal speed of the throw, at most");
  v("aim_noise_m", p.aim_noise_m, "std dev of the aim point around the target (y and z)");
  v("release_time_min_ms", p.release_time_min_ms, "the ball rests in the hand until U[min, max] ms, at least");
  v("release_time_max_ms", p.release_time_max_ms, "the ball rests in the hand until U[min, max] ms, at most");
  v("harmless_fraction", p.harmless_fraction, "share of throws aimed to pass beside the UAV (harmless)");
  v("harmless_miss_min_m", p.harmless_miss_min_m, "a harmless throw's aim point this far to one side, at least");
  v("harmless_miss_max_m", p.harmless_miss_max_m, "a harmless throw's aim point this far to one side, at most");
  v("drag_enabled", p.drag_enabled, "quadratic air drag on the ball");
  v("drag_coefficient", p.drag_coefficient, "drag coefficient of a sphere");
  v("air_density_kgpm3", p.air_density_kgpm3, "air density");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const BallParams& p);

// Quadratic drag constant k of F = -k |v| v (0 with drag off), in kg/m.
double DragConstant(const BallParams& p);

// A throw: where the ball leaves the hand and with which velocity.
struct Throw {
  Eigen::Vector3d p0_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d v0_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d aim_W = Eigen::Vector3d::Zero();  // the point it was aimed through
  double release_ms = 0.0;  // when it leaves the hand (it rests at p0_W until then)
  bool harmless = false;    // aimed to pass beside the target
  double horizontal_speed_mps = 0.0;  // the speed it was thrown at, horizontally
};

// The launch velocity from p0_W that passes through aim_W at the given
// horizontal speed, for gravity g (m/s^2, along -z) and the ball's drag. The
// drag-free solution is closed form; with drag it is refined by shooting with
// the integrator the world uses (step dt_s), so the ball still passes within
// a millimetre or so of aim_W.
Eigen::Vector3d AimThrow(const BallParams& p, double gravity_mps2, double dt_s,
                         const Eigen::Vector3d& p0_W, const Eigen::Vector3d& aim_W,
                         double horizontal_speed_mps);

// Draws a throw at a target (the UAV's initial position) from the
// distributions of p, with rng the episode's generator.
Throw SampleThrow(const BallParams& p, double gravity_mps2, double dt_s,
                  const Eigen::Vector3d& target_W, std::mt19937_64& rng);
// SampleThrow's draws alone (the same numbers from the same rng), without
// aiming: v0_W is zero. Microseconds instead of the aim's shooting.
Throw DrawThrow(const BallParams& p, const Eigen::Vector3d& target_W, std::mt19937_64& rng);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_BALL_H_
