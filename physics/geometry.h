// The shapes a world holds, in our own types: what the camera renders and
// what tests check against. Fixed capacity, so a snapshot never allocates.
#ifndef SPIKEFLY_PHYSICS_GEOMETRY_H_
#define SPIKEFLY_PHYSICS_GEOMETRY_H_

#include <array>
#include <cstdint>

#include <Eigen/Core>

namespace spikefly::physics {

// An axis-aligned box in the world frame W (walls; the UAV's body).
struct Box {
  Eigen::Vector3d lo_W = Eigen::Vector3d::Zero();  // corner with the smallest coordinates
  Eigen::Vector3d hi_W = Eigen::Vector3d::Zero();  // corner with the largest coordinates
  double albedo = 0.8;                             // diffuse reflectance in [0, 1]
};

// A sphere in the world frame W (the ball).
struct Sphere {
  Eigen::Vector3d c_W = Eigen::Vector3d::Zero();  // centre
  double radius_m = 0.1;
  double albedo = 0.5;
};

// Every visible body of a world at one instant: the ground plane z = 0, up to
// kMaxBoxes boxes and kMaxSpheres spheres. The UAV carrying the camera is not
// part of it (the camera does not see its own body).
struct Scene {
  static constexpr int kMaxBoxes = 8;
  static constexpr int kMaxSpheres = 2;
  bool has_ground = true;
  double ground_albedo = 0.55;
  std::array<Box, kMaxBoxes> boxes{};
  int n_boxes = 0;
  std::array<Sphere, kMaxSpheres> spheres{};
  int n_spheres = 0;
  // How the boxes' faces look beyond their albedo (0 = plain, the default):
  // a value-noise texture on the face seen from the front (brightness *=
  // 1 + texture_contrast * n(y, z), n in [-1, 1] on a lattice of
  // texture_cell_m), and light falling off across it (brightness *= 1 +
  // light_gradient_per_m . (y, z - light_origin_z_m)).
  double texture_contrast = 0.0;
  double texture_cell_m = 0.15;
  std::uint64_t texture_seed = 0;
  Eigen::Vector2d light_gradient_per_m = Eigen::Vector2d::Zero();
  double light_origin_z_m = 2.0;
};

}  // namespace spikefly::physics

#endif  // SPIKEFLY_PHYSICS_GEOMETRY_H_
