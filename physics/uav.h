// The UAV: an F450-class quadrotor modelled as a box whose attitude is held
// level by its (not simulated) attitude loop, so only its translation is
// simulated. A cascaded flight controller turns a position / velocity
// reference into a bounded acceleration, which the world applies as a force.
#ifndef SPIKEFLY_PHYSICS_UAV_H_
#define SPIKEFLY_PHYSICS_UAV_H_

#include <array>
#include <type_traits>

#include <Eigen/Core>

namespace spikefly::physics {

// Body and flight-controller limits of the UAV.
struct UavParams {
  double mass_kg = 1.5;                // take-off mass (F450 class)
  double span_m = 0.45;                // width and depth of the body's bounding box
  double height_m = 0.12;              // height of the body's bounding box
  double max_speed_mps = 3.0;          // the controller never commands a faster speed
  double max_accel_mps2 = 6.0;         // bound on the commanded acceleration (norm)
  double velocity_gain_per_s = 20.0;   // inner loop: accel = gain * (v_ref - v)
  double position_gain_per_s = 3.0;    // outer loop: v_ref = gain * (p_ref - p) on held axes
  double camera_forward_m = 0.25;      // camera ahead of the body centre (outside the body)
  double drag_n_per_mps = 0.0;         // linear drag against the air (rotor drag): F = k (v_air - v)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, UavParams>
void VisitFields(Params& p, Visitor&& v) {
  v("mass_kg", p.mass_kg, "take-off mass (F450 class)");
  v("span_m", p.span_m, "width and depth of the body's bounding box");
  v("height_m", p.height_m, "height of the body's bounding box");
  v("max_speed_mps", p.max_speed_mps, "the controller never commands a faster speed");
  v("max_accel_mps2", p.max_accel_mps2, "bound on the commanded acceleration (norm)");
  v("velocity_gain_per_s", p.velocity_gain_per_s, "inner loop: accel = gain * (v_ref - v)");
  v("position_gain_per_s", p.position_gain_per_s, "outer loop: v_ref = gain * (p_ref - p)");
  v("camera_forward_m", p.camera_forward_m, "camera ahead of the body centre");
  v("drag_n_per_mps", p.drag_n_per_mps, "linear drag against the air (wind): F = k (v_air - v)");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
// dt_s is the physics step: the velocity loop must not overshoot within it
// (velocity_gain_per_s * dt_s <= 1), which is what keeps the speed bounded.
void Validate(const UavParams& p, double dt_s);

// What the flight controller tracks: on each axis (x forward, y left, z up)
// either a position (hold_position) or a velocity.
struct UavCommand {
  Eigen::Vector3d p_ref_W = Eigen::Vector3d::Zero();  // position reference on held axes
  Eigen::Vector3d v_ref_W = Eigen::Vector3d::Zero();  // velocity reference on the other axes
  std::array<bool, 3> hold_position = {true, true, true};
  bool thrust_on = true;  // false: no thrust at all, the UAV is a free body (tests)
};

// The controller's acceleration for a UAV at p_W moving at v_W. The velocity
// it aims for is clipped to max_speed_mps and the acceleration to
// max_accel_mps2; with velocity_gain * dt <= 1 each step moves v towards the
// (clipped) aim without passing it, so |v| never exceeds max_speed_mps in
// free flight. Gravity is compensated by the caller.
Eigen::Vector3d ControlAcceleration(const UavParams& p, const Eigen::Vector3d& p_W,
                                    const Eigen::Vector3d& v_W, const UavCommand& cmd);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_UAV_H_
