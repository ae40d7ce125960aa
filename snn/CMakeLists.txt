# snn: the spiking neuron model, layers, temporal decoding and gradients.
# Depends on Eigen and the standard library only.
add_library(spikefly_snn
  lif.cc
  network.cc
  gradients.cc
)
target_include_directories(spikefly_snn PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_snn PUBLIC Eigen3::Eigen PRIVATE spikefly_options)
