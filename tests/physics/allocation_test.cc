// Counts heap allocations (ours through operator new, Bullet's through its
// allocator hook) around physics steps and camera frames. Our code never
// allocates after set-up; Bullet allocates a few small blocks only when a
// pair of bodies first comes within broadphase range (its pair cache and
// manifold lists grow), never in the steps in between.
#include <cstdlib>
#include <new>

#include <LinearMath/btAlignedAllocator.h>
#include <gtest/gtest.h>

#include "tests/allocation_counter.h"

#include "physics/camera.h"
#include "physics/events.h"
#include "physics/world.h"

namespace {
thread_local long g_bullet_allocations = 0;

void* CountedAlloc(std::size_t n) {
  spikefly::CountAllocation();
  ++g_bullet_allocations;
  return std::malloc(n);
}
void PlainFree(void* p) { std::free(p); }
}  // namespace


namespace spikefly::physics {
namespace {

TEST(AllocationTest, PhysicsStepsAndCameraFramesAllocateNothing) {
  btAlignedAllocSetCustom(CountedAlloc, PlainFree);
  World world(WorldParams{});
  WallParams wall;
  world.AddWall(wall, {0.0, 2.0});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  // A ball that hits the UAV mid-way: contacts appear while counting.
  world.AddBall(BallParams{}, {2.0, 0.0, 1.5}, {-3.0, 0.0, 0.5 * 9.81 * (1.75 / 3.0)});
  const Camera cam(CameraParams{});
  const Camera big(CameraParams{160, 120, 90.0, 0.0, 31.0});
  Scene scene;
  CameraCache cache;
  cv::Mat a, b, c;
  std::vector<PixelEvent> events;
  events.reserve(static_cast<std::size_t>(cam.width() * cam.height()));
  world.Step();
  world.Snapshot(scene);
  cam.Render(scene, world.camera_W(), a);
  cam.Render(scene, world.camera_W(), b, cache);
  big.Render(scene, world.camera_W(), c);

  const long before = spikefly::HeapAllocations();
  const long bullet_before = g_bullet_allocations;
  int steps_allocating = 0;
  for (int n = 0; n < 3000; ++n) {
    const long b0 = g_bullet_allocations;
    world.Step();
    steps_allocating += g_bullet_allocations != b0;
    if (n % 32 == 0) {
      world.Snapshot(scene);
      std::swap(a, b);
      cam.Render(scene, world.camera_W(), b, cache);
      big.Render(scene, world.camera_W(), c);
      EncodeEvents(a, b, EventParams{}, events);
    }
  }
  const long bullet = g_bullet_allocations - bullet_before;
  const long ours = spikefly::HeapAllocations() - before - bullet;
  btAlignedAllocSetCustom(std::malloc, PlainFree);
  EXPECT_TRUE(world.contacts_ever().uav_ball) << "the counted steps should include a contact";
  EXPECT_EQ(ours, 0);
  // Only when the ball first comes near the UAV, the ground or a wall piece:
  // at most once per pair of bodies that can meet.
  EXPECT_LE(steps_allocating, 4);
  std::printf("Bullet: %ld allocations in %d of 3000 steps\n", bullet, steps_allocating);
}

TEST(AllocationTest, BulletStepsWithoutNewPairsAllocateNothing) {
  btAlignedAllocSetCustom(CountedAlloc, PlainFree);
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  world.AddBall(BallParams{}, {3.0, 0.0, 20.0}, {0.0, 0.0, 5.0});  // far above everything
  for (int n = 0; n < 10; ++n) world.Step();
  const long before = spikefly::HeapAllocations();
  for (int n = 0; n < 1000; ++n) world.Step();
  const long during = spikefly::HeapAllocations() - before;
  btAlignedAllocSetCustom(std::malloc, PlainFree);
  EXPECT_EQ(during, 0);
}

}  // namespace
}  // namespace spikefly::physics
