// Window crossing (docs/design.md §4, paper §4.2): a wall with a square window
// ahead; the UAV finds the window in its camera image (Canny + contours),
// maps the window's place in the image to a 5x5 grid state, moves one grid
// cell per action and, once centred, flies forward through the window.
// One Step is one decision: the move is flown out (1 ms physics steps) until
// the UAV settles, then a new image is taken.
//
// The default task has what real flight has (docs/scenarios.md): a steady
// wind per episode plus gusts acting on the UAV through Bullet (its position
// hold is a soft one, so the wind pushes it off its target and moves end
// between cells), window sides of 0.8-1.5 m, walls 3-6 m ahead, a start
// anywhere in the grid's span, sensor noise and a textured, unevenly lit
// wall. CleanWindowTask() is the paper's clean case.
#ifndef SPIKEFLY_SCENARIOS_WINDOW_CROSSING_H_
#define SPIKEFLY_SCENARIOS_WINDOW_CROSSING_H_

#include <array>
#include <cstdint>
#include <optional>
#include <random>
#include <type_traits>
#include <vector>

#include <opencv2/core.hpp>

#include "physics/camera.h"
#include "physics/geometry.h"
#include "physics/uav.h"
#include "physics/wall.h"
#include "physics/wind.h"
#include "physics/window_perception.h"
#include "physics/world.h"
#include "scenarios/step_result.h"

