# The spikefly binary: CLI subcommands (and later the HTTP/WebSocket server).
add_library(spikefly_cli
  cli/neuron_command.cc
  cli/physics_commands.cc
)
target_include_directories(spikefly_cli PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_cli PUBLIC spikefly_snn CLI11::CLI11 nlohmann_json::nlohmann_json
                      PRIVATE spikefly_options)
target_link_libraries(spikefly_cli PRIVATE spikefly_scenarios)

add_executable(spikefly main.cc)
target_link_libraries(spikefly PRIVATE spikefly_cli spikefly_options)
