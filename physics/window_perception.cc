#include "physics/window_perception.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "physics/param_checks.h"

namespace spikefly::physics {
namespace {

constexpr double kGrowPx = 4.0;
// An inner contour (the hole of an outline) is smaller than the window by
// about this: the thickened edge reaches about 3 px inside on each side.
constexpr double kInnerPx = 2.0;

}  // namespace

void Validate(const PerceptionParams& p) {
  check::InRange("canny_low", p.canny_low, 0.0, 2000.0);
  check::InRange("canny_high", p.canny_high, 0.0, 2000.0);
  check::Ordered("canny_high", p.canny_low, p.canny_high);
  check::InRange("size_tolerance", p.size_tolerance, 0.0, 0.9);
  check::InRange("min_fill", p.min_fill, 0.0, 1.0);
  if (p.merge_split != 0 && p.merge_split != 1) check::Reject("merge_split", p.merge_split, "must be 0 or 1");
  check::Positive("grid_cell_m", p.grid_cell_m);
  check::InRange("blur_sigma_px", p.blur_sigma_px, 0.0, 20.0);
}

WindowPerception::WindowPerception(const PerceptionParams& p, const Camera& camera,
                                   double window_side_m, double distance_m)
    : params_(p), width_(camera.width()), height_(camera.height()) {
  Validate(p);
  SetGeometry(camera, window_side_m, distance_m);
}

void WindowPerception::SetGeometry(const Camera& camera, double window_side_m, double distance_m) {
  const PerceptionParams& p = params_;
  check::Positive("window_side_m", window_side_m);
  check::Positive("distance_m", distance_m);
  cell_px_ = camera.focal_px() * p.grid_cell_m / distance_m;
  expected_side_px_ = camera.focal_px() * window_side_m / distance_m;
  if (expected_side_px_ < 4.0)
    check::Reject("window_side_m", window_side_m,
                  "appears smaller than 4 pixels: raise the camera resolution");
}

std::optional<WindowSighting> WindowPerception::Find(const cv::Mat& gray) {
  if (params_.blur_sigma_px > 0.0) {
    cv::GaussianBlur(gray, blurred_, cv::Size(0, 0), params_.blur_sigma_px);
    cv::Canny(blurred_, edges_, params_.canny_low, params_.canny_high);
  } else {
    cv::Canny(gray, edges_, params_.canny_low, params_.canny_high);
  }
  // Thicken the edges by one pixel on every side: closes the one-pixel gaps
  // Canny leaves at corners and merges the double edge of the window's
  // reveal, and, being symmetric, leaves an outline's centre where it was.
  // An outline's box then exceeds the window by about kGrowPx: Canny marks
  // the pixels on both sides of a step, and the dilation adds one more.
  cv::dilate(edges_, dilated_, cv::Mat());
  contours_.clear();
  cv::findContours(dilated_, contours_, cv::RETR_LIST, cv::CHAIN_APPROX_SIMPLE);
  const double lo = expected_side_px_ * (1.0 - params_.size_tolerance) + kGrowPx;
  const double hi = expected_side_px_ * (1.0 + params_.size_tolerance) + kGrowPx;
  std::optional<WindowSighting> best;
  double best_score = 1e300;
  // A candidate box r (grown by `grow` px over the window) with its fill.
  const auto consider = [&](const cv::Rect& r, double grow, double fill) {
    if (r.width < lo - kGrowPx + grow || r.width > hi - kGrowPx + grow || r.height < lo - kGrowPx + grow ||
        r.height > hi - kGrowPx + grow)
      return;
    if (fill < params_.min_fill) return;
    // Prefer the outline whose size is closest to the expected one.
    const double score = std::abs(r.width - grow - expected_side_px_) + std::abs(r.height - grow - expected_side_px_);
    if (score >= best_score) return;
    best_score = score;
    WindowSighting w;
    w.centre_px = {r.x + 0.5 * r.width, r.y + 0.5 * r.height};
    w.size_px = {r.width - grow, r.height - grow};
    const double fill_score =
        params_.min_fill < 1.0 ? (std::min(fill, 1.0) - params_.min_fill) / (1.0 - params_.min_fill) : 1.0;
    const double size_score = 1.0 - score / (2.0 * params_.size_tolerance * expected_side_px_ + 1e-9);
    w.confidence = std::clamp(fill_score, 0.0, 1.0) * std::clamp(size_score, 0.0, 1.0);
    const double g = 0.5 * grow;
    const double x0 = r.x + g, y0 = r.y + g, x1 = r.x + r.width - g, y1 = r.y + r.height - g;
    w.corners_px = {Eigen::Vector2d(x0, y0), Eigen::Vector2d(x1, y0), Eigen::Vector2d(x1, y1), Eigen::Vector2d(x0, y1)};
    best = w;
  };
  // Halves of a split window: boxes at most this tall (a window's inner box
  // is about expected - kInnerPx; a half is less than that).
  const double half_max = hi - kGrowPx - kInnerPx;
  halves_.clear();
  for (const auto& c : contours_) {
    const cv::Rect r = cv::boundingRect(c);
    // A window touching the border may be cut off: not wholly visible.
    if (r.x <= 0 || r.y <= 0 || r.x + r.width >= width_ || r.y + r.height >= height_) continue;
    const double area = std::abs(cv::contourArea(c));
    if (r.width > 1 && r.height > 1) consider(r, kGrowPx, area / (static_cast<double>(r.width - 1) * (r.height - 1)));
    if (params_.merge_split && r.height < half_max && r.width < half_max && r.width > lo - kGrowPx - kInnerPx)
      halves_.push_back({r, area});
  }
  // Two inner halves stacked (same columns, touching across the horizon's
  // edge band) make one window's inner box.
  for (std::size_t i = 0; i < halves_.size(); ++i) {
    for (std::size_t j = 0; j < halves_.size(); ++j) {
      const cv::Rect& a = halves_[i].box;  // the upper half
      const cv::Rect& b = halves_[j].box;
      if (i == j || std::abs(a.x - b.x) > 2 || std::abs(a.width - b.width) > 2) continue;
      const int gap = b.y - (a.y + a.height);
      if (gap < -2 || gap > 6) continue;
      const cv::Rect u = a | b;
      consider(u, -kInnerPx, (halves_[i].area + halves_[j].area) / (static_cast<double>(u.width - 1) * (u.height - 1)));
    }
  }
  return best;
}

GridState WindowPerception::StateOf(const Eigen::Vector2d& window_px) const {
  const auto cell = [this](double offset_px) {
    return std::clamp(static_cast<int>(std::lround(offset_px / cell_px_)), -2, 2);
  };
  // Window right of / below the centre: the UAV is left of / above it.
  return {2 - cell(window_px.y() - 0.5 * height_), 2 - cell(window_px.x() - 0.5 * width_)};
}

}  // namespace spikefly::physics
