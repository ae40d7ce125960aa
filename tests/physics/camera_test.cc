// The ray-cast camera against the pinhole formula, against Bullet's own ray
// test, and the visibility of the ball and of the window's edges.
#include <cmath>

#include <gtest/gtest.h>

#include "physics/camera.h"
#include "physics/wall.h"
#include "physics/world.h"

namespace spikefly::physics {
namespace {

CameraParams Level(int w, int h) {
  CameraParams c;
  c.width_px = w;
  c.height_px = h;
  c.pitch_deg = 0.0;
  return c;
}

TEST(CameraTest, AKnownPointProjectsToThePinholePixel) {
  const Camera cam(Level(64, 48));
  const double f = 32.0 / std::tan(M_PI / 4);  // 90 degrees over 64 px
  EXPECT_NEAR(cam.focal_px(), f, 1e-12);
  const Eigen::Vector3d c(0.25, 0, 1.5);
  // 4 m ahead, 1 m to the right (-y), 0.5 m up.
  const auto uv = cam.Project(c, c + Eigen::Vector3d(4.0, -1.0, 0.5));
  ASSERT_TRUE(uv);
  EXPECT_NEAR(uv->x(), 32.0 + f * 1.0 / 4.0, 1e-9);
  EXPECT_NEAR(uv->y(), 24.0 - f * 0.5 / 4.0, 1e-9);
  EXPECT_FALSE(cam.Project(c, c - Eigen::Vector3d(1, 0, 0)));
}

TEST(CameraTest, PixelRaysAndProjectionAgreeWithPitch) {
  CameraParams p;  // the ball task's pitched camera
  const Camera cam(p);
  const Eigen::Vector3d c(0.25, 0.3, 1.5);
  for (int row = 0; row < cam.height(); row += 7)
    for (int col = 0; col < cam.width(); col += 5) {
      const auto uv = cam.Project(c, c + 3.7 * cam.RayDirection(row, col));
      ASSERT_TRUE(uv);
      EXPECT_NEAR(uv->x(), col + 0.5, 1e-9);
      EXPECT_NEAR(uv->y(), row + 0.5, 1e-9);
    }
}

// Centroid of the pixels that differ from the empty sky.
Eigen::Vector2d Centroid(const cv::Mat& img, int* count) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  int n = 0;
  const std::uint8_t sky = img.at<std::uint8_t>(0, 0);
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c)
      if (img.at<std::uint8_t>(r, c) != sky) {
        sum += Eigen::Vector2d(c + 0.5, r + 0.5);
        ++n;
      }
  *count = n;
  return n ? Eigen::Vector2d(sum / n) : sum;
}

TEST(CameraTest, TheBallAppearsWhereThePinholeProjectionSays) {
  for (const CameraParams& p : {CameraParams{}, Level(160, 120)}) {
    const Camera cam(p);
    const Eigen::Vector3d c(0.25, 0, 1.5);
    Scene scene;
    scene.has_ground = false;
    scene.n_spheres = 1;
    scene.spheres[0].radius_m = 0.123;
    cv::Mat img;
    for (const Eigen::Vector3d& rel : {Eigen::Vector3d(2.0, 0.3, 0.4), Eigen::Vector3d(3.0, -0.8, 0.2),
                                       Eigen::Vector3d(1.5, 0.5, 1.0), Eigen::Vector3d(4.0, 0.0, 0.0)}) {
      scene.spheres[0].c_W = c + rel;
      cam.Render(scene, c, img);
      int n = 0;
      const Eigen::Vector2d centroid = Centroid(img, &n);
      const auto uv = cam.Project(c, c + rel);
      ASSERT_TRUE(uv);
      ASSERT_GT(n, 0) << rel.transpose();
      EXPECT_LT((centroid - *uv).norm(), 1.0) << p.width_px << " px, ball at " << rel.transpose();
      // Its area matches the projected disc, pi (f r / d)^2 / cos^3(off-axis
      // angle) for a small sphere, within a few pixels.
      const double r_px = cam.focal_px() * 0.123 / rel.norm();
      const double cos_off = cam.RayDirection(static_cast<int>(uv->y()), static_cast<int>(uv->x()))
                                 .dot(cam.RayDirection(cam.height() / 2, cam.width() / 2));
      const double area = M_PI * r_px * r_px / (cos_off * cos_off * cos_off);
      EXPECT_NEAR(n, area, 3.0 + 0.2 * area) << rel.transpose();
    }
  }
}

