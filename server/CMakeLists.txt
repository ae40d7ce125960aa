# The training engine: joins snn and scenarios; knows nothing of HTTP.
add_library(spikefly_engine
  engine/ball_agents.cc
  engine/ball_trainer.cc
  engine/episode_record.cc
  engine/gradient_reduce.cc
  engine/gridworld_trainer.cc
  engine/registry.cc
  engine/sweep.cc
  engine/thread_pool.cc
  engine/task_pool.cc
  engine/window_trainer.cc
  engine/weights_json.cc
)
target_include_directories(spikefly_engine PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_engine PUBLIC spikefly_snn spikefly_scenarios spikefly_safetensors
                      nlohmann_json::nlohmann_json Threads::Threads PRIVATE spikefly_options)

# The engine's MPI reduce backend: the one engine library that links MPI.
add_library(spikefly_engine_mpi engine/mpi_reducer.cc)
target_include_directories(spikefly_engine_mpi PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_engine_mpi PUBLIC spikefly_engine PRIVATE MPI::MPI_CXX spikefly_options)

# Engine pieces that know no scenario: the safetensors weights format.
add_library(spikefly_safetensors engine/safetensors.cc)
target_include_directories(spikefly_safetensors PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_safetensors PUBLIC nlohmann_json::nlohmann_json PRIVATE spikefly_options)

# Runs without HTTP (server/runs), then the HTTP/WebSocket server (server/http).
add_subdirectory(runs)
add_subdirectory(http)

# The spikefly binary: CLI subcommands and the server.
add_library(spikefly_cli
  cli/neuron_command.cc
  cli/train_commands.cc
  cli/ball_commands.cc
  cli/window_commands.cc
  cli/physics_commands.cc
  cli/serve_command.cc
  cli/sweep_command.cc
  cli/io.cc
  cli/run_driver.cc
)
target_include_directories(spikefly_cli PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_cli PUBLIC spikefly_engine spikefly_engine_mpi spikefly_runs spikefly_http spikefly_snn CLI11::CLI11
                      nlohmann_json::nlohmann_json PRIVATE spikefly_options)
target_link_libraries(spikefly_cli PRIVATE spikefly_scenarios)
target_compile_definitions(spikefly_cli PRIVATE SPIKEFLY_DEFAULT_WEB_DIR="${SPIKEFLY_ROOT}/web")

add_executable(spikefly main.cc)
target_link_libraries(spikefly PRIVATE spikefly_cli spikefly_options)
