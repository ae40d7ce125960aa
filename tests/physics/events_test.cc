// Differential coding: a static scene gives no events, a moving ball gives
// events at its image position with the sign of the change.
#include <cmath>

#include <gtest/gtest.h>

#include "physics/camera.h"
#include "physics/events.h"
#include "physics/world.h"

namespace spikefly::physics {
namespace {

TEST(EventsTest, StaticSceneAndLateralFlightOverStaticBackgroundGiveNoEvents) {
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  const Camera cam(CameraParams{});
  Scene scene;
  cv::Mat a, b;
  std::vector<PixelEvent> events;
  world.Snapshot(scene);
  cam.Render(scene, world.camera_W(), a);
  for (int n = 0; n < 32; ++n) world.Step();
  world.Snapshot(scene);
  cam.Render(scene, world.camera_W(), b);
  EncodeEvents(a, b, EventParams{}, events);
  EXPECT_TRUE(events.empty());
  // Flying sideways over the plain ground changes nothing either.
  UavCommand cmd = world.uav_command();
  cmd.hold_position = {true, false, true};
  cmd.v_ref_W.y() = 3.0;
  world.SetUavCommand(cmd);
  for (int n = 0; n < 300; ++n) world.Step();
  world.Snapshot(scene);
  cam.Render(scene, world.camera_W(), a);
  EncodeEvents(b, a, EventParams{}, events);
  EXPECT_TRUE(events.empty()) << events.size() << " events";
}

TEST(EventsTest, AMovingBallGivesEventsAtItsImagePosition) {
  World world(WorldParams{});
  world.AddUav(UavParams{}, {0, 0, 1.5});
  world.AddBall(BallParams{}, {3.0, 0.5, 2.2}, {-2.0, -4.0, 1.0});  // mostly sideways
  const Camera cam(CameraParams{});
  Scene scene;
  cv::Mat a, b;
  world.Snapshot(scene);
  const Eigen::Vector3d c0 = world.camera_W();
  const Eigen::Vector3d ball0 = world.ball().p_W;
  cam.Render(scene, c0, a);
  for (int n = 0; n < 64; ++n) world.Step();  // two frame intervals: a few pixels apart
  world.Snapshot(scene);
  const Eigen::Vector3d ball1 = world.ball().p_W;
  cam.Render(scene, world.camera_W(), b);
  std::vector<PixelEvent> events;
  events.reserve(a.total());
  EncodeEvents(a, b, EventParams{}, events);
  ASSERT_GT(events.size(), 2u);
  const Eigen::Vector2d u0 = *cam.Project(c0, ball0), u1 = *cam.Project(c0, ball1);
  const double r_px = cam.focal_px() * 0.123 / (ball1 - c0).norm() + 1.5;
  int on = 0, off = 0;
  for (const PixelEvent& e : events) {
    const Eigen::Vector2d px(e.pixel % cam.width() + 0.5, e.pixel / cam.width() + 0.5);
    const double d0 = (px - u0).norm(), d1 = (px - u1).norm();
    EXPECT_LT(std::min(d0, d1), r_px + 1.0) << "event far from the ball at " << px.transpose();
    // The ball is darker than the sky: it darkens where it arrives, brightens where it left.
    if (d1 < d0) off += e.polarity < 0;
    else on += e.polarity > 0;
  }
  EXPECT_GT(on, 0);
  EXPECT_GT(off, 0);
}

TEST(EventsTest, ThresholdAndPolarity) {
  cv::Mat a(2, 3, CV_8UC1, cv::Scalar(100)), b = a.clone();
  b.at<std::uint8_t>(0, 1) = 111;  // +11: above threshold 10
  b.at<std::uint8_t>(1, 0) = 90;   // -10: not above
  b.at<std::uint8_t>(1, 2) = 80;   // -20
  std::vector<PixelEvent> events;
  EncodeEvents(a, b, EventParams{}, events);
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].pixel, 1);
  EXPECT_EQ(events[0].polarity, 1);
  EXPECT_EQ(events[1].pixel, 5);
  EXPECT_EQ(events[1].polarity, -1);
  EventParams bad;
  bad.threshold_gray = -1;
  EXPECT_THROW(Validate(bad), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::physics
