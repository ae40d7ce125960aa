// Finding the window in a camera image (paper §4.2): Canny edges, contours,
// and a square of the expected size that lies wholly inside the image. Its
// centre's place in the image maps to a 5x5 grid state: the window seen at
// the bottom-right means the UAV is at the top-left of the grid; the state
// (2, 2) (the destination) means the window is straight ahead.
#ifndef SPIKEFLY_PHYSICS_WINDOW_PERCEPTION_H_
#define SPIKEFLY_PHYSICS_WINDOW_PERCEPTION_H_

#include <array>
#include <optional>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "physics/camera.h"

namespace spikefly::physics {

// Edge detection and the acceptance test of a window candidate.
struct PerceptionParams {
  double canny_low = 30.0;         // Canny hysteresis: lower gradient threshold
  double canny_high = 80.0;        // Canny hysteresis: upper gradient threshold
  double size_tolerance = 0.3;     // accepted side: expected side * (1 +- this)
  double min_fill = 0.6;           // contour area / bounding-box area of a square outline
  double grid_cell_m = 0.75;       // one grid cell, in metres at the wall (lateral and vertical)
  double blur_sigma_px = 0.0;      // > 0: Gaussian blur before Canny (noisy images)
  // 1: a window split in two by the horizon seen through it (a level camera
  // at the window's height sees the horizon cross its middle, and the outline
  // then merges with the far edges) is also found, as its two stacked inner
  // halves; 0: only whole outlines (the first version).
  int merge_split = 1;
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, PerceptionParams>
void VisitFields(Params& p, Visitor&& v) {
  v("canny_low", p.canny_low, "Canny lower gradient threshold");
  v("canny_high", p.canny_high, "Canny upper gradient threshold");
  v("size_tolerance", p.size_tolerance, "accepted window side: expected * (1 +- this)");
  v("min_fill", p.min_fill, "contour area / bounding-box area of a square outline");
  v("grid_cell_m", p.grid_cell_m, "one grid cell, in metres at the wall");
  v("blur_sigma_px", p.blur_sigma_px, "> 0: Gaussian blur of this sigma before Canny (noisy images)");
  v("merge_split", p.merge_split, "1: also find a window split by the horizon seen through it (two stacked halves)");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration.
void Validate(const PerceptionParams& p);

// A cell of the 5x5 grid: row 0 is the top, col 0 the left (+y) side.
struct GridState {
  int row = 2;
  int col = 2;
  bool operator==(const GridState&) const = default;
  int index() const { return row * 5 + col; }
};

// Where the window was seen.
struct WindowSighting {
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();  // continuous image coordinates
  Eigen::Vector2d size_px = Eigen::Vector2d::Zero();    // width and height of its outline
  // How much the outline looks like the expected window, in [0, 1]: its fill
  // (a closed square outline) times its size match.
  double confidence = 0.0;
  // Corners (top-left, top-right, bottom-right, bottom-left) of the outline.
  std::array<Eigen::Vector2d, 4> corners_px{};
};

// The perception pipeline for one camera, one window size and one nominal
// viewing distance (camera to the wall's near face at the start). Not
// thread-safe: Find reuses its scratch buffers.
class WindowPerception {
 public:
  WindowPerception(const PerceptionParams& p, const Camera& camera, double window_side_m,
                   double distance_m);

  const PerceptionParams& params() const { return params_; }
  // One grid cell in pixels: grid_cell_m seen at distance_m.
  double cell_px() const { return cell_px_; }
  // The window's expected side in pixels at distance_m.
  double expected_side_px() const { return expected_side_px_; }

  // A new window side and viewing distance (per episode: the mission data
  // gives the window's size and the wall's distance, not its position).
  void SetGeometry(const Camera& camera, double window_side_m, double distance_m);

  // The window in gray (CV_8UC1), or empty when no window is wholly visible.
  std::optional<WindowSighting> Find(const cv::Mat& gray);
  // The Canny edges of the last Find.
  const cv::Mat& edges() const { return edges_; }

  // The UAV's grid state for a window seen at window_px: cells of cell_px
  // around the image centre, the outer ones reaching to the image border.
  GridState StateOf(const Eigen::Vector2d& window_px) const;

 private:
  PerceptionParams params_;
  int width_ = 0;
  int height_ = 0;
  double cell_px_ = 0.0;
  double expected_side_px_ = 0.0;
  cv::Mat blurred_;
  cv::Mat edges_;
  cv::Mat dilated_;
  std::vector<std::vector<cv::Point>> contours_;
  struct Half {
    cv::Rect box;
    double area = 0.0;
  };
  std::vector<Half> halves_;  // merge_split: candidate halves of a split window
};

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_WINDOW_PERCEPTION_H_
