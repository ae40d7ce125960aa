# physics: Bullet worlds, the UAV, the ball, the camera and OpenCV perception.
# Bullet stays inside this library: public headers expose Eigen and our types.
find_package(PNG REQUIRED)
add_library(spikefly_physics
  uav.cc
  ball.cc
  wall.cc
  world.cc
  camera.cc
  events.cc
  window_perception.cc
  wind.cc
  png.cc
)
target_include_directories(spikefly_physics PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_physics
  PUBLIC Eigen3::Eigen opencv::parts
  PRIVATE PkgConfig::BULLET PNG::PNG spikefly_options)