namespace spikefly::scenarios {

// Up/down/left/right move the UAV one grid cell (as in the gridworld: up =
// row - 1 = higher, left = col - 1 = towards +y); forward, allowed only in
// the centre state, aligns on the window and flies through it.
enum class WindowAction : int { kUp = 0, kDown = 1, kLeft = 2, kRight = 3, kForward = 4 };
inline constexpr int kWindowActionCount = 5;
const char* WindowActionName(WindowAction a);

// Episode set-up and limits. Each episode draws the window's side from
// wall.window_side_m +- window_side_spread_m and the wall's distance from
// wall.distance_m +- distance_spread_m (uniform); the UAV knows both (the
// mission data), not where the window is.
struct WindowEpisodeParams {
  double start_jitter_cells = 0.5;   // UAV start offset inside its grid cell, uniform in +-this (0.5: anywhere)
  double start_yaw_max_deg = 10.0;   // UAV start heading uniform in +-this (the heading hold keeps it; 0: facing the wall)
  double window_side_spread_m = 0.35;  // window side uniform in wall.window_side_m +- this
  double distance_spread_m = 1.5;    // wall distance uniform in wall.distance_m +- this
  double min_altitude_m = 0.4;       // lowest UAV altitude a state may need
  double max_altitude_m = 6.0;       // highest UAV altitude a state may need
  double settle_ms = 3000.0;         // longest a move may take
  double settle_tolerance_m = 0.01;  // a move is done within this distance of its target
  double forward_speed_mps = 1.0;    // speed of the final pass through the window
  int align_looks = 2;               // look-and-correct passes on the window before the final pass
  int max_moves = 30;                // the episode is truncated after this many moves
  double move_cost = 0.01;           // reward per move (the cost of time)
  double trajectory_every_ms = 25;   // spacing of the recorded trajectory (when recording)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowEpisodeParams>
void VisitFields(Params& p, Visitor&& v) {
  v("start_jitter_cells", p.start_jitter_cells, "UAV start offset inside its grid cell (+-cells; 0.5: anywhere)");
  v("start_yaw_max_deg", p.start_yaw_max_deg,
    "UAV start heading uniform in +-this; the heading hold keeps it, the camera turns with it (0: facing the wall)");
  v("window_side_spread_m", p.window_side_spread_m, "window side uniform in wall.window_side_m +- this");
  v("distance_spread_m", p.distance_spread_m, "wall distance uniform in wall.distance_m +- this");
  v("min_altitude_m", p.min_altitude_m, "lowest UAV altitude a state may need");
  v("max_altitude_m", p.max_altitude_m, "highest UAV altitude a state may need");
  v("settle_ms", p.settle_ms, "longest a move may take");
  v("settle_tolerance_m", p.settle_tolerance_m, "a move is done within this distance of its target");
  v("forward_speed_mps", p.forward_speed_mps, "speed of the final pass through the window");
  v("align_looks", p.align_looks, "look-and-correct passes on the window before the final pass");
  v("max_moves", p.max_moves, "the episode is truncated after this many moves");
  v("move_cost", p.move_cost, "reward per move (the cost of time)");
  v("trajectory_every_ms", p.trajectory_every_ms, "spacing of the recorded trajectory (when recording)");
}

// What the camera adds to the rendered image: sensor noise, a textured and
// unevenly lit wall (the texture and the light's slope are drawn per episode).
struct WindowSensorParams {
  double noise_std_gray = 6.0;           // Gaussian sensor noise per pixel (gray levels of 255)
  double texture_contrast = 0.1;         // wall texture: brightness *= 1 + contrast * n, n in [-1, 1]
  double texture_cell_m = 0.4;           // size of the texture's blotches on the wall
  double light_gradient_max_per_m = 0.08;  // light slope across the wall, uniform in +-this per axis
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowSensorParams>
void VisitFields(Params& p, Visitor&& v) {
  v("noise_std_gray", p.noise_std_gray, "Gaussian sensor noise per pixel (gray levels)");
  v("texture_contrast", p.texture_contrast, "wall texture: brightness *= 1 + contrast * n, n in [-1, 1]");
  v("texture_cell_m", p.texture_cell_m, "size of the wall texture's blotches");
  v("light_gradient_max_per_m", p.light_gradient_max_per_m, "light slope across the wall, uniform in +-this per axis");
}
void Validate(const WindowSensorParams& p);

// The window task's camera: larger than the ball task's, and level.
inline physics::CameraParams DefaultWindowCamera() {
  physics::CameraParams c;
  c.width_px = 160;
  c.height_px = 120;
  c.hfov_deg = 90.0;
  c.pitch_deg = 0.0;
  return c;
}

// The window task's UAV: an optical-flow / visual-inertial position hold is
// soft (gains 3/s and 1/s, no integrator) and the rotors' drag couples it to
// the air, so a 2 m/s wind holds it about 0.27 m off its target.
inline physics::UavParams DefaultWindowUav() {
  physics::UavParams u;
  u.velocity_gain_per_s = 3.0;
  u.position_gain_per_s = 1.0;
  u.drag_n_per_mps = 0.6;
  return u;
}

// Blur before Canny: the default images are noisy.
inline physics::PerceptionParams DefaultWindowPerception() {
  physics::PerceptionParams p;
  p.blur_sigma_px = 1.0;
  return p;
}

// The wall's nominal window side and distance of the default (varied) task.
inline physics::WallParams DefaultWindowWall() {
  physics::WallParams w;
  w.window_side_m = 1.15;
  w.distance_m = 4.5;
  return w;
}

// Everything that configures the scenario, one struct per component.
struct WindowCrossingParams {
  physics::WorldParams world;
  physics::UavParams uav = DefaultWindowUav();
  physics::WallParams wall = DefaultWindowWall();
  physics::CameraParams camera = DefaultWindowCamera();
  physics::PerceptionParams perception = DefaultWindowPerception();
  physics::WindParams wind;
  WindowSensorParams sensor;
  WindowEpisodeParams episode;
};

// The paper's clean task (the pre-wind default): calm air, the stiff
// position hold, a 1 m window in a plain wall 4 m ahead, noise-free images,
// the start within +-0.3 of a cell around a cell centre, one alignment look.
WindowCrossingParams CleanWindowTask();

// Calls v(group_name, group_struct) for each component struct.
template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowCrossingParams>
void VisitGroups(Params& p, Visitor&& v) {
  v("world", p.world);
  v("uav", p.uav);
  v("wall", p.wall);
  v("camera", p.camera);
  v("perception", p.perception);
  v("wind", p.wind);
  v("sensor", p.sensor);
  v("episode", p.episode);
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const WindowCrossingParams& p);

// What the agent sees. `image` shares the environment's buffer and stays
// valid until the next Step or Reset.
struct WindowObservation {
  cv::Mat image;                  // camera frame, CV_8UC1
  bool window_seen = false;       // perception found the window
  physics::GridState state;       // perceived grid state (meaningful when window_seen)
  Eigen::Vector2d window_px = Eigen::Vector2d::Zero();  // where it was seen
  double confidence = 0.0;        // perception's confidence in [0, 1] (0: not found)
  // The window's offset from straight ahead, in grid cells (right, down
  // positive in the image), from its seen centre and size and the known side.
  // (Both the state and the offset are of the camera turned to face the wall: the heading is known.)
  Eigen::Vector2d offset_cells = Eigen::Vector2d::Zero();
  std::optional<physics::WindowSighting> sighting;  // the outline found, if any (in the image)
};

// The truth and the outcome so far.
struct WindowInfo {
  physics::GridState true_state;    // grid state from geometry (pinhole projection)
  bool true_visible = false;        // the window lies wholly inside the image
  bool perception_correct = false;  // window_seen and state == true_state
  std::array<bool, kWindowActionCount> allowed{};  // actions Step accepts now
  int moves = 0;                    // grid moves so far
  int optimal_moves = 0;            // Manhattan distance of the start state to (2, 2)
  bool wall_contact = false;
  bool crossed = false;             // passed the wall plane
  bool success = false;             // crossed with no wall contact
  bool non_finite = false;
  physics::BodyState uav;
  double time_ms = 0.0;
  Eigen::Vector3d wind_W = Eigen::Vector3d::Zero();  // air velocity now
};

using WindowStep = StepResult<WindowObservation, WindowInfo>;

// One window-crossing episode at a time.
class WindowCrossing {
 public:
  // Validates p.
  explicit WindowCrossing(const WindowCrossingParams& p = {});

