// Ball avoidance (docs/design.md §4, paper §4.3): a hovering UAV, a basketball
// thrown at it, a 31 fps camera whose frames are differentially coded into
// events. Physics and the network share the 1 ms clock: one Step is one
// physics step, and a new frame arrives every 1000/31 ms.
#ifndef SPIKEFLY_SCENARIOS_BALL_AVOIDANCE_H_
#define SPIKEFLY_SCENARIOS_BALL_AVOIDANCE_H_

#include <cstdint>
#include <optional>
#include <random>
#include <span>
#include <type_traits>
#include <vector>

#include <opencv2/core.hpp>

#include "physics/ball.h"
#include "physics/camera.h"
#include "physics/events.h"
#include "physics/geometry.h"
#include "physics/uav.h"
#include "physics/world.h"
#include "scenarios/step_result.h"

namespace spikefly::scenarios {

// The UAV's moves: fly left (+y) or right (-y) at the speed limit, hover
// (lateral velocity 0, where it is), or home: fly back to the start and hold
// it (ReturnToStart: the flight controller's return-to-home, the same law
// the blind policies and the oracle fly back with). Altitude and forward
// position are held. An agent with 3 actor outputs uses the first three.
enum class BallAction : int { kLeft = 0, kRight = 1, kHover = 2, kHome = 3 };
inline constexpr int kBallActionCount = 4;
const char* BallActionName(BallAction a);

// Return to home for a UAV at lateral offset y_m from its start moving at
// v_mps: towards the start at the speed limit until its stopping distance
// (at max_accel_mps2) reaches it, then hover; closer than settle_m: hover.
// Uses the UAV's own state only (what its flight controller knows).
BallAction ReturnToStart(const physics::UavParams& uav, double y_m, double v_mps, double settle_m = 0.01);

// Episode set-up and limits.
struct BallEpisodeParams {
  double altitude_m = 1.5;         // UAV start altitude (held by the flight controller)
  double time_limit_ms = 4000.0;   // the episode is truncated after this
  double after_outcome_ms = 1000.0;  // the episode goes on this long after the ball passed or landed
  double stay_radius_m = 0.2;      // a UAV that never left this radius "stayed" (stay_rate_harmless)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallEpisodeParams>
void VisitFields(Params& p, Visitor&& v) {
  v("altitude_m", p.altitude_m, "UAV start altitude (held)");
  v("time_limit_ms", p.time_limit_ms, "the episode is truncated after this");
  v("after_outcome_ms", p.after_outcome_ms,
    "the episode goes on this long after the ball passed or landed (flying back pays)");
  v("stay_radius_m", p.stay_radius_m, "a UAV that never left this radius of its start stayed");
}

// Reward (docs/design.md §4): each step earns survival_reward_per_s * dt *
// r_base(d) with r_base(d) = exp(-d / distance_decay_m), d the UAV's distance
// from its start; a hit earns -hit_penalty_factor times the reward gathered
// so far, so a factor >= 1 cancels the whole episode's reward.
struct BallRewardParams {
  double survival_reward_per_s = 1.0;  // reward per second survived at the start position
  double distance_decay_m = 0.5;       // r_base(d) = exp(-d / distance_decay_m)
  double hit_penalty_factor = 2.0;     // a hit earns -factor * (reward so far); >= 1 cancels it
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallRewardParams>
void VisitFields(Params& p, Visitor&& v) {
  v("survival_reward_per_s", p.survival_reward_per_s, "reward per second survived at the start");
  v("distance_decay_m", p.distance_decay_m, "r_base(d) = exp(-d / distance_decay_m)");
  v("hit_penalty_factor", p.hit_penalty_factor, "a hit earns -factor * reward so far (>= 1)");
}

// The ball task's camera: the default one pitched up 20 degrees (not 30), so
// that a ball resting in the hand 1 m high and 3 m ahead is in view.
inline physics::CameraParams BallCamera() {
  physics::CameraParams c;
  c.pitch_deg = 20.0;
  return c;
}

// Everything that configures the scenario, one struct per component.
struct BallAvoidanceParams {
  physics::WorldParams world;
  physics::UavParams uav;
  physics::BallParams ball;
  physics::CameraParams camera = BallCamera();  // 64x48, 31 fps, pitched up 20 degrees
  physics::EventParams events;
  BallEpisodeParams episode;
  BallRewardParams reward;
};

// Calls v(group_name, group_struct) for each component struct.
template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallAvoidanceParams>
void VisitGroups(Params& p, Visitor&& v) {
  v("world", p.world);
  v("uav", p.uav);
  v("ball", p.ball);
  v("camera", p.camera);
  v("events", p.events);
  v("episode", p.episode);
  v("reward", p.reward);
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const BallAvoidanceParams& p);

// The first version's throws, `paper-easy` (docs/configs/ball_paper_easy.json):
// released at once from +-1 m, all aimed at the UAV, the episode ends when
// the ball passes or lands, the camera pitched 30 degrees.
BallAvoidanceParams PaperEasyBallParams();

// What the agent sees: the events of the newest frame. The span points into
// the environment and stays valid until the next Step or Reset.
struct BallObservation {
  std::span<const physics::PixelEvent> events;  // pixel index row * width + col, polarity +-1
  double frame_time_ms = 0.0;  // when the newest frame was taken
  int frame_index = 0;         // 0 for the frame taken at Reset
  bool frame_ready = false;    // a new frame was taken in this step (or at Reset)
  double time_ms = 0.0;        // simulated time now
};

// The true state and the outcome so far (for logging, metrics and the oracle).
struct BallInfo {
  bool hit = false;          // the ball touched the UAV (terminated)
  bool released = false;     // the ball has left the hand
  bool harmless = false;     // this throw was aimed to pass beside the UAV
  bool ball_passed = false;  // the ball has passed behind the UAV (success)
  bool ball_landed = false;  // the ball touched the ground first (success)
  bool success = false;      // passed or landed without a hit (the episode ends
                             // after_outcome_ms later, or with a hit)
  double outcome_ms = -1.0;  // when it passed or landed (-1: not yet)
  double max_distance_m = 0.0;  // farthest the UAV has been from its start
  bool non_finite = false;   // the simulation diverged (truncated)
  double distance_m = 0.0;   // UAV from its start
  double episode_return = 0.0;
  physics::BodyState uav;
  physics::BodyState ball;
};

using BallStep = StepResult<BallObservation, BallInfo>;

// One ball-avoidance episode at a time. Buffers are sized at construction:
// Step allocates nothing (Reset builds a fresh Bullet world).
class BallAvoidance {
 public:
  // Validates p.
  explicit BallAvoidance(const BallAvoidanceParams& p = {});