TEST(CameraTest, WallAndWindowEdgesAreWhereTheyProject) {
  const Camera cam(Level(160, 120));
  WallParams wall;
  const Eigen::Vector2d w(0.4, 2.2);
  Scene scene;
  for (const Box& b : WallPieces(wall, w)) scene.boxes[static_cast<std::size_t>(scene.n_boxes++)] = b;
  const Eigen::Vector3d c(0.25, 0.1, 1.9);
  cv::Mat img;
  cam.Render(scene, c, img);
  const double x = wall.distance_m - 0.5 * wall.thickness_m;
  const double h = 0.5 * wall.window_side_m;
  const auto centre = cam.Project(c, {x, w.x(), w.y()});
  const auto left = cam.Project(c, {x, w.x() + h, w.y()});
  const auto right = cam.Project(c, {x, w.x() - h, w.y()});
  const auto top = cam.Project(c, {x, w.x(), w.y() + h});
  const auto bottom = cam.Project(c, {x, w.x(), w.y() - h});
  const int row = static_cast<int>(centre->y());
  const int col = static_cast<int>(centre->x());
  const int wall_gray = img.at<std::uint8_t>(row, static_cast<int>(left->x()) - 4);
  const auto is_wall = [&](int r, int cc) { return std::abs(img.at<std::uint8_t>(r, cc) - wall_gray) <= 6; };
  EXPECT_FALSE(is_wall(row, col)) << "the window shows what is behind the wall";
  // Scan out from the centre to the first run of three wall pixels (a hazy
  // ground pixel behind the window may match the wall's gray on its own).
  int c0 = col, c1 = col, r0 = row, r1 = row;
  while (!(is_wall(row, c0 - 1) && is_wall(row, c0 - 2) && is_wall(row, c0 - 3))) --c0;
  while (!(is_wall(row, c1 + 1) && is_wall(row, c1 + 2) && is_wall(row, c1 + 3))) ++c1;
  while (!(is_wall(r0 - 1, col) && is_wall(r0 - 2, col) && is_wall(r0 - 3, col))) --r0;
  while (!(is_wall(r1 + 1, col) && is_wall(r1 + 2, col) && is_wall(r1 + 3, col))) ++r1;
  EXPECT_NEAR(c0, left->x(), 1.0);
  EXPECT_NEAR(c1 + 1, right->x(), 1.0);
  EXPECT_NEAR(r0, top->y(), 1.0);
  EXPECT_NEAR(r1 + 1, bottom->y(), 1.0);
  // The wall stands out from the sky above it.
  const auto wall_top = cam.Project(c, {x, 0.0, wall.height_m});
  const int above = static_cast<int>(wall_top->y()) - 2;
  ASSERT_GE(above, 0);
  EXPECT_GT(img.at<std::uint8_t>(above, col) - wall_gray, 30);
}

TEST(CameraTest, CachedStaticLayerGivesTheSameImages) {
  for (const bool wall : {false, true}) {
    const Camera cam(wall ? Level(160, 120) : CameraParams{});
    Scene scene;
    if (wall)
      for (const Box& b : WallPieces(WallParams{}, {0.2, 2.0})) scene.boxes[static_cast<std::size_t>(scene.n_boxes++)] = b;
    scene.n_spheres = 1;
    scene.spheres[0].radius_m = 0.123;
    CameraCache cache;
    cv::Mat full, cached;
    for (int k = 0; k < 30; ++k) {
      scene.spheres[0].c_W = {3.5 - 0.1 * k, 0.3 - 0.02 * k, 2.0 + 0.01 * k};
      // Sideways flight every few frames; hovering in between.
      const Eigen::Vector3d c(0.25, 0.05 * (k / 4), 1.5);
      cam.Render(scene, c, full);
      cam.Render(scene, c, cached, cache);
      ASSERT_EQ(cv::norm(full, cached, cv::NORM_INF), 0.0) << "frame " << k << (wall ? " with wall" : "");
    }
  }
}

TEST(CameraTest, AnalyticDepthMatchesBulletRayTests) {
  World world(WorldParams{});
  WallParams wall;
  const Eigen::Vector2d w(-0.3, 1.8);
  world.AddWall(wall, w);
  world.AddUav(UavParams{}, {0, 0.4, 1.6});
  world.AddBall(BallParams{}, {2.0, 0.2, 1.9}, Eigen::Vector3d::Zero());
  const Camera cam(Level(64, 48));
  Scene scene;
  world.Snapshot(scene);
  cv::Mat depth;
  const Eigen::Vector3d c = world.camera_W();
  cam.RenderDepth(scene, c, depth);
  constexpr double kRange = 60.0;
  int agree = 0, total = 0, ball = 0;
  for (int r = 0; r < cam.height(); ++r)
    for (int col = 0; col < cam.width(); ++col) {
      const Eigen::Vector3d d = cam.RayDirection(r, col);
      const auto hit = world.RayTest(c, c + kRange * d);
      const double mine = depth.at<double>(r, col);
      const bool mine_hit = mine < kRange;
      ++total;
      if (hit && hit->body == BodyKind::kBall) ++ball;
      if (mine_hit != hit.has_value()) continue;
      if (!mine_hit || std::abs(mine - hit->distance_m) < 0.01) ++agree;
    }
  EXPECT_GT(ball, 3);
  // Only rays grazing an edge (within Bullet's margins) may disagree.
  EXPECT_GE(agree, total - total / 50) << agree << " of " << total;
}

}  // namespace
}  // namespace spikefly::physics
