# scenarios: environments behind the Reset/Step contract. The Bullet ones
# reach Bullet only through physics/.
add_library(spikefly_scenarios
  gridworld.cc
  # Ball avoidance and window crossing (Bullet worlds through physics/).
  ball_avoidance.cc
  ball_policies.cc
  window_crossing.cc
)
target_include_directories(spikefly_scenarios PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_scenarios PUBLIC spikefly_physics PRIVATE spikefly_options)
