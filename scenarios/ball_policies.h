// Reference policies for ball avoidance, on the same throws as a learned
// agent: hover, uniform random, constant left / right, the blind family
// (hover T ms, dodge D ms, fly back; no camera), the best blind policy in
// hindsight, and a planning oracle that knows the ball's true state. A
// learned agent is scored between the best blind policy (0) and the oracle
// (1): score = (R - R_blind_best) / (R_oracle - R_blind_best).
#ifndef SPIKEFLY_SCENARIOS_BALL_POLICIES_H_
#define SPIKEFLY_SCENARIOS_BALL_POLICIES_H_

#include <cstdint>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <type_traits>
#include <vector>

#include "scenarios/ball_avoidance.h"

namespace spikefly::scenarios {

// A policy picks the action for the next 1 ms step.
class BallPolicy {
 public:
  virtual ~BallPolicy() = default;
  // Called at the start of each episode; seed is that episode's policy seed.
  virtual void Reset(std::uint64_t seed) = 0;
  virtual BallAction Act(const BallObservation& obs, const BallInfo& info) = 0;
  // Whether the last action was a fly-back to the start (what `home` flies),
  // for a teacher that labels it `home`.
  virtual bool returning() const { return false; }
};

// Always hovers.
class HoverPolicy final : public BallPolicy {
 public:
  void Reset(std::uint64_t) override {}
  BallAction Act(const BallObservation&, const BallInfo&) override { return BallAction::kHover; }
};

// Always the same action (constant left or right).
class ConstantPolicy final : public BallPolicy {
 public:
  explicit ConstantPolicy(BallAction a) : action_(a) {}
  void Reset(std::uint64_t) override {}
  BallAction Act(const BallObservation&, const BallInfo&) override { return action_; }

 private:
  BallAction action_;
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

// The UAV's lateral flight under the actions (home as the world flies it), with its own flight
// controller (physics::ControlAcceleration) and the world's integrator
// (semi-implicit Euler): what the oracle plans with and what the blind
// search simulates. x and altitude are held at the start, so only the
// offset y from the start and its rate v change.
class UavLateralModel {
 public:
  explicit UavLateralModel(const BallAvoidanceParams& p);
  // One physics step of `a` from (y, v).
  void Step(BallAction a, double& y, double& v) const;
  // "Fly back": the action that returns a UAV at (y, v) to the start and
  // stops there (towards the start until its stopping distance reaches it,
  // then hover): ReturnToStart, what BallAction::kHome flies in the world.
  // Uses the UAV's own state only, no camera.
  BallAction Return(double y, double v) const;
  // Reward of one step at offset y (survival * dt * r_base(|y|)).
  double StepReward(double y) const;
  double dt_ms() const { return dt_ms_; }

