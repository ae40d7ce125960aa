#include "physics/camera.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <limits>
#include <numbers>

#include "physics/param_checks.h"

namespace spikefly::physics {
namespace {

// Shading: a directional light from behind the camera, above and to the
// left, so that faces of different orientation differ in brightness; haze
// blends distant surfaces towards the sky.
constexpr double kSky = 0.92;
constexpr double kAmbient = 0.25;
constexpr double kHazeM = 40.0;
const Eigen::Vector3d kToLight = Eigen::Vector3d(-1.0, 0.5, 0.5).normalized();
constexpr double kInf = std::numeric_limits<double>::infinity();

double Lambert(double albedo, double n_dot_l) {
  return albedo * (kAmbient + (1.0 - kAmbient) * std::max(0.0, n_dot_l));
}

// Brightness of a box face whose outward normal is +-axis.
double FaceShade(double albedo, int axis, bool positive) {
  const double l = kToLight[axis];
  return Lambert(albedo, positive ? l : -l);
}

std::uint8_t ToGray(double intensity) {
  return static_cast<std::uint8_t>(std::lround(std::clamp(intensity, 0.0, 1.0) * 255.0));
}

double SafeInverse(double d) { return std::abs(d) < 1e-12 ? 1e30 : 1.0 / d; }

// A lattice value in [-1, 1] from a hash of (i, j, seed).
double LatticeValue(std::int64_t i, std::int64_t j, std::uint64_t seed) {
  std::uint64_t x = seed ^ (static_cast<std::uint64_t>(i) * 0x9e3779b97f4a7c15ULL) ^
                    (static_cast<std::uint64_t>(j) * 0xc2b2ae3d27d4eb4fULL);
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  x ^= x >> 31;
  return static_cast<double>(x >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

// Smooth value noise in [-1, 1]: the lattice values blended with a smoothstep.
double ValueNoise(double y, double z, double cell_m, std::uint64_t seed) {
  const double fy = y / cell_m, fz = z / cell_m;
  const double y0 = std::floor(fy), z0 = std::floor(fz);
  const auto i = static_cast<std::int64_t>(y0);
  const auto j = static_cast<std::int64_t>(z0);
  const auto smooth = [](double t) { return t * t * (3.0 - 2.0 * t); };
  const double sy = smooth(fy - y0), sz = smooth(fz - z0);
  const double a = LatticeValue(i, j, seed) * (1 - sy) + LatticeValue(i + 1, j, seed) * sy;
  const double b = LatticeValue(i, j + 1, seed) * (1 - sy) + LatticeValue(i + 1, j + 1, seed) * sy;
  return a * (1 - sz) + b * sz;
}

// The boxes' texture and uneven light at the hit point (y, z).
double SurfaceFactor(const Scene& scene, double y, double z) {
  double f = 1.0 + scene.light_gradient_per_m.x() * y + scene.light_gradient_per_m.y() * (z - scene.light_origin_z_m);
  if (scene.texture_contrast > 0.0) {
    // Two octaves: blotches and a finer grain.
    const double n = 0.7 * ValueNoise(y, z, scene.texture_cell_m, scene.texture_seed) +
                     0.3 * ValueNoise(y, z, 0.3 * scene.texture_cell_m, scene.texture_seed + 1);
    f *= 1.0 + scene.texture_contrast * n;
  }
  return std::max(0.05, f);
}

}  // namespace

void Validate(const CameraParams& p) {
  if (p.width_px < 2 || p.width_px > 4096)
    check::Reject("width_px", p.width_px, "must be in [2, 4096]");
  if (p.height_px < 2 || p.height_px > 4096)
    check::Reject("height_px", p.height_px, "must be in [2, 4096]");
  if (!std::isfinite(p.hfov_deg) || p.hfov_deg <= 1.0 || p.hfov_deg >= 170.0)
    check::Reject("hfov_deg", p.hfov_deg, "must be in (1, 170)");
  check::InRange("pitch_deg", p.pitch_deg, -80.0, 80.0);
  check::InRange("fps", p.fps, 0.1, 1000.0);
}

Camera::Camera(const CameraParams& p, double yaw_deg) : params_(p), yaw_deg_(yaw_deg) {
  Validate(p);
  if (!std::isfinite(yaw_deg) || std::abs(yaw_deg) > 90.0)
    throw std::invalid_argument("yaw_deg: must be in [-90, 90] (got " + std::to_string(yaw_deg) + ")");
  focal_px_ = 0.5 * p.width_px / std::tan(0.5 * p.hfov_deg * std::numbers::pi / 180.0);
  const double pitch = p.pitch_deg * std::numbers::pi / 180.0;
  const double yaw = yaw_deg * std::numbers::pi / 180.0;
  const double c = std::cos(yaw), s = std::sin(yaw);
  // Pitched about the camera's left axis, then yawed about +z.
  forward_W_ = Eigen::Vector3d(c * std::cos(pitch), s * std::cos(pitch), std::sin(pitch));
  left_W_ = Eigen::Vector3d(-s, c, 0.0);
  up_W_ = Eigen::Vector3d(-c * std::sin(pitch), -s * std::sin(pitch), std::cos(pitch));
  const auto n = static_cast<std::size_t>(p.width_px) * static_cast<std::size_t>(p.height_px);
  for (auto* v : {&dx_, &dy_, &dz_, &inv_dx_, &inv_dy_, &inv_dz_}) v->resize(n);
  for (int row = 0; row < p.height_px; ++row) {
    for (int col = 0; col < p.width_px; ++col) {
      const Eigen::Vector3d d = RayDirection(row, col);
      const auto i = static_cast<std::size_t>(row * p.width_px + col);
      dx_[i] = d.x();
      dy_[i] = d.y();
      dz_[i] = d.z();
      inv_dx_[i] = SafeInverse(d.x());
      inv_dy_[i] = SafeInverse(d.y());
      inv_dz_[i] = SafeInverse(d.z());
    }
  }
}

Eigen::Vector3d Camera::RayDirection(int row, int col) const {
  const double u = (col + 0.5 - 0.5 * params_.width_px) / focal_px_;
  const double v = (row + 0.5 - 0.5 * params_.height_px) / focal_px_;
  return (forward_W_ - u * left_W_ - v * up_W_).normalized();
}

Eigen::Vector3d Camera::Direction(const Eigen::Vector2d& px) const {
  const double u = (px.x() - 0.5 * params_.width_px) / focal_px_;
  const double v = (px.y() - 0.5 * params_.height_px) / focal_px_;
  return (forward_W_ - u * left_W_ - v * up_W_).normalized();
}

std::optional<Eigen::Vector2d> Camera::ProjectDirection(const Eigen::Vector3d& d_W) const {
  const double depth = d_W.dot(forward_W_);
  if (depth <= 1e-9) return std::nullopt;
  return Eigen::Vector2d(0.5 * params_.width_px - focal_px_ * d_W.dot(left_W_) / depth,
                         0.5 * params_.height_px - focal_px_ * d_W.dot(up_W_) / depth);
}

std::optional<Eigen::Vector2d> Camera::Project(const Eigen::Vector3d& p_WC,
                                               const Eigen::Vector3d& p_W) const {
  return ProjectDirection(p_W - p_WC);
}

void Camera::Render(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& gray) const {
  gray.create(params_.height_px, params_.width_px, CV_8UC1);
  Trace<true>(scene, p_WC, gray);
}

void Camera::RenderDepth(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& depth) const {
  depth.create(params_.height_px, params_.width_px, CV_64FC1);
  Trace<false>(scene, p_WC, depth);
}

// What a frame needs besides the rays: per box its six face shades, per
// sphere the image rectangle its bounding cube projects into (only those
// pixels test the sphere).
struct Camera::FrameSetup {
  double ground_shade = 0.0;
  std::array<std::array<double, 6>, Scene::kMaxBoxes> face{};
  struct Rect {
    int r0 = 0, r1 = -1, c0 = 0, c1 = -1;
  };
  std::array<Rect, Scene::kMaxSpheres> rect{};
  Rect all_spheres;  // the union of the rectangles
};

Camera::FrameSetup Camera::Setup(const Scene& scene, const Eigen::Vector3d& o) const {
  const int w = params_.width_px;
  const int h = params_.height_px;
  FrameSetup f;
  f.ground_shade = Lambert(scene.ground_albedo, kToLight.z());
  for (int b = 0; b < scene.n_boxes; ++b)
    for (int axis = 0; axis < 3; ++axis)
      for (int s = 0; s < 2; ++s)
        f.face[static_cast<std::size_t>(b)][static_cast<std::size_t>(2 * axis + s)] =
            FaceShade(scene.boxes[static_cast<std::size_t>(b)].albedo, axis, s == 1);
  f.all_spheres = {h, -1, w, -1};
  for (int s = 0; s < scene.n_spheres; ++s) {
    const Sphere& sp = scene.spheres[static_cast<std::size_t>(s)];
    const Eigen::Vector3d rel = sp.c_W - o;
    FrameSetup::Rect& r = f.rect[static_cast<std::size_t>(s)];
    // Camera axes: depth along forward, then left (+y) and up.
    const double depth = rel.dot(forward_W_);
    const double r_bound = std::sqrt(3.0) * sp.radius_m;  // the bounding cube, in any axes
    if (depth - r_bound <= 1e-6) {
      r = depth + r_bound <= 0.0 ? FrameSetup::Rect{0, -1, 0, -1} : FrameSetup::Rect{0, h - 1, 0, w - 1};
    } else {
      const double left = rel.dot(left_W_);
      const double up = rel.dot(up_W_);
      double u0 = kInf, u1 = -kInf, v0 = kInf, v1 = -kInf;
      for (int corner = 0; corner < 8; ++corner) {
        const double x = depth + ((corner & 1) ? sp.radius_m : -sp.radius_m);
        const double y = left + ((corner & 2) ? sp.radius_m : -sp.radius_m);
        const double z = up + ((corner & 4) ? sp.radius_m : -sp.radius_m);
        const double u = 0.5 * w - focal_px_ * y / x;
        const double v = 0.5 * h - focal_px_ * z / x;
        u0 = std::min(u0, u);
        u1 = std::max(u1, u);
        v0 = std::min(v0, v);
        v1 = std::max(v1, v);
      }
      // Clamp in double first: a sphere near the image plane projects far out.
      const auto to_int = [](double x, int lo, int hi) {
        return static_cast<int>(std::clamp(std::floor(x), static_cast<double>(lo), static_cast<double>(hi)));
      };
      r.c0 = to_int(u0 - 1, 0, w);
      r.c1 = to_int(u1 + 1, -1, w - 1);
      r.r0 = to_int(v0 - 1, 0, h);
      r.r1 = to_int(v1 + 1, -1, h - 1);
    }
    f.all_spheres.r0 = std::min(f.all_spheres.r0, r.r0);
    f.all_spheres.r1 = std::max(f.all_spheres.r1, r.r1);
    f.all_spheres.c0 = std::min(f.all_spheres.c0, r.c0);
    f.all_spheres.c1 = std::max(f.all_spheres.c1, r.c1);
  }
  return f;
}

double Camera::StaticHit(const Scene& scene, const FrameSetup& f, const Eigen::Vector3d& o,
                         std::size_t i, double* shade) const {
  double best = kInf;
  *shade = kSky;
  if (scene.has_ground && dz_[i] < 0.0) {
    const double t = -o.z() * inv_dz_[i];
    if (t > 0.0) {
      best = t;
      *shade = f.ground_shade;
    }
  }
  const double inv[3] = {inv_dx_[i], inv_dy_[i], inv_dz_[i]};
  bool box_hit = false;
  for (int b = 0; b < scene.n_boxes; ++b) {
    // Slab test; the entering slab's axis gives the face hit.
    const Box& box = scene.boxes[static_cast<std::size_t>(b)];
    double t_in = -kInf, t_out = kInf;
    int face_index = 0;
    for (int a = 0; a < 3; ++a) {
      double t0 = (box.lo_W[a] - o[a]) * inv[a];
      double t1 = (box.hi_W[a] - o[a]) * inv[a];
      // Entering through the low face means an outward normal along -axis.
      bool enters_low = true;
      if (t0 > t1) {
        std::swap(t0, t1);
        enters_low = false;
      }
      if (t0 > t_in) {
        t_in = t0;
        face_index = 2 * a + (enters_low ? 0 : 1);
      }
      t_out = std::min(t_out, t1);
    }
    if (t_in <= t_out && t_in > 0.0 && t_in < best) {
      best = t_in;
      *shade = f.face[static_cast<std::size_t>(b)][static_cast<std::size_t>(face_index)];
      box_hit = true;
    }
  }
  if (box_hit && (scene.texture_contrast > 0.0 || scene.light_gradient_per_m.squaredNorm() > 0.0))
    *shade *= SurfaceFactor(scene, o.y() + best * dy_[i], o.z() + best * dz_[i]);
  return best;
}

bool Camera::SphereHit(const Scene& scene, const FrameSetup& f, const Eigen::Vector3d& o, int row,
                       int col, double* best, double* shade) const {
  const auto i = static_cast<std::size_t>(row * params_.width_px + col);
  bool hit = false;
  for (int s = 0; s < scene.n_spheres; ++s) {
    const FrameSetup::Rect& r = f.rect[static_cast<std::size_t>(s)];
    if (row < r.r0 || row > r.r1 || col < r.c0 || col > r.c1) continue;
    const Sphere& sp = scene.spheres[static_cast<std::size_t>(s)];
    const double ox = o.x() - sp.c_W.x(), oy = o.y() - sp.c_W.y(), oz = o.z() - sp.c_W.z();
    const double dx = dx_[i], dy = dy_[i], dz = dz_[i];
    const double b = dx * ox + dy * oy + dz * oz;
    const double c = ox * ox + oy * oy + oz * oz - sp.radius_m * sp.radius_m;
    const double disc = b * b - c;
    if (disc < 0.0) continue;
    const double t = -b - std::sqrt(disc);
    if (t <= 0.0 || t >= *best) continue;
    *best = t;
    hit = true;
    const Eigen::Vector3d n((ox + t * dx) / sp.radius_m, (oy + t * dy) / sp.radius_m, (oz + t * dz) / sp.radius_m);
    *shade = Lambert(sp.albedo, n.dot(kToLight));
  }
  return hit;
}

namespace {
double Hazy(double shade, double t) { return t < kInf ? shade + (kSky - shade) * t / (t + kHazeM) : shade; }
}  // namespace

template <bool kShade>
void Camera::Trace(const Scene& scene, const Eigen::Vector3d& o, cv::Mat& out) const {
  const FrameSetup f = Setup(scene, o);
  for (int row = 0; row < params_.height_px; ++row) {
    for (int col = 0; col < params_.width_px; ++col) {
      const auto i = static_cast<std::size_t>(row * params_.width_px + col);
      double shade = 0.0;
      double best = StaticHit(scene, f, o, i, &shade);
      SphereHit(scene, f, o, row, col, &best, &shade);
      if constexpr (kShade) {
        out.ptr<std::uint8_t>(row)[col] = ToGray(Hazy(shade, best));
      } else {
        out.ptr<double>(row)[col] = best;
      }
    }
  }
}

void Camera::Render(const Scene& scene, const Eigen::Vector3d& p_WC, cv::Mat& gray,
                    CameraCache& cache) const {
  gray.create(params_.height_px, params_.width_px, CV_8UC1);
  // The static layer (ground, boxes) depends on the camera's height only,
  // or on its whole position when there are boxes.
  const Eigen::Vector3d d = p_WC - cache.p_WC;
  const bool same_view = scene.n_boxes == 0 ? std::abs(d.z()) < 1e-9 : d.cwiseAbs().maxCoeff() < 1e-9;
  const FrameSetup f = Setup(scene, p_WC);
  if (!cache.valid || !same_view || cache.n_boxes != scene.n_boxes || cache.has_ground != scene.has_ground) {
    cache.background.create(params_.height_px, params_.width_px, CV_8UC1);
    cache.depth.create(params_.height_px, params_.width_px, CV_64FC1);
    for (int row = 0; row < params_.height_px; ++row)
      for (int col = 0; col < params_.width_px; ++col) {
        double shade = 0.0;
        const double t = StaticHit(scene, f, p_WC, static_cast<std::size_t>(row * params_.width_px + col), &shade);
        cache.depth.ptr<double>(row)[col] = t;
        cache.background.ptr<std::uint8_t>(row)[col] = ToGray(Hazy(shade, t));
      }
    cache.p_WC = p_WC;
    cache.n_boxes = scene.n_boxes;
    cache.has_ground = scene.has_ground;
    cache.valid = true;
  }
  cache.background.copyTo(gray);
  for (int row = f.all_spheres.r0; row <= f.all_spheres.r1; ++row)
    for (int col = f.all_spheres.c0; col <= f.all_spheres.c1; ++col) {
      double best = cache.depth.ptr<double>(row)[col];
      double shade = 0.0;
      if (SphereHit(scene, f, p_WC, row, col, &best, &shade))
        gray.ptr<std::uint8_t>(row)[col] = ToGray(Hazy(shade, best));
    }
}

void AddSensorNoise(double noise_std_gray, std::mt19937_64& rng, cv::Mat& gray) {
  if (noise_std_gray <= 0.0) return;
  std::normal_distribution<double> n(0.0, noise_std_gray);
  for (int row = 0; row < gray.rows; ++row) {
    std::uint8_t* p = gray.ptr<std::uint8_t>(row);
    for (int col = 0; col < gray.cols; ++col)
      p[col] = static_cast<std::uint8_t>(std::clamp<long>(std::lround(p[col] + n(rng)), 0, 255));
  }
}

}  // namespace spikefly::physics
