#include "physics/wall.h"

#include "physics/param_checks.h"

namespace spikefly::physics {

void Validate(const WallParams& p) {
  check::Positive("distance_m", p.distance_m);
  check::Positive("width_m", p.width_m);
  check::Positive("height_m", p.height_m);
  check::Positive("thickness_m", p.thickness_m);
  check::Positive("window_side_m", p.window_side_m);
  check::NonNegative("window_margin_m", p.window_margin_m);
  check::InRange("albedo", p.albedo, 0.0, 1.0);
  const double free_side = p.window_side_m + 2.0 * p.window_margin_m;
  if (free_side >= p.width_m || free_side >= p.height_m)
    check::Reject("window_side_m", p.window_side_m,
                  "plus twice window_margin_m must be smaller than the wall");
  if (!p.random_window) {
    const double h = 0.5 * p.window_side_m;
    if (!std::isfinite(p.window_y_m) || std::abs(p.window_y_m) + h > 0.5 * p.width_m)
      check::Reject("window_y_m", p.window_y_m, "puts the window outside the wall");
    if (!std::isfinite(p.window_z_m) || p.window_z_m - h < 0.0 || p.window_z_m + h > p.height_m)
      check::Reject("window_z_m", p.window_z_m, "puts the window outside the wall");
  }
}

Eigen::Vector2d SampleWindowCentre(const WallParams& p, std::mt19937_64& rng) {
  if (!p.random_window) return {p.window_y_m, p.window_z_m};
  const double h = 0.5 * p.window_side_m + p.window_margin_m;
  std::uniform_real_distribution<double> y(-0.5 * p.width_m + h, 0.5 * p.width_m - h);
  std::uniform_real_distribution<double> z(h, p.height_m - h);
  const double wy = y(rng);
  const double wz = z(rng);
  return {wy, wz};
}

Eigen::Vector3d WindowCentreW(const WallParams& p, const Eigen::Vector2d& window_yz) {
  return {p.distance_m - 0.5 * p.thickness_m, window_yz.x(), window_yz.y()};
}

std::array<Box, 4> WallPieces(const WallParams& p, const Eigen::Vector2d& w) {
  const double x0 = p.distance_m - 0.5 * p.thickness_m;
  const double x1 = p.distance_m + 0.5 * p.thickness_m;
  const double y0 = -0.5 * p.width_m;
  const double y1 = 0.5 * p.width_m;
  const double h = 0.5 * p.window_side_m;
  const double wy0 = w.x() - h;
  const double wy1 = w.x() + h;
  const double wz0 = w.y() - h;
  const double wz1 = w.y() + h;
  std::array<Box, 4> b;
  b[0] = {{x0, y0, 0.0}, {x1, y1, wz0}, p.albedo};          // below the window
  b[1] = {{x0, y0, wz1}, {x1, y1, p.height_m}, p.albedo};   // above
  b[2] = {{x0, wy1, wz0}, {x1, y1, wz1}, p.albedo};         // left of it (+y)
  b[3] = {{x0, y0, wz0}, {x1, wy0, wz1}, p.albedo};         // right of it (-y)
  return b;
}

}  // namespace spikefly::physics
