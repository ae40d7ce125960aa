#include "physics/uav.h"

#include "physics/param_checks.h"

namespace spikefly::physics {
namespace {

Eigen::Vector3d ClipNorm(const Eigen::Vector3d& x, double max_norm) {
  const double n = x.norm();
  return n > max_norm ? Eigen::Vector3d(x * (max_norm / n)) : x;
}

}  // namespace

void Validate(const UavParams& p, double dt_s) {
  check::Positive("mass_kg", p.mass_kg);
  check::Positive("span_m", p.span_m);
  check::Positive("height_m", p.height_m);
  check::Positive("max_speed_mps", p.max_speed_mps);
  check::Positive("max_accel_mps2", p.max_accel_mps2);
  check::Positive("velocity_gain_per_s", p.velocity_gain_per_s);
  if (p.velocity_gain_per_s * dt_s > 1.0)
    check::Reject("velocity_gain_per_s", p.velocity_gain_per_s,
                  "times the physics step must be <= 1, else the velocity loop overshoots");
  check::Positive("position_gain_per_s", p.position_gain_per_s);
  check::InRange("drag_n_per_mps", p.drag_n_per_mps, 0.0, 100.0);
  if (!(p.camera_forward_m > 0.5 * p.span_m) || !std::isfinite(p.camera_forward_m))
    check::Reject("camera_forward_m", p.camera_forward_m,
                  "must put the camera outside the body (> span_m / 2)");
}

Eigen::Vector3d ControlAcceleration(const UavParams& p, const Eigen::Vector3d& p_W,
                                    const Eigen::Vector3d& v_W, const UavCommand& cmd) {
  Eigen::Vector3d v_aim = cmd.v_ref_W;
  for (int i = 0; i < 3; ++i)
    if (cmd.hold_position[static_cast<std::size_t>(i)])
      v_aim[i] = p.position_gain_per_s * (cmd.p_ref_W[i] - p_W[i]);
  v_aim = ClipNorm(v_aim, p.max_speed_mps);
  return ClipNorm(p.velocity_gain_per_s * (v_aim - v_W), p.max_accel_mps2);
}

}  // namespace spikefly::physics
