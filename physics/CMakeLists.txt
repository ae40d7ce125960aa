# physics: Bullet worlds, the UAV, the ball, the camera and OpenCV perception.
# Bullet stays inside this library: public headers expose Eigen and our types.
add_library(spikefly_physics INTERFACE)
target_include_directories(spikefly_physics INTERFACE ${SPIKEFLY_ROOT})
