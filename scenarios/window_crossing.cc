#include "scenarios/window_crossing.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "physics/param_checks.h"

namespace spikefly::scenarios {

namespace check = physics::check;

namespace {

// Camera to the wall's near face at the start.
double ViewingDistance(const physics::WallParams& wall, const physics::UavParams& uav) {
  return wall.distance_m - 0.5 * wall.thickness_m - uav.camera_forward_m;
}

const WindowCrossingParams& Validated(const WindowCrossingParams& p) {
  Validate(p);
  return p;
}

constexpr int kStartTries = 64;

}  // namespace

const char* WindowActionName(WindowAction a) {
  switch (a) {
    case WindowAction::kUp: return "up";
    case WindowAction::kDown: return "down";
    case WindowAction::kLeft: return "left";
    case WindowAction::kRight: return "right";
    case WindowAction::kForward: return "forward";
  }
  return "invalid";
}

WindowCrossingParams CleanWindowTask() {
  WindowCrossingParams p;
  p.uav = physics::UavParams{};
  p.wall = physics::WallParams{};
  p.perception = physics::PerceptionParams{};
  p.wind = {0.0, 0.0, 0.0, 500.0};
  p.sensor = {0.0, 0.0, 0.4, 0.0};
  p.episode.start_jitter_cells = 0.3;
  p.episode.start_yaw_max_deg = 0.0;
  p.episode.window_side_spread_m = 0.0;
  p.episode.distance_spread_m = 0.0;
  p.episode.align_looks = 1;
  p.episode.move_cost = 0.0;
  return p;
}

void Validate(const WindowSensorParams& p) {
  check::InRange("noise_std_gray", p.noise_std_gray, 0.0, 100.0);
  check::InRange("texture_contrast", p.texture_contrast, 0.0, 0.9);
  check::InRange("texture_cell_m", p.texture_cell_m, 0.01, 10.0);
  check::InRange("light_gradient_max_per_m", p.light_gradient_max_per_m, 0.0, 0.3);
}

void Validate(const WindowScriptedParams& p) {
  check::InRange("gain", p.gain, 0.05, 2.0);
  check::InRange("centred_cells", p.centred_cells, 0.01, 0.5);
  if (p.relooks < 0 || p.relooks > 30) check::Reject("relooks", p.relooks, "must be in [0, 30]");
}

void Validate(const WindowCrossingParams& p) {
  physics::Validate(p.world);
  physics::Validate(p.uav, p.world.dt_ms * 1e-3);
  physics::Validate(p.wall);
  physics::Validate(p.camera);
  physics::Validate(p.perception);
  physics::Validate(p.wind);
  Validate(p.sensor);
  if (p.camera.pitch_deg != 0.0)
    check::Reject("pitch_deg", p.camera.pitch_deg, "must be 0: the grid mapping assumes a level camera");
  const WindowEpisodeParams& e = p.episode;
  check::InRange("start_jitter_cells", e.start_jitter_cells, 0.0, 0.5);
  check::InRange("start_yaw_max_deg", e.start_yaw_max_deg, 0.0, 30.0);
  check::NonNegative("window_side_spread_m", e.window_side_spread_m);
  if (e.window_side_spread_m >= p.wall.window_side_m)
    check::Reject("window_side_spread_m", e.window_side_spread_m, "must be below wall.window_side_m");
  {
    physics::WallParams widest = p.wall;
    widest.window_side_m += e.window_side_spread_m;
    try {
      physics::Validate(widest);
    } catch (const std::invalid_argument&) {
      check::Reject("window_side_spread_m", e.window_side_spread_m, "makes the widest window not fit the wall");
    }
  }
  check::NonNegative("distance_spread_m", e.distance_spread_m);
  if (!std::isfinite(e.min_altitude_m) || e.min_altitude_m <= 0.5 * p.uav.height_m)
    check::Reject("min_altitude_m", e.min_altitude_m, "must keep the UAV above the ground");
  check::Ordered("max_altitude_m", e.min_altitude_m, e.max_altitude_m);
  if (!std::isfinite(e.max_altitude_m)) check::Reject("max_altitude_m", e.max_altitude_m, "must be finite");
  check::Positive("settle_ms", e.settle_ms);
  check::Positive("settle_tolerance_m", e.settle_tolerance_m);
  check::InRange("forward_speed_mps", e.forward_speed_mps, 0.05, p.uav.max_speed_mps);
  if (e.align_looks < 1 || e.align_looks > 10) check::Reject("align_looks", e.align_looks, "must be in [1, 10]");
  if (e.max_moves < 1) check::Reject("max_moves", e.max_moves, "must be >= 1");
  check::InRange("move_cost", e.move_cost, 0.0, 1.0);
  check::InRange("trajectory_every_ms", e.trajectory_every_ms, p.world.dt_ms, 1000.0);
  physics::WallParams nearest = p.wall;
  nearest.distance_m -= e.distance_spread_m;
  if (ViewingDistance(nearest, p.uav) <= 0.0) {
    if (e.distance_spread_m > 0.0)
      check::Reject("distance_spread_m", e.distance_spread_m, "puts the nearest wall behind the camera");
    check::Reject("distance_m", p.wall.distance_m, "puts the wall behind the camera");
  }
  physics::WallParams smallest = nearest;
  smallest.distance_m = p.wall.distance_m + e.distance_spread_m;
  smallest.window_side_m = p.wall.window_side_m - e.window_side_spread_m;
  // The smallest, farthest window must still be found (the perception checks its size in pixels).
  physics::Camera cam(p.camera);
  physics::WindowPerception probe(p.perception, cam, smallest.window_side_m, ViewingDistance(smallest, p.uav));
}

WindowCrossing::WindowCrossing(const WindowCrossingParams& p)
    : params_(Validated(p)),
      camera_(p.camera),
      facing_camera_(p.camera),
      perception_(p.perception, camera_, p.wall.window_side_m, ViewingDistance(p.wall, p.uav)),
      wind_(p.wind),
      wall_(p.wall) {
  image_.create(p.camera.height_px, p.camera.width_px, CV_8UC1);
}

bool WindowCrossing::WindowVisibleFrom(const Eigen::Vector3d& p_WC) const {
  const Eigen::Vector3d c_W = physics::WindowCentreW(wall_, window_yz_);
  const std::optional<Eigen::Vector2d> px = camera_.Project(p_WC, c_W);
  if (!px) return false;
  // A margin of two pixels: the outline must not touch the border.
  const double half = 0.5 * wall_.window_side_m * camera_.focal_px() / (c_W.x() - p_WC.x()) + 2.0;
  return px->x() - half > 0 && px->y() - half > 0 && px->x() + half < camera_.width() &&
         px->y() + half < camera_.height();
}

WindowObservation WindowCrossing::Reset(std::uint64_t seed) {
  rng_.seed(seed);
  std::mt19937_64& rng = rng_;
  const WindowEpisodeParams& ep = params_.episode;
  wall_ = params_.wall;
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  if (ep.window_side_spread_m > 0) wall_.window_side_m += ep.window_side_spread_m * unit(rng);
  if (ep.distance_spread_m > 0) wall_.distance_m += ep.distance_spread_m * unit(rng);
  perception_.SetGeometry(camera_, wall_.window_side_m, ViewingDistance(wall_, params_.uav));
  world_.emplace(params_.world);
  window_yz_ = physics::SampleWindowCentre(wall_, rng);
  world_->AddWall(wall_, window_yz_);

  const WindowSensorParams& sp = params_.sensor;
  scene_ = physics::Scene{};
  scene_.texture_contrast = sp.texture_contrast;
  scene_.texture_cell_m = sp.texture_cell_m;
  scene_.texture_seed = rng();
  scene_.light_gradient_per_m = sp.light_gradient_max_per_m * Eigen::Vector2d(unit(rng), unit(rng));
  scene_.light_origin_z_m = 0.5 * wall_.height_m;
  wind_.Reset(rng);
  // The heading (drawn only when it varies: a zero spread keeps the first version's draws).
  const double yaw_deg = ep.start_yaw_max_deg > 0 ? ep.start_yaw_max_deg * unit(rng) : 0.0;
  if (yaw_deg != camera_.yaw_deg()) camera_ = physics::Camera(params_.camera, yaw_deg);

  // The start cell: uniform over the cells whose altitude (with any jitter)
  // the UAV may fly at; the offset inside it uniform. Starts from which the
  // window is not wholly in view (near walls, outer cells) are drawn again.
  const double cell = params_.perception.grid_cell_m;
  const double jitter = ep.start_jitter_cells * cell;
  std::vector<physics::GridState> feasible;
  for (int row = 0; row < 5; ++row) {
    const double z = window_yz_.y() + (2 - row) * cell;
    if (z - jitter < ep.min_altitude_m || z + jitter > ep.max_altitude_m) continue;
    for (int col = 0; col < 5; ++col) feasible.push_back({row, col});
  }
  if (feasible.empty())
    throw std::invalid_argument("min_altitude_m: no grid row is within the altitude limits for this window");
  std::uniform_int_distribution<std::size_t> pick(0, feasible.size() - 1);
  Eigen::Vector3d start;
  for (int attempt = 0; attempt < kStartTries; ++attempt) {
    start_cell_ = feasible[pick(rng)];
    const double jy = jitter * unit(rng);
    const double jz = jitter * unit(rng);
    start = Eigen::Vector3d(0.0, window_yz_.x() + (2 - start_cell_.col) * cell + jy,
                            window_yz_.y() + (2 - start_cell_.row) * cell + jz);
    const double yaw = yaw_deg * std::numbers::pi / 180.0;
    if (WindowVisibleFrom(start + params_.uav.camera_forward_m * Eigen::Vector3d(std::cos(yaw), std::sin(yaw), 0)))
      break;
  }
  world_->AddUav(params_.uav, start, yaw_deg * std::numbers::pi / 180.0);
  world_->SetWind(wind_.velocity());
  target_W_ = start;
  physics::UavCommand cmd;
  cmd.p_ref_W = start;
  world_->SetUavCommand(cmd);

  moves_ = 0;
  crossed_ = false;
  done_ = false;
  trajectory_.clear();
  next_record_ms_ = 0.0;
  if (record_) trajectory_.push_back({0.0, start.x(), start.y(), start.z()});
  last_seen_.reset();
  Look();
  // The optimal number of moves: from the geometric state of the start.
  const WindowInfo info = MakeInfo();
  optimal_moves_ = std::abs(info.true_state.row - 2) + std::abs(info.true_state.col - 2);
  return Observe();
}

void WindowCrossing::Look() {
  world_->Snapshot(scene_);
  camera_.Render(scene_, world_->camera_W(), image_);
  physics::AddSensorNoise(params_.sensor.noise_std_gray, rng_, image_);
  sighting_ = perception_.Find(image_);
  if (sighting_) {
    last_seen_ = sighting_;
    last_seen_camera_W_ = world_->camera_W();
  }
}

Eigen::Vector2d WindowCrossing::FacingWallPx(const Eigen::Vector2d& px) const {
  if (camera_.yaw_deg() == 0.0) return px;
  return facing_camera_.ProjectDirection(camera_.Direction(px)).value_or(px);
}

WindowObservation WindowCrossing::Observe() const {
  WindowObservation o;
  o.image = image_;
  o.window_seen = sighting_.has_value();
  o.sighting = sighting_;
  if (sighting_) {
    const Eigen::Vector2d seen = FacingWallPx(sighting_->centre_px);
    o.state = perception_.StateOf(seen);
    o.window_px = sighting_->centre_px;
    o.confidence = sighting_->confidence;
    const double m_per_px = wall_.window_side_m / (0.5 * (sighting_->size_px.x() + sighting_->size_px.y()));
    const Eigen::Vector2d off = seen - Eigen::Vector2d(0.5 * camera_.width(), 0.5 * camera_.height());
    o.offset_cells = off * m_per_px / params_.perception.grid_cell_m;
  }
  return o;
}

void WindowCrossing::PhysicsStep() {
  wind_.Step(params_.world.dt_ms, rng_);
  world_->SetWind(wind_.velocity());
  world_->Step();
  if (record_ && world_->time_ms() >= next_record_ms_ + params_.episode.trajectory_every_ms) {
    next_record_ms_ = world_->time_ms();
    const Eigen::Vector3d p = world_->uav().p_W;
    trajectory_.push_back({next_record_ms_, p.x(), p.y(), p.z()});
  }
}

bool WindowCrossing::FlyTo(const Eigen::Vector3d& target_W) {
  physics::UavCommand cmd;
  cmd.p_ref_W = target_W;
  world_->SetUavCommand(cmd);
  const auto steps = static_cast<int>(params_.episode.settle_ms / params_.world.dt_ms);
  for (int i = 0; i < steps; ++i) {
    if (!world_->finite()) return false;
    PhysicsStep();
    const physics::BodyState s = world_->uav();
    if ((s.p_W - target_W).norm() < params_.episode.settle_tolerance_m && s.v_W.norm() < 0.05) break;
  }
  return world_->finite();
}

WindowStep WindowCrossing::Step(int action) {
  if (action < 0 || action >= kWindowActionCount) {
    std::ostringstream msg;
    msg << "action: must be 0 (up), 1 (down), 2 (left), 3 (right) or 4 (forward) (got " << action << ")";
    throw std::invalid_argument(msg.str());
  }
  return Step(static_cast<WindowAction>(action));
}

WindowStep WindowCrossing::StepOffset(const Eigen::Vector2d& d_yz_m) {
  if (done_) throw std::logic_error("WindowCrossing::StepOffset: the episode has ended; call Reset");
  if (!d_yz_m.allFinite()) throw std::invalid_argument("d_yz_m: must be finite");
  Eigen::Vector3d target = target_W_ + Eigen::Vector3d(0.0, d_yz_m.x(), d_yz_m.y());
  return MoveTo(target);
}

WindowStep WindowCrossing::MoveTo(Eigen::Vector3d target) {
  target.z() = std::clamp(target.z(), params_.episode.min_altitude_m, params_.episode.max_altitude_m);
  target_W_ = target;
  ++moves_;
  const bool ok = FlyTo(target_W_);
  if (ok) Look();
  return FinishMove(ok);
}

WindowStep WindowCrossing::StepCells(int d_row, int d_col, bool centre) {
  if (done_) throw std::logic_error("WindowCrossing::StepCells: the episode has ended; call Reset");
  if (d_row < -1 || d_row > 1) check::Reject("d_row", d_row, "must be -1, 0 or 1");
  if (d_col < -1 || d_col > 1) check::Reject("d_col", d_col, "must be -1, 0 or 1");
  if (d_row == 0 && d_col == 0) check::Reject("d_col", d_col, "a move needs d_row or d_col non-zero");
  const WindowInfo before = MakeInfo();
  const auto allowed = [&](WindowAction a) { return before.allowed[static_cast<std::size_t>(a)]; };
  if (d_row != 0 && !allowed(d_row < 0 ? WindowAction::kUp : WindowAction::kDown))
    check::Reject("d_row", d_row, "leaves the grid or the altitude limits");
  if (d_col != 0 && !allowed(d_col < 0 ? WindowAction::kLeft : WindowAction::kRight))
    check::Reject("d_col", d_col, "leaves the grid");
  const double cell = params_.perception.grid_cell_m;
  // The move's target in cells: up is +z, left is +y.
  Eigen::Vector2d d_cells(-d_col, -d_row);
  std::optional<Eigen::Vector2d> true_px;
  if (centre && oracle_) true_px = camera_.Project(world_->camera_W(), physics::WindowCentreW(wall_, window_yz_));
  if (centre && (oracle_ ? true_px.has_value() : sighting_.has_value())) {
    // Where the window should appear after the move, against where it is, in
    // the perceived state's cells (the window right of the image centre by
    // one cell: the UAV is one cell left of it, col 1). Moving left (+y)
    // moves the window right in the image, moving up moves it down. (The
    // oracle: where the window truly is.)
    const Eigen::Vector2d seen = FacingWallPx(oracle_ ? *true_px : sighting_->centre_px);
    const physics::GridState s = perception_.StateOf(seen);
    const Eigen::Vector2d o = (seen - Eigen::Vector2d(0.5 * camera_.width(), 0.5 * camera_.height())) / perception_.cell_px();
    const Eigen::Vector2d want(2.0 - (s.col + d_col), 2.0 - (s.row + d_row));
    d_cells = want - o;
  }
  Eigen::Vector3d target = target_W_ + Eigen::Vector3d(0.0, d_cells.x() * cell, d_cells.y() * cell);
  return MoveTo(target);
}

WindowStep WindowCrossing::FinishMove(bool ok) {
  WindowStep out;
  out.info = MakeInfo();
  out.info.non_finite = !ok;
  out.reward = -params_.episode.move_cost;
  if (!ok) {
    out.truncated = true;
  } else if (out.info.wall_contact) {
    out.terminated = true;
    out.reward -= 1.0;
  } else if (moves_ >= params_.episode.max_moves) {
    out.truncated = true;
  }
  done_ = out.terminated || out.truncated;
  out.observation = Observe();
  return out;
}

WindowStep WindowCrossing::Step(WindowAction action) {
  const int a = static_cast<int>(action);
  if (a < 0 || a >= kWindowActionCount) return Step(a);
  if (done_) throw std::logic_error("WindowCrossing::Step: the episode has ended; call Reset");
  const WindowInfo before = MakeInfo();
  if (!before.allowed[static_cast<std::size_t>(a)]) {
    std::ostringstream msg;
    msg << "action: " << WindowActionName(action) << " is not allowed now";
    if (sighting_) {
      const physics::GridState s = perception_.StateOf(FacingWallPx(sighting_->centre_px));
      msg << " (perceived state (" << s.row << ", " << s.col << ")";
      msg << (action == WindowAction::kForward ? "; forward needs the centre (2, 2))" : ")");
    } else {
      msg << " (window not seen)";
    }
    throw std::invalid_argument(msg.str());
  }

  const double cell = params_.perception.grid_cell_m;
  if (action != WindowAction::kForward) {
    if (action == WindowAction::kUp) target_W_.z() += cell;
    if (action == WindowAction::kDown) target_W_.z() -= cell;
    if (action == WindowAction::kLeft) target_W_.y() += cell;
    if (action == WindowAction::kRight) target_W_.y() -= cell;
    ++moves_;
    const bool ok = FlyTo(target_W_);
    if (ok) Look();
    return FinishMove(ok);
  }
  return Forward(false);
}

WindowStep WindowCrossing::StepForwardOnMemory() {
  if (done_) throw std::logic_error("WindowCrossing::StepForwardOnMemory: the episode has ended; call Reset");
  if (!last_seen_) throw std::logic_error("WindowCrossing::StepForwardOnMemory: the window was never seen");
  if (sighting_) throw std::logic_error("WindowCrossing::StepForwardOnMemory: the window is seen: use Step(kForward)");
  return Forward(true);
}

WindowStep WindowCrossing::Forward(bool from_memory) {
  WindowStep out;
  bool ok = true;
  // Align on the window's centre as seen, scaled by its apparent size; each
  // further look corrects what the wind left (the position hold has no integrator).
  for (int look = 0; ok && look < params_.episode.align_looks; ++look) {
    if (look > 0) {
      Look();
      if (!sighting_ && !oracle_) break;  // lost while aligning: go on the last alignment
    }
    // The camera sits camera_forward_m ahead of the body's centre along the
    // heading: turned, it is that much to the side; the body is what must pass.
    const double camera_side_m = world_->camera_W().y() - world_->uav().p_W.y();
    if (from_memory && look == 0 && !oracle_) {
      // Where the window was last seen from where the camera was then, and
      // how far the camera has moved since (odometry). The scale from the
      // wall's known distance (not the outline's apparent size, which the
      // heading and an off-axis view distort: a sighting from a cell or two
      // away has no later look to correct it if this one misses).
      const physics::WindowSighting& w = *last_seen_;
      const double depth_m = wall_.distance_m - 0.5 * wall_.thickness_m - last_seen_camera_W_.x();
      const double m_per_px = depth_m / camera_.focal_px();
      const Eigen::Vector2d off =
          FacingWallPx(w.centre_px) - Eigen::Vector2d(0.5 * camera_.width(), 0.5 * camera_.height());
      const Eigen::Vector3d moved = world_->camera_W() - last_seen_camera_W_;
      target_W_.y() -= off.x() * m_per_px + moved.y() - camera_side_m;
      target_W_.z() -= off.y() * m_per_px + moved.z();
    } else if (oracle_) {
      // The true offset of the window's centre from the camera.
      const Eigen::Vector3d c_W = physics::WindowCentreW(wall_, window_yz_);
      target_W_.y() += c_W.y() - world_->camera_W().y() + camera_side_m;
      target_W_.z() += c_W.z() - world_->camera_W().z();
    } else {
      const double m_per_px = wall_.window_side_m / (0.5 * (sighting_->size_px.x() + sighting_->size_px.y()));
      const Eigen::Vector2d off =
          FacingWallPx(sighting_->centre_px) - Eigen::Vector2d(0.5 * camera_.width(), 0.5 * camera_.height());
      target_W_.y() -= off.x() * m_per_px - camera_side_m;
      target_W_.z() -= off.y() * m_per_px;
    }
    ok = FlyTo(target_W_);
  }
  // Then straight ahead until the UAV's rear has cleared the wall.
  const double clear_x = wall_.distance_m + 0.5 * wall_.thickness_m + 0.5 * params_.uav.span_m + 0.05;
  physics::UavCommand cmd;
  cmd.p_ref_W = target_W_;
  cmd.v_ref_W = Eigen::Vector3d(params_.episode.forward_speed_mps, 0, 0);
  cmd.hold_position = {false, true, true};
  world_->SetUavCommand(cmd);
  const double flight_ms = 1000.0 * (clear_x + 1.0) / params_.episode.forward_speed_mps + 2000.0;
  const auto steps = static_cast<int>(flight_ms / params_.world.dt_ms);
  for (int i = 0; ok && i < steps; ++i) {
    PhysicsStep();
    ok = world_->finite();
    if (world_->contacts().uav_wall) break;
    if (world_->uav().p_W.x() > clear_x) {
      crossed_ = true;
      break;
    }
  }
  if (ok) Look();
  out.terminated = ok;
  out.info = MakeInfo();
  out.info.non_finite = !ok;
  if (!ok) {
    out.truncated = true;
    out.terminated = false;
  } else {
    out.reward = out.info.success ? 1.0 : -1.0;
  }
  done_ = true;
  out.observation = Observe();
  return out;
}

WindowInfo WindowCrossing::MakeInfo() const {
  WindowInfo info;
  info.uav = world_->uav();
  info.time_ms = world_->time_ms();
  info.wind_W = wind_.velocity();
  const Eigen::Vector3d c_W = physics::WindowCentreW(wall_, window_yz_);
  const std::optional<Eigen::Vector2d> px = camera_.Project(world_->camera_W(), c_W);
  if (px) {
    info.true_state = perception_.StateOf(FacingWallPx(*px));
    const double half = 0.5 * wall_.window_side_m * camera_.focal_px() / (c_W.x() - world_->camera_W().x());
    info.true_visible = px->x() - half > 0 && px->y() - half > 0 && px->x() + half < camera_.width() &&
                        px->y() + half < camera_.height();
  }
  const bool perceived = sighting_.has_value();
  const physics::GridState ps =
      perceived ? perception_.StateOf(FacingWallPx(sighting_->centre_px)) : physics::GridState{};
  info.perception_correct = perceived && px && ps == info.true_state;
  const bool seen = oracle_ ? px.has_value() : perceived;
  const physics::GridState s = oracle_ ? info.true_state : ps;
  info.moves = moves_;
  info.optimal_moves = optimal_moves_;
  info.wall_contact = world_->contacts_ever().uav_wall;
  info.crossed = crossed_;
  info.success = crossed_ && !info.wall_contact;
  const double cell = params_.perception.grid_cell_m;
  const double z = target_W_.z();
  const bool up_ok = z + cell <= params_.episode.max_altitude_m;
  const bool down_ok = z - cell >= params_.episode.min_altitude_m;
  using A = WindowAction;
  auto& al = info.allowed;
  al[static_cast<std::size_t>(A::kUp)] = up_ok && (!seen || s.row > 0);
  al[static_cast<std::size_t>(A::kDown)] = down_ok && (!seen || s.row < 4);
  al[static_cast<std::size_t>(A::kLeft)] = !seen || s.col > 0;
  al[static_cast<std::size_t>(A::kRight)] = !seen || s.col < 4;
  al[static_cast<std::size_t>(A::kForward)] = seen && s == physics::GridState{2, 2};
  return info;
}

std::optional<WindowAction> GreedyWindowAction(const WindowObservation& obs) {
  if (!obs.window_seen) return std::nullopt;
  if (obs.state.row < 2) return WindowAction::kDown;
  if (obs.state.row > 2) return WindowAction::kUp;
  if (obs.state.col < 2) return WindowAction::kRight;
  if (obs.state.col > 2) return WindowAction::kLeft;
  return WindowAction::kForward;
}

WindowAction OracleWindowAction(const WindowInfo& info) {
  const physics::GridState& s = info.true_state;
  if (s.row < 2) return WindowAction::kDown;
  if (s.row > 2) return WindowAction::kUp;
  if (s.col < 2) return WindowAction::kRight;
  if (s.col > 2) return WindowAction::kLeft;
  return WindowAction::kForward;
}

WindowStep ScriptedWindowStep(const WindowScriptedParams& p, const WindowObservation& obs, WindowCrossing& env) {
  if (!obs.window_seen) throw std::logic_error("ScriptedWindowStep: the window is not seen");
  const bool centred = obs.state == physics::GridState{2, 2} && std::abs(obs.offset_cells.x()) <= p.centred_cells &&
                       std::abs(obs.offset_cells.y()) <= p.centred_cells;
  if (centred) return env.Step(WindowAction::kForward);
  // Window right of / below the image centre: the UAV moves right (-y) / down.
  const double cell = env.params().perception.grid_cell_m;
  return env.StepOffset(-p.gain * cell * obs.offset_cells);
}

}  // namespace spikefly::scenarios
