#include "scenarios/ball_policies.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>

#include <Eigen/Cholesky>

#include "physics/param_checks.h"

namespace spikefly::scenarios {

namespace check = physics::check;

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

// ---------------------------------------------------------------- the UAV's model

UavLateralModel::UavLateralModel(const BallAvoidanceParams& p)
    : uav_(p.uav),
      start_W_(0.0, 0.0, p.episode.altitude_m),
      dt_s_(p.world.dt_ms * 1e-3),
      dt_ms_(p.world.dt_ms),
      step_reward_(p.reward.survival_reward_per_s * p.world.dt_ms * 1e-3),
      decay_m_(p.reward.distance_decay_m) {}

void UavLateralModel::Step(BallAction a, double& y, double& v) const {
  if (a == BallAction::kHome) a = Return(y, v);
  physics::UavCommand cmd;
  cmd.p_ref_W = start_W_;
  cmd.hold_position = {true, false, true};
  cmd.v_ref_W.y() = a == BallAction::kLeft ? uav_.max_speed_mps : a == BallAction::kRight ? -uav_.max_speed_mps : 0.0;
  const Eigen::Vector3d acc = physics::ControlAcceleration(uav_, start_W_ + Eigen::Vector3d(0.0, y, 0.0),
                                                           Eigen::Vector3d(0.0, v, 0.0), cmd);
  // Semi-implicit Euler, as Bullet integrates.
  v += dt_s_ * acc.y();
  y += dt_s_ * v;
}

BallAction UavLateralModel::Return(double y, double v) const { return ReturnToStart(uav_, y, v, settle_m_); }

double UavLateralModel::StepReward(double y) const { return step_reward_ * std::exp(-std::abs(y) / decay_m_); }

double DodgeProfile::RewardUpTo(int k, double settled_reward) const {
  if (k <= 0) return 0.0;
  const int n = static_cast<int>(y_m.size());
  if (k <= n) return reward[static_cast<std::size_t>(k)];
  return reward.back() + (k - n) * settled_reward;
}

std::vector<DodgeProfile> MakeDodgeProfiles(const UavLateralModel& m, std::span<const int> dodge_ms,
                                            std::span<const int> hold_ms) {
  std::vector<DodgeProfile> out;
  const int dt = static_cast<int>(std::lround(m.dt_ms()));
  for (const int d : dodge_ms) {
    for (const int h : hold_ms) {
      DodgeProfile prof;
      prof.dodge_ms = d;
      prof.hold_ms = h;
      double y = 0.0, v = 0.0;
      prof.reward.push_back(0.0);
      for (int k = 0; k < 20000; k += dt) {
        BallAction a = BallAction::kHover;
        if (k < d) a = BallAction::kLeft;
        else if (k >= d + h) a = m.Return(y, v);
        if (k >= d + h && a == BallAction::kHover && std::abs(v) < 1e-4) break;  // settled
        m.Step(a, y, v);
        prof.y_m.push_back(y);
        prof.reward.push_back(prof.reward.back() + m.StepReward(y));
      }
      prof.settled_y_m = y;
      out.push_back(std::move(prof));
    }
  }
  return out;
}

// ---------------------------------------------------------------- the ball's path

bool BallThreat::Hits(int k_begin, double y) const {
  for (const Band& b : bands)
    if (b.k >= k_begin && y > b.lo_m && y < b.hi_m) return true;
  return false;
}

BallThreat PredictThreat(const BallAvoidanceParams& p, const Eigen::Vector3d& p_W, const Eigen::Vector3d& v_W,
                         double now_ms, double margin_m) {
  BallThreat t;
  const double dt = p.world.dt_ms * 1e-3;
  const double g = p.world.gravity_mps2;
  const Eigen::Vector3d g_W(0.0, 0.0, -g);
  const double k_per_kg = physics::DragConstant(p.ball) / p.ball.mass_kg;
  const double hx = 0.5 * p.uav.span_m, hz = 0.5 * p.uav.height_m;
  const double reach = p.ball.radius_m + margin_m;
  const double clear = p.ball.radius_m + 0.5 * p.uav.span_m;
  const double z0 = p.episode.altitude_m;
  const int remaining = std::max(0, static_cast<int>(std::lround((p.episode.time_limit_ms - now_ms) / p.world.dt_ms)));
  const int after = static_cast<int>(std::lround(p.episode.after_outcome_ms / p.world.dt_ms));
  Eigen::Vector3d pos = p_W;
  Eigen::Vector3d v = v_W - 0.5 * dt * g_W;  // the world's stored (half-step) velocity
  t.end_k = remaining;
  for (int k = 0; k < remaining; ++k) {
    v += dt * (g_W - k_per_kg * v.norm() * v);
    pos += dt * v;
    const double ox = std::max(0.0, std::abs(pos.x()) - hx);
    const double oz = std::max(0.0, std::abs(pos.z() - z0) - hz);
    const double q = reach * reach - ox * ox - oz * oz;
    if (q > 0.0) {
      const double w = hx + std::sqrt(q);
      t.bands.push_back({k, pos.y() - w, pos.y() + w});
    }
    const double vx = (v + 0.5 * dt * g_W).x();
    const bool passed = pos.x() < -clear && vx <= 0.0;
    const bool landed = pos.z() <= p.ball.radius_m;
    if (passed || landed) {
      t.outcome_k = k;
      t.end_k = std::min(remaining, k + after + 1);
      break;
    }
  }
  return t;
}

// ---------------------------------------------------------------- the oracle

BallThreat Coarsen(const BallThreat& t, int every_ms, double max_speed_mps) {
  if (every_ms <= 1) return t;
  BallThreat out = t;
  out.bands.clear();
  // Within every_ms the UAV moves at most max_speed * every_ms: one band per
  // group, widened by that, checked at the group's first ms, is conservative.
  const double widen = max_speed_mps * every_ms * 1e-3;
  for (const BallThreat::Band& b : t.bands) {
    if (!out.bands.empty() && b.k < out.bands.back().k + every_ms) {
      out.bands.back().lo_m = std::min(out.bands.back().lo_m, b.lo_m - widen);
      out.bands.back().hi_m = std::max(out.bands.back().hi_m, b.hi_m + widen);
    } else {
      out.bands.push_back({b.k, b.lo_m - widen, b.hi_m + widen});
    }
  }
  return out;
}

void Validate(const BallOracleParams& p) {
  check::NonNegative("margin_m", p.margin_m);
  if (p.dodge_step_ms < 1 || p.dodge_step_ms > 1000) check::Reject("dodge_step_ms", p.dodge_step_ms, "must be in [1, 1000]");
  if (p.dodge_max_ms < p.dodge_step_ms || p.dodge_max_ms > 4000)
    check::Reject("dodge_max_ms", p.dodge_max_ms, "must be in [dodge_step_ms, 4000]");
  if (p.start_step_ms < 1 || p.start_step_ms > 1000) check::Reject("start_step_ms", p.start_step_ms, "must be in [1, 1000]");
  if (p.band_ms < 1 || p.band_ms > 50) check::Reject("band_ms", p.band_ms, "must be in [1, 50]");
  if (p.replan_every_frame != 0 && p.replan_every_frame != 1)
    check::Reject("replan_every_frame", p.replan_every_frame, "must be 0 or 1");
  if (p.start_lead_ms < 0 || p.start_lead_ms > 1000) check::Reject("start_lead_ms", p.start_lead_ms, "must be in [0, 1000]");
  if (p.escape_when_hit != 0 && p.escape_when_hit != 1)
    check::Reject("escape_when_hit", p.escape_when_hit, "must be 0 or 1");
}

OraclePolicy::OraclePolicy(const BallAvoidanceParams& p, const BallOracleParams& o) : p_(p), o_(o), model_(p) {
  Validate(o);
  std::vector<int> dodges;
  for (int d = o.dodge_step_ms; d <= o.dodge_max_ms; d += o.dodge_step_ms) dodges.push_back(d);
  holds_ = {0, 50, 100, 200, 300, 400, 600, 800};
  profiles_ = MakeDodgeProfiles(model_, dodges, holds_);
}

void OraclePolicy::Reset(std::uint64_t) {
  plan_ = Plan{};
  plan_k_ = 0;
  released_seen_ = false;
  returning_ = false;
}

BallAction OraclePolicy::PlanAction(const Plan& plan, int k, double y, double v) const {
  if (plan.dir == 0) return BallAction::kHover;
  const BallAction dodge = plan.dir > 0 ? BallAction::kLeft : BallAction::kRight;
  if (k < plan.start_ms) return BallAction::kHover;
  if (k < plan.start_ms + plan.dodge_ms) return dodge;
  if (k < plan.start_ms + plan.dodge_ms + plan.hold_ms) return BallAction::kHover;
  return model_.Return(y, v);
}

double OraclePolicy::Simulate(const Plan& plan, double y, double v, const BallThreat& t, bool& hit) const {
  hit = false;
  double total = 0.0;
  std::size_t b = 0;
  const int last_band = t.bands.empty() ? -1 : t.bands.back().k;
  const int phases = plan.start_ms + plan.dodge_ms + plan.hold_ms;
  for (int k = 0; k < t.end_k; ++k) {
    const BallAction a = PlanAction(plan, k, y, v);
    if (k > last_band && k >= phases && a == BallAction::kHover && std::abs(v) < 1e-4) {
      total += (t.end_k - k) * model_.StepReward(y);  // settled: the rest is constant
      break;
    }
    model_.Step(a, y, v);
    total += model_.StepReward(y);
    while (b < t.bands.size() && t.bands[b].k < k) ++b;
    for (std::size_t c = b; c < t.bands.size() && t.bands[c].k == k; ++c)
      if (y > t.bands[c].lo_m && y < t.bands[c].hi_m) hit = true;
    if (hit) break;
  }
  return total;
}

void OraclePolicy::Replan(const BallInfo& info, double now_ms) {
  plan_k_ = 0;
  const double y = info.uav.p_W.y();
  const double v = info.uav.v_W.y();
  const BallThreat t = Coarsen(PredictThreat(p_, info.ball.p_W, info.ball.v_W, now_ms, o_.margin_m),
                               o_.band_ms, p_.uav.max_speed_mps);
  const double r0 = model_.StepReward(0.0);
  const bool at_rest = std::abs(y) < 1e-3 && std::abs(v) < 1e-3;
  if (t.bands.empty()) {
    plan_ = at_rest ? Plan{} : Plan{0, 1, 0, 0};  // nothing ahead: stay, or fly back
    return;
  }
  if (at_rest) {
    if (!t.Hits(0, y)) {
      plan_ = Plan{};  // hovering is safe and earns the most
      return;
    }
    // Per profile the latest safe start is the best (it stays longest at the start).
    const int k0 = t.bands.front().k;
    double best = -std::numeric_limits<double>::infinity();
    Plan best_plan{0, t.bands.front().lo_m + t.bands.front().hi_m > 2.0 * y ? -1 : 1, o_.dodge_max_ms, 0};
    for (const DodgeProfile& prof : profiles_) {
      const double settled = model_.StepReward(prof.settled_y_m);
      for (const int dir : {1, -1}) {
        for (int h = (k0 / o_.start_step_ms) * o_.start_step_ms; h >= 0; h -= o_.start_step_ms) {
          if (k0 - h > static_cast<int>(prof.y_m.size())) break;  // back at the start before the ball
          auto hits = [&](int start) {
            for (const BallThreat::Band& band : t.bands) {
              const double off = dir * prof.Offset(band.k - start);
              if (off > band.lo_m && off < band.hi_m) return true;
            }
            return false;
          };
          if (hits(h)) continue;
          // The latest safe start, or start_lead_ms before it when that is safe too.
          int start = std::max(0, h - o_.start_lead_ms);
          if (start != h && hits(start)) start = h;
          const double value = start * r0 + prof.RewardUpTo(t.end_k - start, settled);
          if (value > best) {
            best = value;
            best_plan = Plan{start, dir, prof.dodge_ms, prof.hold_ms};
          }
          break;
        }
      }
    }
    plan_ = best_plan;
    return;
  }
  // Off the start or moving: continue, reverse, hold or fly back now.
  double best = -std::numeric_limits<double>::infinity();
  Plan best_plan{0, 1, 0, 0};
  auto consider = [&](const Plan& plan) {
    bool hit = false;
    double value = Simulate(plan, y, v, t, hit);
    if (hit) value -= 1e9;
    if (value > best) {
      best = value;
      best_plan = plan;
    }
  };
  consider(Plan{0, 0, 0, 0});
  for (const int h : holds_) consider(Plan{0, 1, 0, h});
  for (const int dir : {1, -1})
    for (int d = o_.dodge_step_ms; d <= o_.dodge_max_ms; d += 2 * o_.dodge_step_ms)
      for (const int h : holds_) consider(Plan{0, dir, d, h});
  if (o_.escape_when_hit && best < -1e8) {
    // No plan misses: keep flying the way it moves (away from the start when still).
    const int dir = std::abs(v) > 1e-3 ? (v > 0.0 ? 1 : -1) : (y >= 0.0 ? 1 : -1);
    best_plan = Plan{0, dir, o_.dodge_max_ms, 0};
  }
  plan_ = best_plan;
}

BallAction OraclePolicy::Act(const BallObservation& obs, const BallInfo& info) {
  returning_ = false;
  if (!info.released) return BallAction::kHover;  // the ball still rests in the hand
  if (!released_seen_ || (o_.replan_every_frame && obs.frame_ready)) Replan(info, obs.time_ms);
  released_seen_ = true;
  const int k = plan_k_++;
  returning_ = plan_.dir != 0 && k >= plan_.start_ms + plan_.dodge_ms + plan_.hold_ms;
  return PlanAction(plan_, k, info.uav.p_W.y(), info.uav.v_W.y());
}

// ---------------------------------------------------------------- blind policies

std::string BlindPlan::Name() const {
  return "hover " + std::to_string(hover_ms) + " ms, " + (dir > 0 ? "left " : "right ") + std::to_string(dodge_ms) +
         " ms, fly back";
}

BlindPolicy::BlindPolicy(const BallAvoidanceParams& p, const BlindPlan& plan) : model_(p), plan_(plan) {}

BallAction BlindPolicy::Act(const BallObservation&, const BallInfo& info) {
  const int k = k_++;
  if (k < plan_.hover_ms) return BallAction::kHover;
  if (k < plan_.hover_ms + plan_.dodge_ms) return plan_.dir > 0 ? BallAction::kLeft : BallAction::kRight;
  return model_.Return(info.uav.p_W.y(), info.uav.v_W.y());
}

std::string BlindBest::Name() const {
  if (constant) return BallActionName(constant_action);
  return plan.Name();
}

BlindBest SearchBlindBest(const BallAvoidanceParams& p, std::span<const std::uint64_t> seeds, int grid_ms,
                          int max_hover_ms, int max_dodge_ms) {
  if (grid_ms < 1) check::Reject("grid_ms", grid_ms, "must be >= 1");
  BallAvoidance env(p);
  UavLateralModel model(p);
  // Each throw: its threat in episode time (steps from the start).
  struct ThrowThreat {
    std::vector<BallThreat::Band> bands;
    int end = 0;
  };
  std::vector<ThrowThreat> throws;
  for (const std::uint64_t s : seeds) {
    env.Reset(s);
    const physics::Throw& th = env.current_throw();
    const int release = static_cast<int>(std::ceil(th.release_ms / p.world.dt_ms - 1e-9));
    BallThreat t = PredictThreat(p, th.p0_W, th.v0_W, release * p.world.dt_ms, 0.0);
    ThrowThreat tt;
    // Step `release + k` of the episode moves the ball to its k-th predicted place.
    for (BallThreat::Band b : t.bands) {
      b.k += release;
      tt.bands.push_back(b);
    }
    tt.end = release + t.end_k;
    throws.push_back(std::move(tt));
  }
  const double r0 = model.StepReward(0.0);
  const int limit = static_cast<int>(std::lround(p.episode.time_limit_ms / p.world.dt_ms));
  // Mean return of "hover T, then profile" over the throws.
  auto evaluate = [&](const DodgeProfile* prof, int dir, int hover) {
    const double settled = prof ? model.StepReward(prof->settled_y_m) : r0;
    double sum = 0.0;
    for (const ThrowThreat& t : throws) {
      int hit_k = -1;
      for (const BallThreat::Band& b : t.bands) {
        const double off = prof ? dir * prof->Offset(b.k - hover) : 0.0;
        if (off > b.lo_m && off < b.hi_m) {
          hit_k = b.k;
          break;
        }
      }
      const int upto = hit_k >= 0 ? hit_k + 1 : t.end;
      double ret = std::min(upto, hover) * r0;
      if (prof) ret += prof->RewardUpTo(upto - hover, settled);
      else ret = upto * r0;
      sum += hit_k >= 0 ? -ret : ret;
    }
    return throws.empty() ? 0.0 : sum / static_cast<double>(throws.size());
  };
  BlindBest best;
  best.constant = true;
  best.constant_action = BallAction::kHover;
  best.predicted_return = evaluate(nullptr, 0, 0);
  best.plans_tried = 1;
  // Constant left / right: a dodge as long as the episode.
  const int forever[] = {limit}, no_hold[] = {0};
  const std::vector<DodgeProfile> constant = MakeDodgeProfiles(model, forever, no_hold);
  for (const int dir : {1, -1}) {
    const double r = evaluate(&constant.front(), dir, 0);
    ++best.plans_tried;
    if (r > best.predicted_return) {
      best.predicted_return = r;
      best.constant_action = dir > 0 ? BallAction::kLeft : BallAction::kRight;
    }
  }
  std::vector<int> dodges;
  for (int d = grid_ms; d <= max_dodge_ms; d += grid_ms) dodges.push_back(d);
  const std::vector<DodgeProfile> profiles = MakeDodgeProfiles(model, dodges, no_hold);
  for (const DodgeProfile& prof : profiles)
    for (const int dir : {1, -1})
      for (int hover = 0; hover <= max_hover_ms; hover += grid_ms) {
        const double r = evaluate(&prof, dir, hover);
        ++best.plans_tried;
        if (r > best.predicted_return) {
          best.predicted_return = r;
          best.constant = false;
          best.plan = BlindPlan{hover, dir, prof.dodge_ms};
        }
      }
  return best;
}

// ---------------------------------------------------------------- the camera-only policy

BallBlob MeasureBlob(std::span<const physics::PixelEvent> events, int width_px, int height_px) {
  BallBlob b;
  if (events.empty() || width_px <= 0) return b;
  int cmin = width_px, cmax = -1, rmin = height_px, rmax = -1;
  double su = 0.0, sv = 0.0;
  for (const physics::PixelEvent& e : events) {
    const int row = e.pixel / width_px, col = e.pixel % width_px;
    cmin = std::min(cmin, col);
    cmax = std::max(cmax, col);
    rmin = std::min(rmin, row);
    rmax = std::max(rmax, row);
    su += col + 0.5;
    sv += row + 0.5;
  }
  b.events = static_cast<int>(events.size());
  b.u_px = su / b.events;
  b.v_px = sv / b.events;
  b.width_px = cmax - cmin + 1;
  b.height_px = rmax - rmin + 1;
  b.touches_border = cmin == 0 || rmin == 0 || cmax == width_px - 1 || rmax == height_px - 1;
  return b;
}

void Validate(const BallCameraParams& p) {
  if (p.min_events < 1 || p.min_events > 1000) check::Reject("min_events", p.min_events, "must be in [1, 1000]");
  check::InRange("size_scale", p.size_scale, 0.1, 3.0);
  check::InRange("size_bias_px", p.size_bias_px, -5.0, 5.0);
  check::InRange("size_motion", p.size_motion, 0.0, 2.0);
  check::NonNegative("still_mps", p.still_mps);
  check::Positive("rise_px", p.rise_px);
  if (p.min_frames < 2 || p.min_frames > 100) check::Reject("min_frames", p.min_frames, "must be in [2, 100]");
  if (p.max_frames < p.min_frames || p.max_frames > 1000)
    check::Reject("max_frames", p.max_frames, "must be in [min_frames, 1000]");
  check::Positive("bearing_sigma_px", p.bearing_sigma_px);
  check::Positive("size_sigma_px", p.size_sigma_px);
  if (p.fit_iterations < 1 || p.fit_iterations > 100)
    check::Reject("fit_iterations", p.fit_iterations, "must be in [1, 100]");
  check::InRange("margin_m", p.margin_m, 0.0, 2.0);
  if (p.lead_ms < 0 || p.lead_ms > 1000) check::Reject("lead_ms", p.lead_ms, "must be in [0, 1000]");
}

namespace {

BallOracleParams PlannerParams(const BallCameraParams& c) {
  Validate(c);
  BallOracleParams o;
  o.margin_m = c.margin_m;
  o.start_lead_ms = c.lead_ms;
  o.escape_when_hit = 1;
  return o;
}

}  // namespace

BallTracker::BallTracker(const BallAvoidanceParams& p, const BallCameraParams& c)
    : p_(p), c_(c), camera_(p.camera) {
  Validate(c);
  x_.setZero();
  sightings_.reserve(static_cast<std::size_t>(c.max_frames) + 1);
  const Eigen::Index rows = 3 * static_cast<Eigen::Index>(c.max_frames);
  res_.setZero(rows);
  res_h_.setZero(rows);
  res_try_.setZero(rows);
  J_.setZero(rows, 6);
}

void BallTracker::Reset() {
  sightings_.clear();
  seen_ = released_ = false;
  first_v_px_ = 0.0;
  last_blob_ = BallBlob{};
  last_camera_y_m_ = 0.0;
  ref_t_s_ = 0.0;
  x_.setZero();
  estimate_ = BallEstimate{};
}

Eigen::Vector3d BallTracker::PositionAt(const Eigen::Matrix<double, 6, 1>& x, double t_s) const {
  const double dt = t_s - ref_t_s_;
  Eigen::Vector3d pos = x.head<3>() + dt * x.tail<3>();
  pos.z() -= 0.5 * p_.world.gravity_mps2 * dt * dt;
  return pos;
}

Eigen::Vector3d BallTracker::VelocityAt(double t_s) const {
  Eigen::Vector3d v = x_.tail<3>();
  v.z() -= p_.world.gravity_mps2 * (t_s - ref_t_s_);
  return v;
}

void BallTracker::AddFrame(std::span<const physics::PixelEvent> events, double frame_time_ms, double y_m,
                           double v_mps) {
  const double camera_y = y_m;
  const BallBlob blob = MeasureBlob(events, p_.camera.width_px, p_.camera.height_px);
  const bool had_blob = last_blob_.events >= c_.min_events;
  const double previous_camera_y = last_camera_y_m_;
  last_camera_y_m_ = camera_y;
  if (blob.events < c_.min_events) {
    last_blob_ = BallBlob{};
    return;
  }
  const BallBlob previous = last_blob_;
  last_blob_ = blob;
  if (!seen_) {
    seen_ = true;
    first_v_px_ = blob.v_px;
    // Nothing else moves: events while the UAV is still are the release.
    if (std::abs(v_mps) < c_.still_mps) released_ = true;
  }
  // A ball in the hand only moves in the image when the UAV does (sideways);
  // a thrown one rises first (every throw is a lob).
  if (!released_ && first_v_px_ - blob.v_px > c_.rise_px) released_ = true;
  if (!released_) return;
  // The blob is the union of the ball's discs of this frame and the last:
  // half a frame ago, seen from half-way between the two camera positions.
  const double shift = had_blob ? std::abs(blob.u_px - previous.u_px) : 0.0;
  Sighting s;
  s.t_s = (frame_time_ms - 0.5 * camera_.frame_period_ms()) * 1e-3;
  const double mid_y = had_blob || sightings_.empty() ? 0.5 * (camera_y + previous_camera_y) : camera_y;
  s.c_W = Eigen::Vector3d(p_.uav.camera_forward_m, mid_y, p_.episode.altitude_m);
  s.u_px = blob.u_px;
  s.v_px = blob.v_px;
  s.d_px = std::max(0.5, c_.size_scale * blob.width_px - c_.size_bias_px - c_.size_motion * shift);
  s.whole = !blob.touches_border;
  sightings_.push_back(s);
  if (static_cast<int>(sightings_.size()) > c_.max_frames) sightings_.erase(sightings_.begin());
  if (static_cast<int>(sightings_.size()) >= c_.min_frames) Fit();
}

void BallTracker::Fit() {
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  const double f = camera_.focal_px();
  const double r = p_.ball.radius_m;
  const double g = p_.world.gravity_mps2;
  const double new_ref = sightings_.back().t_s;
  Vec6 x;
  if (estimate_.valid) {
    // The last estimate carried to the newest sighting.
    const double dt = new_ref - ref_t_s_;
    x.head<3>() = PositionAt(x_, new_ref);
    x.tail<3>() = x_.tail<3>();
    x(5) -= g * dt;
  } else {
    // From the first and the newest sightings, each placed at the range its size gives.
    auto place = [&](const Sighting& s) {
      const Eigen::Vector3d d = camera_.Direction(Eigen::Vector2d(s.u_px, s.v_px));
      return Eigen::Vector3d(s.c_W + (f * 2.0 * r / std::max(s.d_px, 0.5)) * d);
    };
    const Sighting& a = sightings_.front();
    const Sighting& b = sightings_.back();
    const Eigen::Vector3d pa = place(a), pb = place(b);
    const double dt = std::max(1e-3, b.t_s - a.t_s);
    x.head<3>() = pb;
    Eigen::Vector3d v = (pb - pa) / dt;
    v.z() += 0.5 * g * dt;  // pb = pa + v_a dt - g dt^2 / 2 and v_b = v_a - g dt
    x.tail<3>() = v;
  }
  ref_t_s_ = new_ref;
  const int n = static_cast<int>(sightings_.size());
  const Eigen::Index m = 3 * static_cast<Eigen::Index>(n);
  // The scratch's first m rows (sized for max_frames at construction: no allocation here).
  auto res = res_.head(m), res_h = res_h_.head(m), res_try = res_try_.head(m);
  auto J = J_.topRows(m);
  auto residuals = [&](const Vec6& xs, auto& out) {
    for (int i = 0; i < n; ++i) {
      const Sighting& s = sightings_[static_cast<std::size_t>(i)];
      const Eigen::Vector3d pos = PositionAt(xs, s.t_s);
      const Eigen::Vector3d rel = pos - s.c_W;
      const double w = s.whole ? 1.0 : 0.5;
      const std::optional<Eigen::Vector2d> px = camera_.Project(s.c_W, pos);
      if (px) {
        out(3 * i) = w * (px->x() - s.u_px) / c_.bearing_sigma_px;
        out(3 * i + 1) = w * (px->y() - s.v_px) / c_.bearing_sigma_px;
      } else {
        out(3 * i) = out(3 * i + 1) = 100.0;  // behind the camera
      }
      const double dist = std::max(rel.norm(), r * 1.01);
      out(3 * i + 2) = s.whole ? (2.0 * f * std::asin(r / dist) - s.d_px) / c_.size_sigma_px : 0.0;
    }
  };
  residuals(x, res);
  double cost = res.squaredNorm();
  double lambda = 1e-3;
  for (int it = 0; it < c_.fit_iterations; ++it) {
    for (int j = 0; j < 6; ++j) {
      Vec6 xh = x;
      const double h = 1e-6 * (1.0 + std::abs(x(j)));
      xh(j) += h;
      residuals(xh, res_h);
      J.col(j) = (res_h - res) / h;
    }
    const Eigen::Matrix<double, 6, 6> JtJ = J.transpose() * J;
    const Vec6 Jtr = J.transpose() * res;
    bool improved = false;
    for (int tries = 0; tries < 6 && !improved; ++tries) {
      Eigen::Matrix<double, 6, 6> A = JtJ;
      for (int j = 0; j < 6; ++j) A(j, j) += lambda * (JtJ(j, j) + 1e-9);
      const Vec6 step = A.ldlt().solve(-Jtr);
      if (!step.allFinite()) break;
      const Vec6 xt = x + step;
      residuals(xt, res_try);
      const double c = res_try.squaredNorm();
      if (c < cost) {
        x = xt;
        res = res_try;
        cost = c;
        lambda = std::max(1e-7, lambda * 0.3);
        improved = true;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  x_ = x;
  estimate_.valid = x.allFinite();
  estimate_.frames = n;
  estimate_.p_W = x.head<3>();
  estimate_.v_W = x.tail<3>();
}

CameraPolicy::CameraPolicy(const BallAvoidanceParams& p, const BallCameraParams& c)
    : p_(p), planner_(p, PlannerParams(c)), tracker_(p, c) {}

void CameraPolicy::Reset(std::uint64_t seed) {
  planner_.Reset(seed);
  tracker_.Reset();
  returning_ = false;
}

BallAction CameraPolicy::Act(const BallObservation& obs, const BallInfo& info) {
  // Odometry only: the UAV's lateral offset from the start (at y = 0) and its rate.
  return Decide(obs, info.uav.p_W.y(), info.uav.v_W.y());
}

BallAction CameraPolicy::Decide(const BallObservation& obs, double y_m, double v_mps) {
  if (obs.frame_ready) tracker_.AddFrame(obs.events, obs.frame_time_ms, y_m, v_mps);
  returning_ = false;
  if (!tracker_.estimate().valid) {
    // Nothing seen in flight yet: hold the start (fly back to it when off it).
    const BallAction a = ReturnToStart(p_.uav, y_m, v_mps);
    returning_ = a != BallAction::kHover;
    return a;
  }
  // The planner's view: the estimated ball now (no drag, as fitted) and the odometry.
  const double now_s = obs.time_ms * 1e-3;
  view_ = BallInfo{};
  view_.released = true;
  view_.ball.p_W = tracker_.PositionAt(now_s);
  view_.ball.v_W = tracker_.VelocityAt(now_s);
  view_.uav.p_W = Eigen::Vector3d(0.0, y_m, p_.episode.altitude_m);
  view_.uav.v_W = Eigen::Vector3d(0.0, v_mps, 0.0);
  return planner_.Act(obs, view_);
}

bool CameraPolicy::returning() const {
  return returning_ || (tracker_.estimate().valid && planner_.returning());
}

std::unique_ptr<BallPolicy> MakeBallPolicy(const std::string& name, const BallAvoidanceParams& p,
                                           const BallCameraParams& camera) {
  if (name == "hover") return std::make_unique<HoverPolicy>();
  if (name == "random") return std::make_unique<RandomPolicy>();
  if (name == "left") return std::make_unique<ConstantPolicy>(BallAction::kLeft);
  if (name == "right") return std::make_unique<ConstantPolicy>(BallAction::kRight);
  if (name == "oracle") return std::make_unique<OraclePolicy>(p);
  if (name == "camera") return std::make_unique<CameraPolicy>(p, camera);
  throw std::invalid_argument("policy: must be hover, random, left, right, oracle or camera (got \"" + name + "\")");
}

}  // namespace spikefly::scenarios
