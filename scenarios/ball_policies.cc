#include "scenarios/ball_policies.h"

#include <cmath>
#include <stdexcept>

namespace spikefly::scenarios {

void RandomPolicy::Reset(std::uint64_t seed) {
  rng_.seed(seed);
  action_ = BallAction::kHover;
}

BallAction RandomPolicy::Act(const BallObservation& obs, const BallInfo&) {
  if (obs.frame_ready) {
    std::uniform_int_distribution<int> pick(0, kBallActionCount - 1);
    action_ = static_cast<BallAction>(pick(rng_));
  }
  return action_;
}

OraclePolicy::OraclePolicy(const BallAvoidanceParams& p, double margin_m)
    : gravity_mps2_(p.world.gravity_mps2),
      reach_y_m_(p.ball.radius_m + 0.5 * p.uav.span_m + margin_m),
      reach_z_m_(p.ball.radius_m + 0.5 * p.uav.height_m + margin_m),
      depth_m_(p.ball.radius_m + 0.5 * p.uav.span_m) {}

BallAction OraclePolicy::Act(const BallObservation&, const BallInfo& info) {
  const Eigen::Vector3d& pb = info.ball.p_W;
  const Eigen::Vector3d& vb = info.ball.v_W;
  const Eigen::Vector3d& pu = info.uav.p_W;
  // Ball moving towards the UAV and not yet past its rear face.
  bool threat = false;
  double centre_y = pb.y();
  if (vb.x() < -1e-6 && pb.x() >= pu.x() - depth_m_) {
    // Sample the passage through the UAV's depth: front face, centre, rear face.
    for (const double dx : {depth_m_, 0.0, -depth_m_}) {
      const double t = std::max(0.0, (pu.x() + dx - pb.x()) / vb.x());
      const double y = pb.y() + vb.y() * t;
      const double z = pb.z() + vb.z() * t - 0.5 * gravity_mps2_ * t * t;
      if (dx == 0.0) centre_y = y;
      if (std::abs(z - pu.z()) < reach_z_m_ && std::abs(y - pu.y()) < reach_y_m_) threat = true;
    }
  }
  if (!threat) {
    dodge_ = BallAction::kHover;
    return dodge_;
  }
  // Away from the crossing (a dead-centre throw: left), and keep to it.
  if (dodge_ == BallAction::kHover) dodge_ = pu.y() >= centre_y ? BallAction::kLeft : BallAction::kRight;
  return dodge_;
}

std::unique_ptr<BallPolicy> MakeBallPolicy(const std::string& name, const BallAvoidanceParams& p) {
  if (name == "hover") return std::make_unique<HoverPolicy>();
  if (name == "random") return std::make_unique<RandomPolicy>();
  if (name == "oracle") return std::make_unique<OraclePolicy>(p);
  throw std::invalid_argument("policy: must be hover, random or oracle (got \"" + name + "\")");
}

}  // namespace spikefly::scenarios
