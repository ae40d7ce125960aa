# The spikefly binary: CLI subcommands and the HTTP/WebSocket server.

# Engine pieces that know no scenario: the safetensors weights format.
add_library(spikefly_safetensors engine/safetensors.cc)
target_include_directories(spikefly_safetensors PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_safetensors PUBLIC nlohmann_json::nlohmann_json PRIVATE spikefly_options)

add_subdirectory(http)

add_library(spikefly_cli
  cli/neuron_command.cc
)
target_include_directories(spikefly_cli PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_cli PUBLIC spikefly_snn CLI11::CLI11 nlohmann_json::nlohmann_json
                      PRIVATE spikefly_options)

# `spikefly serve`; linked into the binary together with the engine's scenario registry.
add_library(spikefly_serve_cli cli/serve_command.cc)
target_link_libraries(spikefly_serve_cli PUBLIC spikefly_http CLI11::CLI11 PRIVATE spikefly_options)
target_compile_definitions(spikefly_serve_cli PRIVATE SPIKEFLY_DEFAULT_WEB_DIR="${SPIKEFLY_ROOT}/web")

add_executable(spikefly main.cc)
target_link_libraries(spikefly PRIVATE spikefly_cli spikefly_options)
