// Window perception on rendered images: found where the geometry puts it,
// mapped to the grid state, and a clean "not visible" otherwise.
#include <gtest/gtest.h>

#include "physics/camera.h"
#include "physics/wall.h"
#include "physics/window_perception.h"

namespace spikefly::physics {
namespace {

class WindowPerceptionTest : public ::testing::Test {
 protected:
  static CameraParams WindowCamera() {
    CameraParams c;
    c.width_px = 160;
    c.height_px = 120;
    c.pitch_deg = 0.0;
    return c;
  }
  const WallParams wall_;
  const Camera cam_{WindowCamera()};
  const double distance_ = wall_.distance_m - 0.5 * wall_.thickness_m - 0.25;
  WindowPerception perception_{PerceptionParams{}, cam_, wall_.window_side_m, distance_};

  cv::Mat Render(const Eigen::Vector2d& window_yz, const Eigen::Vector3d& camera_W) {
    Scene scene;
    for (const Box& b : WallPieces(wall_, window_yz)) scene.boxes[static_cast<std::size_t>(scene.n_boxes++)] = b;
    cv::Mat img;
    cam_.Render(scene, camera_W, img);
    return img;
  }
};

TEST_F(WindowPerceptionTest, ImagePositionMapsToTheGridState) {
  const double cx = 80, cy = 60, cell = perception_.cell_px();
  EXPECT_EQ(perception_.StateOf({cx, cy}), (GridState{2, 2}));
  // Window seen at the bottom-right: the UAV is at the top-left.
  EXPECT_EQ(perception_.StateOf({cx + 2 * cell, cy + 2 * cell}), (GridState{0, 0}));
  EXPECT_EQ(perception_.StateOf({cx - 2 * cell, cy - 2 * cell}), (GridState{4, 4}));
  EXPECT_EQ(perception_.StateOf({cx + 1 * cell, cy - 1 * cell}), (GridState{3, 1}));
  // Beyond the grid's outer cells: still the outer state.
  EXPECT_EQ(perception_.StateOf({159, 119}), (GridState{0, 0}));
}

TEST_F(WindowPerceptionTest, FindsTheWindowWhereItProjects) {
  const Eigen::Vector2d w(0.5, 2.0);
  for (const Eigen::Vector3d& cam : {Eigen::Vector3d(0.25, 0.5, 2.0), Eigen::Vector3d(0.25, -0.7, 3.1),
                                     Eigen::Vector3d(0.25, 1.9, 1.2)}) {
    const cv::Mat img = Render(w, cam);
    const auto seen = perception_.Find(img);
    ASSERT_TRUE(seen) << cam.transpose();
    const auto truth = cam_.Project(cam, WindowCentreW(wall_, w));
    EXPECT_LT((seen->centre_px - *truth).norm(), 1.0) << cam.transpose();
    EXPECT_NEAR(seen->size_px.x(), perception_.expected_side_px(), 2.0);
    EXPECT_EQ(perception_.StateOf(seen->centre_px), perception_.StateOf(*truth));
  }
}

TEST_F(WindowPerceptionTest, SaysNotVisibleWhenTheWindowIsOutOfViewOrCutOff) {
  const Eigen::Vector2d w(0.5, 2.0);
  // Far to the side: the window is outside the image.
  EXPECT_FALSE(perception_.Find(Render(w, {0.25, 6.0, 2.0})));
  // Partly outside: cut off by the image border.
  const double half_view_m = distance_ * 80.0 / cam_.focal_px();
  EXPECT_FALSE(perception_.Find(Render(w, {0.25, 0.5 + half_view_m, 2.0})));
  // No wall at all.
  cv::Mat sky;
  cam_.Render(Scene{}, {0.25, 0, 1.5}, sky);
  EXPECT_FALSE(perception_.Find(sky));
  cv::Mat blank(120, 160, CV_8UC1, cv::Scalar(200));
  EXPECT_FALSE(perception_.Find(blank));
}

}  // namespace
}  // namespace spikefly::physics
