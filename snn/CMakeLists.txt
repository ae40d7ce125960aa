# snn: the spiking neuron model, layers, temporal decoding and gradients.
# Depends on Eigen and the standard library only.
add_library(spikefly_snn
  lif.cc
  network.cc
  event_window.cc
  gradients.cc
  actor_critic.cc
  hidden_actor_critic.cc
)
target_include_directories(spikefly_snn PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_snn PUBLIC Eigen3::Eigen PRIVATE spikefly_options)

# The same sources in double precision, for the tests that compare gradients
# with finite differences (float noise would hide errors below ~1e-3).
if(BUILD_TESTING)
  add_library(spikefly_snn_f64 EXCLUDE_FROM_ALL lif.cc network.cc event_window.cc gradients.cc actor_critic.cc
              hidden_actor_critic.cc)
  target_include_directories(spikefly_snn_f64 PUBLIC ${SPIKEFLY_ROOT})
  target_compile_definitions(spikefly_snn_f64 PUBLIC SPIKEFLY_SNN_DOUBLE=1)
  target_link_libraries(spikefly_snn_f64 PUBLIC Eigen3::Eigen PRIVATE spikefly_options)
endif()
