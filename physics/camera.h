// A forward-looking pinhole camera on the UAV that sees the bodies of a
// world: one ray per pixel centre, intersected analytically with the scene's
// ground plane, boxes and spheres (the same shapes Bullet holds; a test
// checks the two against each other), shaded with a directional light and
// distance haze so that edges stand out. The camera looks along +x, pitched
// up by pitch_deg, then yawed by the UAV's heading (yaw_deg, +: towards +y;
// no roll); at yaw 0 image columns grow towards -y.
#ifndef SPIKEFLY_PHYSICS_CAMERA_H_
#define SPIKEFLY_PHYSICS_CAMERA_H_

#include <optional>
#include <random>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "physics/geometry.h"

namespace spikefly::physics {

// Resolution, field of view, tilt and frame rate. The defaults are the ball
// task's: a thrown ball arrives on a lob from above, hence the wide view
// tilted up.
struct CameraParams {
  int width_px = 64;          // image width
  int height_px = 48;         // image height
  double hfov_deg = 90.0;     // horizontal field of view (square pixels)
  double pitch_deg = 30.0;    // optical axis above the horizontal
  double fps = 31.0;          // frames per second
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, CameraParams>
void VisitFields(Params& p, Visitor&& v) {
  v("width_px", p.width_px, "image width");
  v("height_px", p.height_px, "image height");
  v("hfov_deg", p.hfov_deg, "horizontal field of view (square pixels)");
  v("pitch_deg", p.pitch_deg, "optical axis above the horizontal");
  v("fps", p.fps, "frames per second");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const CameraParams& p);

// Per-episode scratch of a camera: the static layer (ground and boxes) of
// the last frame with its depth, reused while the camera has not moved
// relative to it. Invalidate it (valid = false) when the static bodies change.
struct CameraCache {
  cv::Mat background;  // CV_8UC1, shaded static layer
  cv::Mat depth;       // CV_64FC1, distance to the static layer (+inf: sky)
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();
  int n_boxes = 0;
  bool has_ground = false;
  bool valid = false;
};

// The camera model with its per-pixel ray directions, computed once.
// Immutable after construction; Render is const and allocates nothing once
// the output image has its size.
class Camera {
 public:
  // yaw_deg: the UAV's heading (about +z; 0 looks along +x), in [-90, 90].
  explicit Camera(const CameraParams& p, double yaw_deg = 0.0);

  const CameraParams& params() const { return params_; }
  double yaw_deg() const { return yaw_deg_; }
  int width() const { return params_.width_px; }
  int height() const { return params_.height_px; }
  // Focal length in pixels.
  double focal_px() const { return focal_px_; }
  // Time between frames.
  double frame_period_ms() const { return 1000.0 / params_.fps; }

  // Pinhole projection of p_W seen from a camera at p_WC: continuous image
  // coordinates (u right, v down), pixel (col, row) covering [col, col + 1) x
  // [row, row + 1). Empty when the point is not in front of the camera.
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& p_WC, const Eigen::Vector3d& p_W) const;

  // Unit direction (world frame) of the ray through the centre of pixel (row, col).
  Eigen::Vector3d RayDirection(int row, int col) const;
  // Unit direction (world frame) of the ray through image point px (continuous, as Project's).
  Eigen::Vector3d Direction(const Eigen::Vector2d& px) const;
  // The image point of world direction d_W (Project of p_WC + d_W); empty when it points behind.
  std::optional<Eigen::Vector2d> ProjectDirection(const Eigen::Vector3d& d_W) const;

  // Renders the scene seen from p_WC into gray (CV_8UC1, resized if needed).
  void Render(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& gray) const;
  // The same image, tracing only the spheres' pixels while the static layer
  // in cache still holds for p_WC (a level flight over the plain ground
  // keeps it; boxes require the same position).
  void Render(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& gray, CameraCache& cache) const;
  // Distance along each pixel's ray to the first surface (CV_64FC1; +inf for sky).
  void RenderDepth(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& depth) const;

 private:
  struct FrameSetup;
  FrameSetup Setup(const Scene& scene, const Eigen::Vector3d& p_WC) const;
  // Distance to and shade of the ground or box a pixel's ray meets first.
  double StaticHit(const Scene& scene, const FrameSetup& f, const Eigen::Vector3d& p_WC, std::size_t i,
                   double* shade) const;
  // Whether a sphere is nearer than *best on pixel (row, col); updates *best, *shade.
  bool SphereHit(const Scene& scene, const FrameSetup& f, const Eigen::Vector3d& p_WC, int row, int col,
                 double* best, double* shade) const;
  template <bool kShade>
  void Trace(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& out) const;

  CameraParams params_;
  double focal_px_ = 0.0;
  double yaw_deg_ = 0.0;
  Eigen::Vector3d forward_W_;  // optical axis
  Eigen::Vector3d left_W_;     // image left (columns grow against it)
  Eigen::Vector3d up_W_;       // image up (rows grow against it)
  // Ray directions, one entry per pixel in row-major order (structure of arrays).
  std::vector<double> dx_, dy_, dz_;
  std::vector<double> inv_dx_, inv_dy_, inv_dz_;
};

// Sensor noise: adds N(0, noise_std_gray^2) to every pixel of gray
// (CV_8UC1, rounded and clamped to [0, 255]). Allocates nothing.
void AddSensorNoise(double noise_std_gray, std::mt19937_64& rng, cv::Mat& gray);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_CAMERA_H_