 private:
  physics::UavParams uav_;
  Eigen::Vector3d start_W_;
  double dt_s_, dt_ms_, step_reward_, decay_m_;
  double settle_m_ = 0.01;  // closer than this to the start: hover
};

// Plans of the form: hover h ms, dodge (left or right) D ms, hover H ms, fly
// back; flown from rest at the start, their offsets are tabulated once.
struct DodgeProfile {
  int dodge_ms = 0;            // D
  int hold_ms = 0;             // H
  std::vector<double> y_m;     // offset (dodging left) at each ms after the dodge starts, until settled
  std::vector<double> reward;  // prefix sums of the step reward over y_m (size y_m.size() + 1)
  double settled_y_m = 0.0;    // where it rests afterwards
  // Offset at ms k after the dodge began (k < 0: still at the start).
  double Offset(int k) const {
    if (k < 0) return 0.0;
    return k < static_cast<int>(y_m.size()) ? y_m[static_cast<std::size_t>(k)] : settled_y_m;
  }
  // Reward of ms [0, k) after the dodge began.
  double RewardUpTo(int k, double settled_reward) const;
};
std::vector<DodgeProfile> MakeDodgeProfiles(const UavLateralModel& m, std::span<const int> dodge_ms,
                                            std::span<const int> hold_ms);

// Where the ball would be hit-close to the UAV: for each ms of the predicted
// free flight, the band of UAV offsets y that would touch the ball, the
// time the ball passes or lands (the episode then ends after_outcome_ms
// later) and the end of the episode.
struct BallThreat {
  struct Band {
    int k = 0;  // ms from the prediction's start
    double lo_m = 0.0, hi_m = 0.0;  // a UAV offset in (lo, hi) touches the ball
  };
  std::vector<Band> bands;
  int outcome_k = -1;  // ms from the start of the prediction to the pass / landing (-1: beyond the horizon)
  int end_k = 0;       // the episode's end (ms from the prediction's start)
  bool Hits(int k_begin, double y) const;
};
// Predicts the ball's flight from (p_W, v_W) at time now_ms with the world's
// integrator and drag (bounces are not predicted: the landing ends it).
// margin_m widens the bands.
BallThreat PredictThreat(const BallAvoidanceParams& p, const Eigen::Vector3d& p_W, const Eigen::Vector3d& v_W,
                         double now_ms, double margin_m);
// The same threat checked every every_ms ms: one band per group, widened by
// how far the UAV can fly in that time (conservative).
BallThreat Coarsen(const BallThreat& t, int every_ms, double max_speed_mps);

// Settings of the planning oracle.
struct BallOracleParams {
  double margin_m = 0.03;      // safety margin around the UAV's box in its plans
  int dodge_step_ms = 20;      // grid of the dodge durations D
  int dodge_max_ms = 600;      // ... up to this
  int start_step_ms = 5;       // grid of the dodge start h
  int replan_every_frame = 1;  // 1: replan at every camera frame (and at the release)
  int band_ms = 4;             // the ball's path checked in groups of this many ms (conservatively widened)
  int start_lead_ms = 0;       // at rest: start a dodge this much before the latest safe start (0: the latest)
  int escape_when_hit = 0;     // 1: when every plan hits, keep dodging the way it moves (0: the latest hit)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallOracleParams>
void VisitFields(Params& p, Visitor&& v) {
  v("margin_m", p.margin_m, "safety margin around the UAV's box in the oracle's plans");
  v("dodge_step_ms", p.dodge_step_ms, "grid of the oracle's dodge durations");
  v("dodge_max_ms", p.dodge_max_ms, "longest dodge the oracle plans");
  v("start_step_ms", p.start_step_ms, "grid of the oracle's dodge start times");
  v("replan_every_frame", p.replan_every_frame, "1: replan at every camera frame (and at release)");
  v("band_ms", p.band_ms, "the predicted ball path is checked in groups of this many ms (widened to stay safe)");
  v("start_lead_ms", p.start_lead_ms, "at rest: start a dodge this many ms before the latest safe start");
  v("escape_when_hit", p.escape_when_hit, "1: when every plan hits, keep dodging the way it moves (0: the latest hit)");
}
void Validate(const BallOracleParams& p);

// Knows the true ball state. Until the release it hovers (the ball rests
// in the hand). From the release on, at every camera frame, it predicts the
// ball's path and simulates candidate plans with the UAV's own controller
// model: hover; dodge left or right now or later (on a 5 ms grid), for D ms,
// hold H ms, then fly back; or, once off the start, continue / reverse /
// hold / fly back now. It follows the plan of the largest return that
// misses the ball by margin_m.
class OraclePolicy final : public BallPolicy {
 public:
  explicit OraclePolicy(const BallAvoidanceParams& p, const BallOracleParams& o = {});
  void Reset(std::uint64_t) override;
  BallAction Act(const BallObservation& obs, const BallInfo& info) override;
  // Whether the action of the last Act was its plan's fly-back phase
  // (UavLateralModel::Return: what BallAction::kHome flies), for a teacher
  // that labels it `home`.
  bool returning() const override { return returning_; }

 private:
  struct Plan {
    int start_ms = 0;  // ms from now to the dodge (at rest) / 0 (moving)
    int dir = 0;       // +1 left, -1 right, 0 hover throughout
    int dodge_ms = 0, hold_ms = 0;
  };
  void Replan(const BallInfo& info, double now_ms);
  double Simulate(const Plan& plan, double y, double v, const BallThreat& t, bool& hit) const;
  BallAction PlanAction(const Plan& plan, int k, double y, double v) const;

  BallAvoidanceParams p_;
  BallOracleParams o_;
  UavLateralModel model_;
  std::vector<DodgeProfile> profiles_;
  std::vector<int> holds_;
  Plan plan_;
  int plan_k_ = 0;  // ms since the plan was made
  bool released_seen_ = false;
  bool returning_ = false;
};

// Hover T ms, dodge `dir` (+1 left, -1 right) for D ms, fly back; blind: it
// never reads the camera (its own position only, to fly back). D = 0 with
// T = -1: hover throughout; T = 0, D huge: constant left / right.
struct BlindPlan {
  int hover_ms = 0;  // T
  int dir = 1;       // +1 left, -1 right
  int dodge_ms = 0;  // D
  std::string Name() const;
};
class BlindPolicy final : public BallPolicy {
 public:
  BlindPolicy(const BallAvoidanceParams& p, const BlindPlan& plan);
  void Reset(std::uint64_t) override { k_ = 0; }
  BallAction Act(const BallObservation& obs, const BallInfo& info) override;

