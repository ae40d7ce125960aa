#include "scenarios/window_crossing.h"

#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "physics/param_checks.h"

namespace spikefly::scenarios {

namespace check = physics::check;

namespace {

// Camera to the wall's near face at the start.
double ViewingDistance(const WindowCrossingParams& p) {
  return p.wall.distance_m - 0.5 * p.wall.thickness_m - p.uav.camera_forward_m;
}

const WindowCrossingParams& Validated(const WindowCrossingParams& p) {
  Validate(p);
  return p;
}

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

void Validate(const WindowCrossingParams& p) {
  physics::Validate(p.world);
  physics::Validate(p.uav, p.world.dt_ms * 1e-3);
  physics::Validate(p.wall);
  physics::Validate(p.camera);
  physics::Validate(p.perception);
  if (p.camera.pitch_deg != 0.0)
    check::Reject("pitch_deg", p.camera.pitch_deg, "must be 0: the grid mapping assumes a level camera");
  const WindowEpisodeParams& e = p.episode;
  check::InRange("start_jitter_cells", e.start_jitter_cells, 0.0, 0.5);
  if (!std::isfinite(e.min_altitude_m) || e.min_altitude_m <= 0.5 * p.uav.height_m)
    check::Reject("min_altitude_m", e.min_altitude_m, "must keep the UAV above the ground");
  check::Ordered("max_altitude_m", e.min_altitude_m, e.max_altitude_m);
  if (!std::isfinite(e.max_altitude_m)) check::Reject("max_altitude_m", e.max_altitude_m, "must be finite");
  check::Positive("settle_ms", e.settle_ms);
  check::Positive("settle_tolerance_m", e.settle_tolerance_m);
  check::InRange("forward_speed_mps", e.forward_speed_mps, 0.05, p.uav.max_speed_mps);
  if (e.max_moves < 1) check::Reject("max_moves", e.max_moves, "must be >= 1");
  if (ViewingDistance(p) <= 0.0)
    check::Reject("distance_m", p.wall.distance_m, "puts the wall behind the camera");
}

WindowCrossing::WindowCrossing(const WindowCrossingParams& p)
    : params_(Validated(p)),
      camera_(p.camera),
      perception_(p.perception, camera_, p.wall.window_side_m, ViewingDistance(p)) {
  image_.create(p.camera.height_px, p.camera.width_px, CV_8UC1);
}

WindowObservation WindowCrossing::Reset(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  world_.emplace(params_.world);
  window_yz_ = physics::SampleWindowCentre(params_.wall, rng);
  world_->AddWall(params_.wall, window_yz_);

  // The start cell: uniform over the cells whose altitude (with any jitter)
  // the UAV may fly at.
  const double cell = params_.perception.grid_cell_m;
  const double jitter = params_.episode.start_jitter_cells * cell;
  std::vector<physics::GridState> feasible;
  for (int row = 0; row < 5; ++row) {
    const double z = window_yz_.y() + (2 - row) * cell;
    if (z - jitter < params_.episode.min_altitude_m || z + jitter > params_.episode.max_altitude_m) continue;
    for (int col = 0; col < 5; ++col) feasible.push_back({row, col});
  }
  if (feasible.empty())
    throw std::invalid_argument("min_altitude_m: no grid row is within the altitude limits for this window");
  std::uniform_int_distribution<std::size_t> pick(0, feasible.size() - 1);
  std::uniform_real_distribution<double> offset(-jitter, jitter);
  start_cell_ = feasible[pick(rng)];
  const double jy = offset(rng);
  const double jz = offset(rng);
  const Eigen::Vector3d start(0.0, window_yz_.x() + (2 - start_cell_.col) * cell + jy,
                              window_yz_.y() + (2 - start_cell_.row) * cell + jz);
  world_->AddUav(params_.uav, start);
  target_W_ = start;
  physics::UavCommand cmd;
  cmd.p_ref_W = start;
  world_->SetUavCommand(cmd);

  moves_ = 0;
  optimal_moves_ = std::abs(start_cell_.row - 2) + std::abs(start_cell_.col - 2);
  crossed_ = false;
  done_ = false;
  Look();
  WindowObservation o;
  o.image = image_;
  o.window_seen = sighting_.has_value();
  if (sighting_) {
    o.state = perception_.StateOf(sighting_->centre_px);
    o.window_px = sighting_->centre_px;
  }
  return o;
}

void WindowCrossing::Look() {
  world_->Snapshot(scene_);
  camera_.Render(scene_, world_->camera_W(), image_);
  sighting_ = perception_.Find(image_);
}

bool WindowCrossing::FlyTo(const Eigen::Vector3d& target_W) {
  physics::UavCommand cmd;
  cmd.p_ref_W = target_W;
  world_->SetUavCommand(cmd);
  const auto steps = static_cast<int>(params_.episode.settle_ms / params_.world.dt_ms);
  for (int i = 0; i < steps; ++i) {
    if (!world_->finite()) return false;
    world_->Step();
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

WindowStep WindowCrossing::Step(WindowAction action) {
  const int a = static_cast<int>(action);
  if (a < 0 || a >= kWindowActionCount) return Step(a);
  if (done_) throw std::logic_error("WindowCrossing::Step: the episode has ended; call Reset");
  const WindowInfo before = MakeInfo();
  if (!before.allowed[static_cast<std::size_t>(a)]) {
    std::ostringstream msg;
    msg << "action: " << WindowActionName(action) << " is not allowed now";
    if (sighting_) {
      const physics::GridState s = perception_.StateOf(sighting_->centre_px);
      msg << " (perceived state (" << s.row << ", " << s.col << ")";
      msg << (action == WindowAction::kForward ? "; forward needs the centre (2, 2))" : ")");
    } else {
      msg << " (window not seen)";
    }
    throw std::invalid_argument(msg.str());
  }

  WindowStep out;
  const double cell = params_.perception.grid_cell_m;
  bool ok = true;
  if (action == WindowAction::kForward) {
    // Align on the window's centre as seen, scaled by its apparent size.
    const double m_per_px = params_.wall.window_side_m / (0.5 * (sighting_->size_px.x() + sighting_->size_px.y()));
    const Eigen::Vector2d off = sighting_->centre_px - Eigen::Vector2d(0.5 * camera_.width(), 0.5 * camera_.height());
    target_W_.y() -= off.x() * m_per_px;
    target_W_.z() -= off.y() * m_per_px;
    ok = FlyTo(target_W_);
    // Then straight ahead until the UAV's rear has cleared the wall.
    const double clear_x = params_.wall.distance_m + 0.5 * params_.wall.thickness_m + 0.5 * params_.uav.span_m + 0.05;
    physics::UavCommand cmd;
    cmd.p_ref_W = target_W_;
    cmd.v_ref_W = Eigen::Vector3d(params_.episode.forward_speed_mps, 0, 0);
    cmd.hold_position = {false, true, true};
    world_->SetUavCommand(cmd);
    const double flight_ms = 1000.0 * (clear_x + 1.0) / params_.episode.forward_speed_mps + 2000.0;
    const auto steps = static_cast<int>(flight_ms / params_.world.dt_ms);
    for (int i = 0; ok && i < steps; ++i) {
      world_->Step();
      ok = world_->finite();
      if (world_->contacts().uav_wall) break;
      if (world_->uav().p_W.x() > clear_x) {
        crossed_ = true;
        break;
      }
    }
    Look();
    out.terminated = ok;
  } else {
    if (action == WindowAction::kUp) target_W_.z() += cell;
    if (action == WindowAction::kDown) target_W_.z() -= cell;
    if (action == WindowAction::kLeft) target_W_.y() += cell;
    if (action == WindowAction::kRight) target_W_.y() -= cell;
    ++moves_;
    ok = FlyTo(target_W_);
    if (ok) Look();
  }

  out.info = MakeInfo();
  out.info.non_finite = !ok;
  if (!ok) {
    out.truncated = true;
    out.terminated = false;
  } else if (out.terminated) {
    out.reward = out.info.success ? 1.0 : -1.0;
  } else if (out.info.wall_contact) {
    out.terminated = true;
    out.reward = -1.0;
  } else if (moves_ >= params_.episode.max_moves) {
    out.truncated = true;
  }
  done_ = out.terminated || out.truncated;
  out.observation.image = image_;
  out.observation.window_seen = sighting_.has_value();
  if (sighting_) {
    out.observation.state = perception_.StateOf(sighting_->centre_px);
    out.observation.window_px = sighting_->centre_px;
  }
  return out;
}

WindowInfo WindowCrossing::MakeInfo() const {
  WindowInfo info;
  info.uav = world_->uav();
  info.time_ms = world_->time_ms();
  const Eigen::Vector3d c_W = physics::WindowCentreW(params_.wall, window_yz_);
  const std::optional<Eigen::Vector2d> px = camera_.Project(world_->camera_W(), c_W);
  if (px) {
    info.true_state = perception_.StateOf(*px);
    const double half = 0.5 * params_.wall.window_side_m * camera_.focal_px() / (c_W.x() - world_->camera_W().x());
    info.true_visible = px->x() - half > 0 && px->y() - half > 0 && px->x() + half < camera_.width() &&
                        px->y() + half < camera_.height();
  }
  const bool seen = sighting_.has_value();
  const physics::GridState s = seen ? perception_.StateOf(sighting_->centre_px) : physics::GridState{};
  info.perception_correct = seen && px && s == info.true_state;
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

}  // namespace spikefly::scenarios
