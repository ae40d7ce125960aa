// The wall of the window-crossing task (paper §4.2): a slab across the
// UAV's path with a square window, built from four boxes around the opening.
#ifndef SPIKEFLY_PHYSICS_WALL_H_
#define SPIKEFLY_PHYSICS_WALL_H_

#include <array>
#include <random>
#include <type_traits>

#include <Eigen/Core>

#include "physics/geometry.h"

namespace spikefly::physics {

// Size and place of the wall and its window. The wall is centred on y = 0
// and stands on the ground; x is its distance ahead of the UAV's start.
struct WallParams {
  double distance_m = 4.0;        // wall centre plane ahead of the UAV start (along x)
  double width_m = 6.0;           // along y
  double height_m = 4.0;          // along z, from the ground
  double thickness_m = 0.1;       // along x
  double window_side_m = 1.0;     // side of the square window
  bool random_window = true;      // draw the window centre per episode (else window_y/z_m)
  double window_y_m = 0.0;        // window centre (y) when not random
  double window_z_m = 2.0;        // window centre height when not random
  double window_margin_m = 0.3;   // least wall left around a randomly placed window
  double albedo = 0.8;            // diffuse reflectance of the wall
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, WallParams>
void VisitFields(Params& p, Visitor&& v) {
  v("distance_m", p.distance_m, "wall centre plane ahead of the UAV start");
  v("width_m", p.width_m, "wall width (y)");
  v("height_m", p.height_m, "wall height (z)");
  v("thickness_m", p.thickness_m, "wall thickness (x)");
  v("window_side_m", p.window_side_m, "side of the square window");
  v("random_window", p.random_window, "draw the window centre per episode");
  v("window_y_m", p.window_y_m, "window centre (y) when not random");
  v("window_z_m", p.window_z_m, "window centre height when not random");
  v("window_margin_m", p.window_margin_m, "least wall left around a random window");
  v("albedo", p.albedo, "diffuse reflectance of the wall");
}

// Throws std::invalid_argument "<field>: ..." for an unusable configuration,
// including a fixed window that does not fit inside the wall.
void Validate(const WallParams& p);

// The window centre (y, z) for an episode: fixed, or uniform over the
// positions that keep window_margin_m of wall around it.
Eigen::Vector2d SampleWindowCentre(const WallParams& p, std::mt19937_64& rng);

// The window's centre on the wall's near face (the face the UAV sees).
Eigen::Vector3d WindowCentreW(const WallParams& p, const Eigen::Vector2d& window_yz);

// The four boxes around the window: below, above, left (+y), right (-y).
std::array<Box, 4> WallPieces(const WallParams& p, const Eigen::Vector2d& window_yz);

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_WALL_H_
