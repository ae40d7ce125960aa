#include "scenarios/ball_avoidance.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "physics/param_checks.h"

namespace spikefly::scenarios {

namespace check = physics::check;

const char* BallActionName(BallAction a) {
  switch (a) {
    case BallAction::kLeft: return "left";
    case BallAction::kRight: return "right";
    case BallAction::kHover: return "hover";
    case BallAction::kHome: return "home";
  }
  return "invalid";
}

BallAction ReturnToStart(const physics::UavParams& uav, double y_m, double v_mps, double settle_m) {
  if (std::abs(y_m) < settle_m) return BallAction::kHover;
  const double toward = y_m > 0.0 ? -v_mps : v_mps;  // speed towards the start
  const double stop = toward > 0.0 ? toward * toward / (2.0 * uav.max_accel_mps2) : 0.0;
  if (std::abs(y_m) - stop > settle_m) return y_m > 0.0 ? BallAction::kRight : BallAction::kLeft;
  return BallAction::kHover;
}

void Validate(const BallAvoidanceParams& p) {
  physics::Validate(p.world);
  physics::Validate(p.uav, p.world.dt_ms * 1e-3);
  physics::Validate(p.ball);
  physics::Validate(p.camera);
  physics::Validate(p.events);
  if (!std::isfinite(p.episode.altitude_m) || p.episode.altitude_m <= 0.5 * p.uav.height_m)
    check::Reject("altitude_m", p.episode.altitude_m, "must keep the UAV above the ground");
  check::Positive("time_limit_ms", p.episode.time_limit_ms);
  check::NonNegative("after_outcome_ms", p.episode.after_outcome_ms);
  check::Positive("stay_radius_m", p.episode.stay_radius_m);
  check::NonNegative("survival_reward_per_s", p.reward.survival_reward_per_s);
  check::Positive("distance_decay_m", p.reward.distance_decay_m);
  if (!std::isfinite(p.reward.hit_penalty_factor) || p.reward.hit_penalty_factor < 1.0)
    check::Reject("hit_penalty_factor", p.reward.hit_penalty_factor,
                  "must be >= 1 so that a hit cancels the episode's reward");
}

BallAvoidanceParams PaperEasyBallParams() {
  BallAvoidanceParams p;
  p.ball.throw_lateral_max_m = 1.0;
  p.ball.release_time_min_ms = p.ball.release_time_max_ms = 0.0;
  p.ball.harmless_fraction = 0.0;
  p.episode.time_limit_ms = 3000.0;
  p.episode.after_outcome_ms = 0.0;
  p.camera.pitch_deg = 30.0;
  return p;
}

BallAvoidance::BallAvoidance(const BallAvoidanceParams& p) : params_(p), camera_(p.camera) {
  Validate(p);
  for (cv::Mat& f : frames_) f.create(p.camera.height_px, p.camera.width_px, CV_8UC1);
  events_.reserve(static_cast<std::size_t>(p.camera.width_px) * static_cast<std::size_t>(p.camera.height_px));
}

double BallAvoidance::RewardBase(double distance_m) const {
  return std::exp(-distance_m / params_.reward.distance_decay_m);
}

BallObservation BallAvoidance::Reset(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  world_.emplace(params_.world);
  start_W_ = Eigen::Vector3d(0.0, 0.0, params_.episode.altitude_m);
  world_->AddUav(params_.uav, start_W_);
  throw_ = physics::SampleThrow(params_.ball, params_.world.gravity_mps2, world_->dt_s(), start_W_, rng);
  released_ = throw_.release_ms <= 0.0;
  world_->AddBall(params_.ball, throw_.p0_W, released_ ? throw_.v0_W : Eigen::Vector3d::Zero());
  // Left/right fly in y; x and altitude are held at the start.
  physics::UavCommand cmd;
  cmd.p_ref_W = start_W_;
  cmd.hold_position = {true, false, true};
  world_->SetUavCommand(cmd);

  done_ = false;
  return_ = 0.0;
  outcome_ms_ = -1.0;
  max_distance_m_ = 0.0;
  frame_index_ = 0;
  frame_time_ms_ = 0.0;
  events_.clear();
  world_->Snapshot(scene_);
  camera_cache_.valid = false;
  camera_.Render(scene_, world_->camera_W(), frames_[current_], camera_cache_);
  last_info_ = MakeInfo();
  return Observe(true);
}

BallStep BallAvoidance::Step(int action) {
  if (action < 0 || action >= kBallActionCount) {
    std::ostringstream msg;
    msg << "action: must be 0 (left), 1 (right), 2 (hover) or 3 (home) (got " << action << ")";
    throw std::invalid_argument(msg.str());
  }
  return Step(static_cast<BallAction>(action));
}

BallStep BallAvoidance::Step(BallAction action) {
  const int a = static_cast<int>(action);
  if (a < 0 || a >= kBallActionCount) return Step(a);  // throws, naming the field
  if (done_) throw std::logic_error("BallAvoidance::Step: the episode has ended; call Reset");

  BallStep out;
  // A diverged state never reaches Bullet.
  if (!world_->finite()) {
    done_ = true;
    out.truncated = true;
    out.info = last_info_;
    out.info.non_finite = true;
    out.observation = Observe(false);
    return out;
  }
  physics::UavCommand cmd = world_->uav_command();
  const double speed = params_.uav.max_speed_mps;
  if (action == BallAction::kHome) {
    const physics::BodyState uav = world_->uav();
    action = ReturnToStart(params_.uav, uav.p_W.y() - start_W_.y(), uav.v_W.y());
  }
  cmd.v_ref_W.y() = action == BallAction::kLeft ? speed : action == BallAction::kRight ? -speed : 0.0;
  world_->SetUavCommand(cmd);
  world_->Step();

  const double now = world_->time_ms();
  // In the hand the ball is held still (gravity's step undone); it leaves
  // with the throw's velocity at release_ms.
  if (!released_) {
    released_ = now + 1e-9 >= throw_.release_ms;
    world_->SetBallState(throw_.p0_W, released_ ? throw_.v0_W : Eigen::Vector3d::Zero());
  }
  bool frame_ready = false;
  if (now + 1e-9 >= (frame_index_ + 1) * camera_.frame_period_ms()) {
    TakeFrame();
    frame_ready = true;
  }

  BallInfo info = MakeInfo();
  if (!world_->finite()) {
    info.non_finite = true;
    out.truncated = true;
  } else if (info.hit) {
    out.reward = -params_.reward.hit_penalty_factor * return_;
    out.terminated = true;
  } else {
    out.reward = params_.reward.survival_reward_per_s * world_->dt_s() * RewardBase(info.distance_m);
    if (info.success && now + 1e-9 >= info.outcome_ms + params_.episode.after_outcome_ms) out.terminated = true;
  }
  if (!out.terminated && now + 1e-9 >= params_.episode.time_limit_ms) out.truncated = true;
  return_ += out.reward;
  info.episode_return = return_;
  done_ = out.terminated || out.truncated;
  last_info_ = info;
  out.info = info;
  out.observation = Observe(frame_ready);
  return out;
}

void BallAvoidance::TakeFrame() {
  const int previous = current_;
  current_ = 1 - current_;
  world_->Snapshot(scene_);
  camera_.Render(scene_, world_->camera_W(), frames_[current_], camera_cache_);
  physics::EncodeEvents(frames_[previous], frames_[current_], params_.events, events_);
  ++frame_index_;
  frame_time_ms_ = world_->time_ms();
}

BallObservation BallAvoidance::Observe(bool frame_ready) const {
  BallObservation o;
  o.events = std::span<const physics::PixelEvent>(events_.data(), events_.size());
  o.frame_time_ms = frame_time_ms_;
  o.frame_index = frame_index_;
  o.frame_ready = frame_ready;
  o.time_ms = world_->time_ms();
  return o;
}

BallInfo BallAvoidance::MakeInfo() {
  BallInfo info;
  info.uav = world_->uav();
  info.ball = world_->ball();
  info.released = released_;
  info.harmless = throw_.harmless;
  info.distance_m = (info.uav.p_W - start_W_).norm();
  max_distance_m_ = std::max(max_distance_m_, info.distance_m);
  info.max_distance_m = max_distance_m_;
  const physics::Contacts& c = world_->contacts();
  const physics::Contacts& ever = world_->contacts_ever();
  info.hit = c.uav_ball;
  // Behind the UAV's rear face and moving away: it cannot come back.
  const double clear = params_.ball.radius_m + 0.5 * params_.uav.span_m;
  info.ball_passed = info.ball.p_W.x() < info.uav.p_W.x() - clear && info.ball.v_W.x() <= 0.0;
  info.ball_landed = ever.ball_ground;
  if (outcome_ms_ < 0.0 && released_ && (info.ball_passed || info.ball_landed)) outcome_ms_ = world_->time_ms();
  info.ball_passed = info.ball_passed || (outcome_ms_ >= 0.0 && !info.ball_landed);
  info.outcome_ms = outcome_ms_;
  info.success = !info.hit && outcome_ms_ >= 0.0;
  info.episode_return = return_;
  return info;
}

double ExpectedEpisodeMs(const BallAvoidanceParams& p, std::uint64_t seed) {
  // The same generator and the same draws as Reset's throw.
  std::mt19937_64 rng(seed);
  const Eigen::Vector3d start_W(0.0, 0.0, p.episode.altitude_m);
  const physics::Throw t = physics::DrawThrow(p.ball, start_W, rng);
  // From the uniform draws only (the aim's normal noise goes through libm's
  // log, which may differ in the last bit between machines; these are
  // exact IEEE operations, so every MPI rank computes the same number).
  const double flight_ms = 1e3 * (t.p0_W - start_W).head<2>().norm() / std::max(t.horizontal_speed_mps, 1e-3);
  return std::min(p.episode.time_limit_ms, std::max(t.release_ms, 0.0) + flight_ms + p.episode.after_outcome_ms);
}

}  // namespace spikefly::scenarios
