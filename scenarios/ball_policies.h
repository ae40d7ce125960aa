// Reference policies for ball avoidance: what a learned agent must beat
// (hover, uniform random) and what shows the task is solvable within the
// speed limit (an oracle that dodges using the true ball state).
#ifndef SPIKEFLY_SCENARIOS_BALL_POLICIES_H_
#define SPIKEFLY_SCENARIOS_BALL_POLICIES_H_

#include <cstdint>
#include <memory>
#include <random>
#include <string>

#include "scenarios/ball_avoidance.h"

namespace spikefly::scenarios {

// A policy picks the action for the next 1 ms step.
class BallPolicy {
 public:
  virtual ~BallPolicy() = default;
  // Called at the start of each episode; seed is that episode's policy seed.
  virtual void Reset(std::uint64_t seed) = 0;
  virtual BallAction Act(const BallObservation& obs, const BallInfo& info) = 0;
};

// Always hovers.
class HoverPolicy final : public BallPolicy {
 public:
  void Reset(std::uint64_t) override {}
  BallAction Act(const BallObservation&, const BallInfo&) override { return BallAction::kHover; }
};

// Draws a uniformly random action at every new camera frame and holds it.
class RandomPolicy final : public BallPolicy {
 public:
  void Reset(std::uint64_t seed) override;
  BallAction Act(const BallObservation& obs, const BallInfo& info) override;

 private:
  std::mt19937_64 rng_;
  BallAction action_ = BallAction::kHover;
};

// Knows the ball's true position and velocity: predicts where the ballistic
// path passes through the UAV's depth and, if it would hit, flies away from
// the crossing at full speed, keeping that direction until the threat is
// gone; otherwise hovers.
class OraclePolicy final : public BallPolicy {
 public:
  explicit OraclePolicy(const BallAvoidanceParams& p, double margin_m = 0.1);
  void Reset(std::uint64_t) override { dodge_ = BallAction::kHover; }
  BallAction Act(const BallObservation& obs, const BallInfo& info) override;

 private:
  double gravity_mps2_;
  double reach_y_m_;  // ball centre closer than this sideways: a hit
  double reach_z_m_;  // ... vertically
  double depth_m_;    // half depth of the UAV plus the ball radius
  BallAction dodge_ = BallAction::kHover;  // the direction chosen for the current threat
};

// "hover", "random" or "oracle"; throws std::invalid_argument naming
// "policy" otherwise.
std::unique_ptr<BallPolicy> MakeBallPolicy(const std::string& name, const BallAvoidanceParams& p);

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_BALL_POLICIES_H_
