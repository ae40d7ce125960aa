# Runs without HTTP: the data directory (store), the registry of runs, the
# training threads (scheduler), each run's stream fan-out, and the run
# manager that joins them; sweeps (grids of runs) on top of it. No Beast, no status codes.
add_library(spikefly_runs
  run_error.h
  run_view.cc
  run_store.cc
  run_registry.cc
  run_stream.cc
  scheduler.cc
  run_manager.cc
  sweeps.cc
  utc_time.cc
)
target_include_directories(spikefly_runs PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_runs PUBLIC spikefly_engine spikefly_safetensors nlohmann_json::nlohmann_json
                      Threads::Threads PRIVATE spikefly_options)