  const WindowCrossingParams& params() const { return params_; }
  // The camera of this episode (turned with the UAV's heading).
  const physics::Camera& camera() const { return camera_; }
  // The UAV's heading of this episode (degrees, + towards +y).
  double yaw_deg() const { return camera_.yaw_deg(); }
  // An image point of this episode's camera as the same camera facing the
  // wall (yaw 0) would see it: what the grid mapping and the alignment use
  // (the heading is known, from the attitude estimate).
  Eigen::Vector2d FacingWallPx(const Eigen::Vector2d& px) const;
  const physics::WindowPerception& perception() const { return perception_; }

  // Starts an episode: window placement and UAV start cell drawn from seed.
  WindowObservation Reset(std::uint64_t seed);
  // Flies one decision. Throws std::invalid_argument naming "action" for a
  // value outside the enum or an action not allowed now (see info.allowed),
  // std::logic_error after the episode ended.
  WindowStep Step(WindowAction action);
  WindowStep Step(int action);
  // Flies one free lateral move of the target by d_yz_m (y left, z up): the
  // scripted controller's proportional step. Counts as a move.
  WindowStep StepOffset(const Eigen::Vector2d& d_yz_m);
  // Flies one move of d_row, d_col grid cells (each -1, 0 or 1, not both 0;
  // up = row - 1, left = col - 1): with both non-zero, a diagonal move. With
  // `centre` and the window seen, the move also takes out where in its cell
  // the window was seen: it ends where the window should appear at the centre
  // of the cell it leads to (the window seen right of its cell's centre: the
  // move ends that much further left; the oracle: the window's true place). Counts as one move. Throws
  // std::invalid_argument naming "d_row"/"d_col" for a value out of range or
  // a move off the grid or the altitude limits (the components' info.allowed).
  WindowStep StepCells(int d_row, int d_col, bool centre);
  // Forward with the window not seen now, on where it was last seen: the UAV
  // aligns on that sighting, corrected by its own displacement since (its
  // odometry), then looks and corrects as Step(kForward) does and flies
  // through. Throws std::logic_error when the window was never seen in this
  // episode, the episode has ended, or the window is seen now (use Step(kForward)).
  WindowStep StepForwardOnMemory();
  // Whether the window has been seen in this episode (what StepForwardOnMemory needs).
  bool remembers_window() const { return last_seen_.has_value(); }

  bool done() const { return done_; }
  // The truth and the allowed actions now (what the next Step's info would start from).
  WindowInfo info() const { return MakeInfo(); }
  const physics::World& world() const { return *world_; }
  physics::World& mutable_world() { return *world_; }
  Eigen::Vector2d window_yz() const { return window_yz_; }
  // This episode's wall (its window side and distance drawn at Reset).
  const physics::WallParams& wall() const { return wall_; }
  // The grid state the start was drawn in.
  physics::GridState start_cell() const { return start_cell_; }
  // The steady wind of this episode.
  Eigen::Vector3d steady_wind() const { return wind_.steady(); }