 private:
  UavLateralModel model_;
  BlindPlan plan_;
  int k_ = 0;
};

// The best blind plan in hindsight on the throws of `seeds` (hover T ms,
// dodge D ms, fly back, T and D on a grid of grid_ms up to max_hover_ms and
// max_dodge_ms, either side; and constant hover / left / right), found by
// simulating the UAV alone once per plan against the throws' predicted
// paths. Returns the plan and its predicted mean return (replay it in the
// real world for the measured one).
struct BlindBest {
  BlindPlan plan;
  bool constant = false;            // hover / left / right throughout
  BallAction constant_action = BallAction::kHover;
  double predicted_return = 0.0;
  int plans_tried = 0;
  std::string Name() const;
};
BlindBest SearchBlindBest(const BallAvoidanceParams& p, std::span<const std::uint64_t> seeds, int grid_ms = 50,
                          int max_hover_ms = 2000, int max_dodge_ms = 1500);

// ---------------------------------------------------------------- seeing, camera only

// The ball's event blob of one frame: every event of a frame is the ball's
// (the ground is uniform sideways and static; only the ball changes the
// image), so the blob is the union of its previous and current discs.
struct BallBlob {
  int events = 0;
  double u_px = 0.0, v_px = 0.0;  // centroid (continuous image coordinates, as Camera::Project's)
  int width_px = 0, height_px = 0;  // bounding box
  bool touches_border = false;      // part of it may be out of view (centroid and size biased)
};
// The blob of one frame's events (events == 0 when there are none).
BallBlob MeasureBlob(std::span<const physics::PixelEvent> events, int width_px, int height_px);

// Settings of the camera-only policy (CameraPolicy): its vision, its ball
// estimator and its planner. Fitted on training throws (docs/results.md,
// "Sixth pass (ball6)").
struct BallCameraParams {
  int min_events = 2;            // a frame's blob counts with at least this many events
  double size_scale = 0.8;       // the ball's diameter: size_scale * blob width - size_bias_px - size_motion * |shift|
  double size_bias_px = -0.3;    // ... (shift: the centroid's sideways move since the last blob, px)
  double size_motion = 1.0;
  double still_mps = 0.05;       // UAV slower than this when the first events come: they are the release
  double rise_px = 0.7;          // ... else released once the ball rose this far above its first sighting
  int min_frames = 3;            // ball frames before the first estimate (and plan)
  int max_frames = 40;           // the estimator fits at most the last N ball frames
  double bearing_sigma_px = 0.5; // noise of the centroid in the fit
  double size_sigma_px = 0.7;    // noise of the diameter in the fit
  int fit_iterations = 6;        // Gauss-Newton steps per new frame
  double margin_m = 0.15;        // the planner's safety margin (covers the estimate's error)
  int lead_ms = 50;              // the planner starts a dodge this much before the latest safe start
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, BallCameraParams>
void VisitFields(Params& p, Visitor&& v) {
  v("min_events", p.min_events, "a frame's event blob counts as the ball with at least this many events");
  v("size_scale", p.size_scale, "ball diameter = size_scale * blob width - size_bias_px - size_motion * |centroid shift|");
  v("size_bias_px", p.size_bias_px, "see size_scale (px)");
  v("size_motion", p.size_motion, "share of the centroid's shift between frames taken off the blob's width");
  v("still_mps", p.still_mps, "UAV slower than this at the first events: they are the release");
  v("rise_px", p.rise_px, "else the ball counts as released once it rose this far above its first sighting (px)");
  v("min_frames", p.min_frames, "ball frames before the first estimate and plan");
  v("max_frames", p.max_frames, "the estimator fits at most the last N ball frames");
  v("bearing_sigma_px", p.bearing_sigma_px, "noise of the blob centroid in the estimator's fit (px)");
  v("size_sigma_px", p.size_sigma_px, "noise of the ball's diameter in the estimator's fit (px)");
  v("fit_iterations", p.fit_iterations, "Gauss-Newton steps of the estimator per new frame");
  v("margin_m", p.margin_m, "safety margin of the planner on the estimated ball path (covers the estimate's error)");
  v("lead_ms", p.lead_ms, "the planner starts a dodge this many ms before the latest safe start (estimate's error)");
}
void Validate(const BallCameraParams& p);

// The ball's state as the camera estimates it (world frame, start at y = 0).
struct BallEstimate {
  bool valid = false;
  int frames = 0;  // ball frames fitted
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero(), v_W = Eigen::Vector3d::Zero();
};

// The camera heuristic's perception, apart from its planner: it sees what
// the agent sees and nothing else, the events of each camera frame
// (physics::PixelEvent, at the frames' times) and the UAV's own odometry
// (lateral offset from the start and its rate). Classic vision, no
// learning: each frame's event blob gives the ball's bearing (pinhole
// model) and its apparent size (range: the ball's radius is known); the
// release is the first events while the UAV is still, or the blob rising
// rise_px above its first sighting; a ballistic path (gravity, no drag) is
// fitted to the blobs of the last max_frames frames since the release by
// Gauss-Newton / Levenberg-Marquardt (bearing and size residuals), warm
// started from the last frame's fit. Used by CameraPolicy (which plans on
// the estimate) and by the agents' input encoder (engine::BallInputEncoder's
// tracker code). Sized at construction: AddFrame allocates nothing.
class BallTracker {
 public:
  explicit BallTracker(const BallAvoidanceParams& p, const BallCameraParams& c = {});
  // Forgets the ball (a new episode).
  void Reset();
  // A new camera frame: its events, its capture time and the UAV's lateral
  // offset and rate when it arrived.
  void AddFrame(std::span<const physics::PixelEvent> events, double frame_time_ms, double y_m, double v_mps);
  const BallEstimate& estimate() const { return estimate_; }
  bool seen() const { return seen_; }
  bool released() const { return released_; }
  // The estimated ball at time t_s (ballistic, no drag, as fitted; valid estimates only).
  Eigen::Vector3d PositionAt(double t_s) const { return PositionAt(x_, t_s); }
  Eigen::Vector3d VelocityAt(double t_s) const;
  double gravity_mps2() const { return p_.world.gravity_mps2; }