  const BallAvoidanceParams& params() const { return params_; }
  const physics::Camera& camera() const { return camera_; }

  // Starts an episode: a fresh world, a throw drawn from seed, the first
  // frame. The ball rests in the hand until the throw's release_ms.
  BallObservation Reset(std::uint64_t seed);
  // Advances 1 ms holding `action`. Throws std::invalid_argument naming
  // "action" for a value outside the enum, std::logic_error after the
  // episode ended.
  BallStep Step(BallAction action);
  // The same for an action index 0 (left), 1 (right), 2 (hover).
  BallStep Step(int action);

  bool done() const { return done_; }
  // The newest camera frame (CV_8UC1) and the throw of this episode.
  const cv::Mat& frame() const { return frames_[current_]; }
  const physics::Throw& current_throw() const { return throw_; }
  // The true state and outcome after the last Reset or Step.
  const BallInfo& info() const { return last_info_; }
  const Eigen::Vector3d& start_W() const { return start_W_; }
  const physics::World& world() const { return *world_; }
  // Mutable access for tests (e.g. injecting a diverged state).
  physics::World& mutable_world() { return *world_; }

  // r_base(d) of the reward.
  double RewardBase(double distance_m) const;

 private:
  BallObservation Observe(bool frame_ready) const;
  void TakeFrame();
  BallInfo MakeInfo();

  BallAvoidanceParams params_;
  physics::Camera camera_;
  std::optional<physics::World> world_;
  physics::Throw throw_;
  Eigen::Vector3d start_W_ = Eigen::Vector3d::Zero();
  physics::Scene scene_;
  physics::CameraCache camera_cache_;
  cv::Mat frames_[2];
  int current_ = 0;
  std::vector<physics::PixelEvent> events_;
  int frame_index_ = 0;
  double frame_time_ms_ = 0.0;
  bool done_ = true;
  double return_ = 0.0;
  bool released_ = false;
  double outcome_ms_ = -1.0;
  double max_distance_m_ = 0.0;
  BallInfo last_info_;
};

// What an episode of Reset(seed) is expected to last, in ms, from its throw
// alone (no physics, microseconds): the release, the ball's horizontal
// flight to its aim point, then after_outcome_ms, within the time limit. A
// hit ends an episode earlier. For balancing work, not for results.
double ExpectedEpisodeMs(const BallAvoidanceParams& p, std::uint64_t seed);

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_BALL_AVOIDANCE_H_
