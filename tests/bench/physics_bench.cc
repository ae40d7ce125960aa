// Benchmarks of the Bullet worlds, the camera, the event coder, the window
// perception and a whole ball-avoidance episode (not tests: they print
// numbers).
//   build/tests/spikefly_bench --benchmark_filter='BM_(Physics|Camera|Event|Ball|Window)'
#include <cstdint>
#include <vector>

#include <benchmark/benchmark.h>

#include "physics/camera.h"
#include "physics/events.h"
#include "physics/wall.h"
#include "physics/window_perception.h"
#include "physics/world.h"
#include "scenarios/ball_avoidance.h"
#include "scenarios/window_crossing.h"

namespace spikefly::physics {
namespace {

// One 1 ms step of the ball task's world: UAV under its flight controller,
// ball in flight with drag (put back every 500 steps, before it lands).
void BM_PhysicsStep(benchmark::State& state) {
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  world.AddBall(BallParams{}, {4, 0.5, 1.5}, {-4, 0, 3});
  UavCommand cmd = world.uav_command();
  cmd.hold_position = {true, false, true};
  int n = 0;
  for (auto _ : state) {
    if (++n % 500 == 0) {
      world.SetBallState({4, 0.5, 1.5}, {-4, 0, 3});
      cmd.v_ref_W.y() = -cmd.v_ref_W.y() + 0.5;
      world.SetUavCommand(cmd);
    }
    world.Step();
    benchmark::DoNotOptimize(world.contacts());
  }
}
BENCHMARK(BM_PhysicsStep);

// A fresh world for one episode: Bullet set-up, ground, UAV, ball.
void BM_WorldSetUp(benchmark::State& state) {
  for (auto _ : state) {
    World world(WorldParams{});
    world.AddUav(UavParams{}, {0, 0, 1.5});
    world.AddBall(BallParams{}, {4, 0.5, 1.5}, {-4, 0, 3});
    benchmark::DoNotOptimize(world.steps());
  }
}
BENCHMARK(BM_WorldSetUp);

// One camera frame of the ball task (ground + ball) at range(0) x range(1),
// and of the window task (ground + wall with window) at the window size.
void BM_CameraFrame(benchmark::State& state) {
  CameraParams p;
  p.width_px = static_cast<int>(state.range(0));
  p.height_px = static_cast<int>(state.range(1));
  const bool wall = state.range(2) != 0;
  if (wall) p.pitch_deg = 0.0;
  const Camera cam(p);
  Scene scene;
  if (wall) {
    for (const Box& b : WallPieces(WallParams{}, {0.3, 2.0})) scene.boxes[static_cast<std::size_t>(scene.n_boxes++)] = b;
  } else {
    scene.n_spheres = 1;
    scene.spheres[0].c_W = {2.5, 0.2, 2.1};
    scene.spheres[0].radius_m = 0.123;
  }
  cv::Mat img;
  const Eigen::Vector3d c(0.25, 0.0, 1.5);
  cam.Render(scene, c, img);
  for (auto _ : state) {
    cam.Render(scene, c, img);
    benchmark::DoNotOptimize(img.data);
  }
  state.counters["pixels/s"] = benchmark::Counter(static_cast<double>(p.width_px * p.height_px),
                                                  benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_CameraFrame)->ArgNames({"w", "h", "wall"})->Args({64, 48, 0})->Args({160, 120, 1})->Args({160, 120, 0});

// The ball task's frame as the environment renders it: the static ground is
// cached while the UAV holds its altitude, only the ball's pixels are traced.
void BM_CameraFrameCached(benchmark::State& state) {
  const Camera cam(CameraParams{});
  Scene scene;
  scene.n_spheres = 1;
  scene.spheres[0].c_W = {2.5, 0.2, 2.1};
  scene.spheres[0].radius_m = 0.123;
  CameraCache cache;
  cv::Mat img;
  double y = 0.0;
  for (auto _ : state) {
    y += 1e-3;  // flying sideways keeps the cache
    cam.Render(scene, {0.25, y, 1.5}, img, cache);
    benchmark::DoNotOptimize(img.data);
  }
}
BENCHMARK(BM_CameraFrameCached);

// Differential coding of one 64x48 frame pair (a ball that moved).
void BM_EventFrame(benchmark::State& state) {
  const Camera cam(CameraParams{});
  Scene scene;
  scene.n_spheres = 1;
  scene.spheres[0].radius_m = 0.123;
  cv::Mat a, b;
  scene.spheres[0].c_W = {2.5, 0.2, 2.1};
  cam.Render(scene, {0.25, 0, 1.5}, a);
  scene.spheres[0].c_W = {2.37, 0.2, 2.05};
  cam.Render(scene, {0.25, 0, 1.5}, b);
  std::vector<PixelEvent> events;
  events.reserve(a.total());
  for (auto _ : state) {
    EncodeEvents(a, b, EventParams{}, events);
    benchmark::DoNotOptimize(events.data());
  }
  state.counters["events"] = static_cast<double>(events.size());
}
BENCHMARK(BM_EventFrame);

// Canny + contours + grid state on one window-task image (160x120).
void BM_WindowPerception(benchmark::State& state) {
  const scenarios::WindowCrossingParams wp;
  const Camera cam(wp.camera);
  const double d = wp.wall.distance_m - 0.5 * wp.wall.thickness_m - wp.uav.camera_forward_m;
  WindowPerception perception(wp.perception, cam, wp.wall.window_side_m, d);
  Scene scene;
  for (const Box& b : WallPieces(wp.wall, {0.3, 2.0})) scene.boxes[static_cast<std::size_t>(scene.n_boxes++)] = b;
  cv::Mat img;
  cam.Render(scene, {0.25, -0.4, 1.6}, img);
  for (auto _ : state) {
    const auto seen = perception.Find(img);
    benchmark::DoNotOptimize(seen);
  }
}
BENCHMARK(BM_WindowPerception);

}  // namespace
}  // namespace spikefly::physics

namespace spikefly::scenarios {
namespace {

// One whole ball-avoidance episode per iteration, always hovering: a fresh
// Bullet world, about 1 s of 1 ms steps, a 64x48 frame and its events every
// 1000/31 ms. "x_real_time" = simulated time / wall time.
void BM_BallEpisode(benchmark::State& state) {
  BallAvoidance env;
  std::uint64_t seed = 1;
  double simulated_ms = 0.0;
  std::int64_t steps = 0, frames = 0;
  for (auto _ : state) {
    env.Reset(seed++);
    BallStep s;
    do {
      s = env.Step(BallAction::kHover);
      ++steps;
      frames += s.observation.frame_ready;
    } while (!s.terminated && !s.truncated);
    simulated_ms += s.observation.time_ms;
  }
  const double it = static_cast<double>(state.iterations());
  state.counters["steps"] = static_cast<double>(steps) / it;
  state.counters["frames"] = static_cast<double>(frames) / it;
  state.counters["x_real_time"] = benchmark::Counter(simulated_ms * 1e-3, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BallEpisode)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace spikefly::scenarios