 private:
  struct Sighting {
    double t_s;                 // when the ball was where the blob shows it (mid-frame)
    Eigen::Vector3d c_W;        // camera position then
    double u_px, v_px, d_px;    // centroid and diameter
    bool whole;                 // the blob does not touch the image's border (its size counts)
  };
  void Fit();
  Eigen::Vector3d PositionAt(const Eigen::Matrix<double, 6, 1>& x, double t_s) const;

  BallAvoidanceParams p_;
  BallCameraParams c_;
  physics::Camera camera_;
  std::vector<Sighting> sightings_;     // capacity max_frames + 1
  bool seen_ = false, released_ = false;
  double first_v_px_ = 0.0;
  BallBlob last_blob_;
  double last_camera_y_m_ = 0.0;
  double ref_t_s_ = 0.0;                // time of the fitted state
  Eigen::Matrix<double, 6, 1> x_;       // fitted (p, v) at ref_t_s_
  BallEstimate estimate_;
  // The fit's scratch, sized for max_frames sightings (the first 3 n rows used).
  Eigen::VectorXd res_, res_h_, res_try_;
  Eigen::MatrixXd J_;
};

// The camera heuristic: BallTracker's estimate drives the oracle's planner
// (OraclePolicy's plans: hover, dodge left / right now or later for D ms,
// hold, fly back; its margin widened to margin_m). Until the release is
// seen it hovers (or flies back to the start).
class CameraPolicy final : public BallPolicy {
 public:
  explicit CameraPolicy(const BallAvoidanceParams& p, const BallCameraParams& c = {});
  void Reset(std::uint64_t seed) override;
  // Reads obs (events, frame flags, time) and info.uav's lateral offset and
  // rate only: Decide(obs, info.uav.p_W.y(), info.uav.v_W.y()).
  BallAction Act(const BallObservation& obs, const BallInfo& info) override;
  // The policy proper: events and odometry in, action out.
  BallAction Decide(const BallObservation& obs, double y_m, double v_mps);
  bool returning() const override;
  const BallEstimate& estimate() const { return tracker_.estimate(); }
  bool released() const { return tracker_.released(); }
  const BallTracker& tracker() const { return tracker_; }

 private:
  BallAvoidanceParams p_;
  OraclePolicy planner_;
  BallTracker tracker_;
  bool returning_ = false;
  BallInfo view_;                       // what the planner is given: the estimate and the odometry
};

// "hover", "random", "left", "right", "oracle" or "camera"; throws
// std::invalid_argument naming "policy" otherwise.
std::unique_ptr<BallPolicy> MakeBallPolicy(const std::string& name, const BallAvoidanceParams& p,
                                           const BallCameraParams& camera = {});

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_BALL_POLICIES_H_
