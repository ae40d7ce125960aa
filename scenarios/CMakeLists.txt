# scenarios: environments behind the Reset(seed)/Step(action) contract.
add_library(spikefly_scenarios INTERFACE)
target_include_directories(spikefly_scenarios INTERFACE ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_scenarios INTERFACE spikefly_physics)
