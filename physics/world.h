// A Bullet world for one episode: ground, the UAV, the ball, the wall. Bullet
// stays behind this header: callers see Eigen vectors, our parameter structs
// and a geometry snapshot. A world is created fresh for every episode (Bullet
// is deterministic only then) and advances in fixed steps of dt_ms through
// stepSimulation(dt, 1, dt).
#ifndef SPIKEFLY_PHYSICS_WORLD_H_
#define SPIKEFLY_PHYSICS_WORLD_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <type_traits>

#include <Eigen/Core>

#include "physics/ball.h"
#include "physics/geometry.h"
#include "physics/uav.h"
#include "physics/wall.h"

namespace spikefly::physics {

// Settings of the world itself.
struct WorldParams {
  double dt_ms = 1.0;               // fixed physics step (the network shares this clock)
  double gravity_mps2 = 9.81;       // magnitude of gravity, along -z
  double ground_restitution = 0.6;  // bounce of the ground
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WorldParams>
void VisitFields(Params& p, Visitor&& v) {
  v("dt_ms", p.dt_ms, "fixed physics step (shared with the network clock)");
  v("gravity_mps2", p.gravity_mps2, "magnitude of gravity, along -z");
  v("ground_restitution", p.ground_restitution, "bounce of the ground");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const WorldParams& p);

// Position and velocity of a body in the world frame W (x forward, y left, z up).
struct BodyState {
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
};

// Which pairs of bodies touch (penetration depth >= 0).
struct Contacts {
  bool uav_ball = false;
  bool uav_wall = false;
  bool uav_ground = false;
  bool ball_ground = false;
  bool ball_wall = false;
  bool any() const { return uav_ball || uav_wall || uav_ground || ball_ground || ball_wall; }
};

// What a Bullet ray test hit.
enum class BodyKind { kNone, kGround, kUav, kBall, kWall };
struct RayHit {
  double distance_m = 0.0;  // from the ray's start
  BodyKind body = BodyKind::kNone;
};

// One episode's physical world. Not thread-safe; each episode owns its own.
class World {
 public:
  // Validates p and creates an empty world with the ground plane z = 0.
  explicit World(const WorldParams& p);
  ~World();
  World(World&&) noexcept;
  World& operator=(World&&) noexcept;
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  const WorldParams& params() const { return params_; }
  double dt_s() const { return params_.dt_ms * 1e-3; }

  // Adds the UAV (at most one) at rest at p_W, holding that position, its
  // body turned by yaw_rad about +z (the heading; its attitude loop holds it).
  void AddUav(const UavParams& p, const Eigen::Vector3d& p_W, double yaw_rad = 0.0);
  // The UAV's heading (about +z, 0: facing +x).
  double uav_yaw_rad() const;
  // Adds the ball (at most one) at p_W with velocity v_W at time now.
  void AddBall(const BallParams& p, const Eigen::Vector3d& p_W, const Eigen::Vector3d& v_W);
  // Adds the wall (at most one) with its window centred at window_yz.
  void AddWall(const WallParams& p, const Eigen::Vector2d& window_yz);

  bool has_uav() const;
  bool has_ball() const;
  bool has_wall() const;

  // The reference the UAV's flight controller tracks from the next step on.
  void SetUavCommand(const UavCommand& cmd);
  const UavCommand& uav_command() const;
  // The air velocity from the next step on: the UAV feels
  // drag_n_per_mps * (v_air - v_uav) (physics/wind.h).
  void SetWind(const Eigen::Vector3d& v_air_W);

  // Advances one fixed step: flight controller, wind and drag forces, Bullet's
  // step, then contact detection.
  void Step();

  std::int64_t steps() const;
  double time_ms() const { return static_cast<double>(steps()) * params_.dt_ms; }

  BodyState uav() const;
  // The ball's velocity is reported at the same instant as its position.
  BodyState ball() const;
  // Overwrites the ball's state (tests; injecting a diverged state).
  void SetBallState(const Eigen::Vector3d& p_W, const Eigen::Vector3d& v_W);
  // The UAV's camera position (camera_forward_m ahead of its centre, along its heading).
  Eigen::Vector3d camera_W() const;

  // Contacts found in the last step, and whether each pair ever touched.
  const Contacts& contacts() const;
  const Contacts& contacts_ever() const;
  // True when every body's position and velocity are finite.
  bool finite() const;

  // Every visible body now (not the UAV, which carries the camera).
  void Snapshot(Scene& scene) const;
  // Bullet's own closest-hit ray test from `from` to `to` (the UAV excluded).
  std::optional<RayHit> RayTest(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;

 private:
  struct Impl;
  WorldParams params_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_WORLD_H_