  // Records the UAV's path ([t_ms, x, y, z] every trajectory_every_ms) from
  // the next Reset on; off by default (recording allocates).
  void set_record_trajectory(bool on) { record_ = on; }
  // The oracle's view: the allowed actions and the final alignment use the
  // true window position instead of the perceived one (a baseline).
  void set_oracle(bool on) { oracle_ = on; }
  const std::vector<std::array<double, 4>>& trajectory() const { return trajectory_; }

 private:
  void Look();
  // The final pass: align (the first correction from the last sighting when `from_memory`), fly through.
  WindowStep Forward(bool from_memory);
  WindowInfo MakeInfo() const;
  WindowObservation Observe() const;
  // One physics step with the wind.
  void PhysicsStep();
  // Flies to target (position hold), at most settle_ms; false if diverged.
  bool FlyTo(const Eigen::Vector3d& target_W);
  // Ends a lateral move: limits, rewards.
  WindowStep FinishMove(bool ok);
  // One lateral move to target (altitude clamped to the limits): counted,
  // flown, looked from, finished.
  WindowStep MoveTo(Eigen::Vector3d target);
  bool WindowVisibleFrom(const Eigen::Vector3d& p_WC) const;

  WindowCrossingParams params_;
  physics::Camera camera_;         // this episode's (yawed)
  physics::Camera facing_camera_;  // the same camera facing the wall
  physics::WindowPerception perception_;
  physics::Wind wind_;
  std::mt19937_64 rng_;
  physics::WallParams wall_;
  std::optional<physics::World> world_;
  Eigen::Vector2d window_yz_ = Eigen::Vector2d::Zero();
  physics::GridState start_cell_;
  bool record_ = false;
  bool oracle_ = false;
  std::vector<std::array<double, 4>> trajectory_;
  double next_record_ms_ = 0.0;
  Eigen::Vector3d target_W_ = Eigen::Vector3d::Zero();
  physics::Scene scene_;
  cv::Mat image_;
  std::optional<physics::WindowSighting> sighting_;
  std::optional<physics::WindowSighting> last_seen_;  // the last sighting of this episode
  Eigen::Vector3d last_seen_camera_W_ = Eigen::Vector3d::Zero();  // where the camera was then
  int moves_ = 0;
  int optimal_moves_ = 0;
  bool crossed_ = false;
  bool done_ = true;
};

// The optimal gridworld policy for destination (2, 2) on the perceived
// state: one move towards the centre (rows first), forward once there.
// Empty when the window is not seen.
std::optional<WindowAction> GreedyWindowAction(const WindowObservation& obs);

// The same policy on the true (geometric) state: the oracle that knows where
// the window is.
WindowAction OracleWindowAction(const WindowInfo& info);

// The scripted controller a drone engineer writes in an afternoon: centre on
// the perceived window with a proportional law, then fly forward.
struct WindowScriptedParams {
  double gain = 1.0;            // lateral move = gain * the window's perceived offset (metres)
  double centred_cells = 0.2;   // forward once the perceived offset is within this (cells, each axis)
  int relooks = 2;              // window not found: hover and look again up to this many times (each a move)
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowScriptedParams>
void VisitFields(Params& p, Visitor&& v) {
  v("gain", p.gain, "lateral move = gain * the window's perceived offset");
  v("centred_cells", p.centred_cells, "fly forward once the perceived offset is within this (cells, each axis)");
  v("relooks", p.relooks, "window not found: hover and look again up to this many times (each counts as a move)");
}
void Validate(const WindowScriptedParams& p);

// Runs the scripted controller's next step on env (which must have a live
// episode whose last observation is obs, the window seen in it): forward
// when centred, else one proportional move. (Not seen: the caller hovers and
// looks again, StepOffset of zero, up to relooks times.)
WindowStep ScriptedWindowStep(const WindowScriptedParams& p, const WindowObservation& obs, WindowCrossing& env);

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_WINDOW_CROSSING_H_
