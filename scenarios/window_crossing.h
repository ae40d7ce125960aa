// Window crossing (DESIGN.md §4, paper §4.2): a wall with a square window
// ahead; the UAV finds the window in its camera image (Canny + contours),
// maps the window's place in the image to a 5x5 grid state, moves one grid
// cell per action and, once centred, flies forward through the window.
// One Step is one decision: the move is flown out (1 ms physics steps) until
// the UAV settles, then a new image is taken.
#ifndef SPIKEFLY_SCENARIOS_WINDOW_CROSSING_H_
#define SPIKEFLY_SCENARIOS_WINDOW_CROSSING_H_

#include <array>
#include <cstdint>
#include <optional>
#include <type_traits>

#include <opencv2/core.hpp>

#include "physics/camera.h"
#include "physics/geometry.h"
#include "physics/uav.h"
#include "physics/wall.h"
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

// Episode set-up and limits.
struct WindowEpisodeParams {
  double start_jitter_cells = 0.3;   // UAV start offset inside its grid cell, uniform in +-this
  double min_altitude_m = 0.4;       // lowest UAV altitude a state may need
  double max_altitude_m = 6.0;       // highest UAV altitude a state may need
  double settle_ms = 3000.0;         // longest a move may take
  double settle_tolerance_m = 0.01;  // a move is done within this distance of its target
  double forward_speed_mps = 1.0;    // speed of the final pass through the window
  int max_moves = 30;                // the episode is truncated after this many moves
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowEpisodeParams>
void VisitFields(Params& p, Visitor&& v) {
  v("start_jitter_cells", p.start_jitter_cells, "UAV start offset inside its grid cell (+-cells)");
  v("min_altitude_m", p.min_altitude_m, "lowest UAV altitude a state may need");
  v("max_altitude_m", p.max_altitude_m, "highest UAV altitude a state may need");
  v("settle_ms", p.settle_ms, "longest a move may take");
  v("settle_tolerance_m", p.settle_tolerance_m, "a move is done within this distance of its target");
  v("forward_speed_mps", p.forward_speed_mps, "speed of the final pass through the window");
  v("max_moves", p.max_moves, "the episode is truncated after this many moves");
}

// The window task's camera: larger than the ball task's, and level.
inline physics::CameraParams DefaultWindowCamera() {
  physics::CameraParams c;
  c.width_px = 160;
  c.height_px = 120;
  c.hfov_deg = 90.0;
  c.pitch_deg = 0.0;
  return c;
}

// Everything that configures the scenario, one struct per component.
struct WindowCrossingParams {
  physics::WorldParams world;
  physics::UavParams uav;
  physics::WallParams wall;
  physics::CameraParams camera = DefaultWindowCamera();
  physics::PerceptionParams perception;
  WindowEpisodeParams episode;
};

// Calls v(group_name, group_struct) for each component struct.
template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WindowCrossingParams>
void VisitGroups(Params& p, Visitor&& v) {
  v("world", p.world);
  v("uav", p.uav);
  v("wall", p.wall);
  v("camera", p.camera);
  v("perception", p.perception);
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
};

using WindowStep = StepResult<WindowObservation, WindowInfo>;

// One window-crossing episode at a time.
class WindowCrossing {
 public:
  // Validates p.
  explicit WindowCrossing(const WindowCrossingParams& p = {});

  const WindowCrossingParams& params() const { return params_; }
  const physics::Camera& camera() const { return camera_; }
  const physics::WindowPerception& perception() const { return perception_; }

  // Starts an episode: window placement and UAV start cell drawn from seed.
  WindowObservation Reset(std::uint64_t seed);
  // Flies one decision. Throws std::invalid_argument naming "action" for a
  // value outside the enum or an action not allowed now (see info.allowed),
  // std::logic_error after the episode ended.
  WindowStep Step(WindowAction action);
  WindowStep Step(int action);

  bool done() const { return done_; }
  const physics::World& world() const { return *world_; }
  physics::World& mutable_world() { return *world_; }
  Eigen::Vector2d window_yz() const { return window_yz_; }
  // The grid state the start was drawn in.
  physics::GridState start_cell() const { return start_cell_; }

 private:
  void Look();
  WindowInfo MakeInfo() const;
  // Flies to target (position hold), at most settle_ms; false if diverged.
  bool FlyTo(const Eigen::Vector3d& target_W);

  WindowCrossingParams params_;
  physics::Camera camera_;
  physics::WindowPerception perception_;
  std::optional<physics::World> world_;
  Eigen::Vector2d window_yz_ = Eigen::Vector2d::Zero();
  physics::GridState start_cell_;
  Eigen::Vector3d target_W_ = Eigen::Vector3d::Zero();
  physics::Scene scene_;
  cv::Mat image_;
  std::optional<physics::WindowSighting> sighting_;
  int moves_ = 0;
  int optimal_moves_ = 0;
  bool crossed_ = false;
  bool done_ = true;
};

// The optimal gridworld policy for destination (2, 2) on the perceived
// state: one move towards the centre (rows first), forward once there.
// Empty when the window is not seen.
std::optional<WindowAction> GreedyWindowAction(const WindowObservation& obs);

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_WINDOW_CROSSING_H_
