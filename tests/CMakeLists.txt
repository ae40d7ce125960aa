include(GoogleTest)

# The sanitizer builds (make tsan, make sanitize) run the tests several times
# slower: the server tests' time limit grows with them.
set(SPIKEFLY_SERVER_TEST_TIMEOUT 120)
set(SPIKEFLY_MPI_TEST_TIMEOUT 600)
if(SPIKEFLY_TSAN OR SPIKEFLY_SANITIZE)
  set(SPIKEFLY_SERVER_TEST_TIMEOUT 1200)
  set(SPIKEFLY_MPI_TEST_TIMEOUT 2400)
endif()

# One test executable per source folder, mirroring the tree.
add_executable(snn_test
  snn/lif_test.cc
  snn/network_test.cc
  snn/event_window_test.cc
  snn/gradients_test.cc
  snn/allocation_test.cc
  allocation_counter.cc
  snn/hidden_actor_critic_test.cc
  snn/actor_critic_test.cc
)
target_link_libraries(snn_test PRIVATE spikefly_snn GTest::gtest_main spikefly_options)
gtest_discover_tests(snn_test DISCOVERY_TIMEOUT 60)
# The gradient and reference checks again, on the double-precision build.
add_executable(snn_f64_test snn/gradients_test.cc snn/network_test.cc snn/event_window_test.cc
               snn/hidden_actor_critic_test.cc snn/actor_critic_test.cc)
target_link_libraries(snn_f64_test PRIVATE spikefly_snn_f64 GTest::gtest_main spikefly_options)
gtest_discover_tests(snn_f64_test TEST_PREFIX f64. DISCOVERY_TIMEOUT 60)

add_executable(engine_test engine/gridworld_trainer_test.cc engine/ball_trainer_test.cc engine/ball_checkpoint_test.cc
               engine/episode_record_test.cc engine/registry_test.cc engine/sweep_test.cc engine/window_trainer_test.cc
               engine/ball_allocation_test.cc engine/ball_agents_test.cc engine/ball_imitation_fit_test.cc engine/task_pool_test.cc engine/gradient_reduce_test.cc allocation_counter.cc)
target_link_libraries(engine_test PRIVATE spikefly_engine GTest::gtest_main spikefly_options)
gtest_discover_tests(engine_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS engine)

# physics: real Bullet worlds, the camera, event coding, window perception.
add_executable(physics_test
  physics/ball_test.cc
  physics/uav_test.cc
  physics/world_test.cc
  physics/camera_test.cc
  physics/events_test.cc
  physics/window_perception_test.cc
  physics/wind_test.cc
  physics/png_test.cc
  physics/allocation_test.cc
  physics/png_test.cc
  allocation_counter.cc
)
# The allocation test hooks Bullet's allocator, so this one links Bullet too.
find_package(PNG REQUIRED)
target_link_libraries(physics_test PRIVATE spikefly_physics PkgConfig::BULLET PNG::PNG GTest::gtest_main spikefly_options)
gtest_discover_tests(physics_test DISCOVERY_TIMEOUT 60)

# scenarios: the ball-avoidance and window-crossing environments, policies.
add_executable(scenarios_test
  scenarios/gridworld_test.cc
  scenarios/ball_avoidance_test.cc
  scenarios/ball_policies_test.cc
  scenarios/window_crossing_test.cc
  scenarios/allocation_test.cc
  allocation_counter.cc
)
target_link_libraries(scenarios_test PRIVATE spikefly_scenarios Threads::Threads GTest::gtest_main spikefly_options)
gtest_discover_tests(scenarios_test DISCOVERY_TIMEOUT 60)

# The CLI, run as a user runs it.
add_test(NAME cli.neuron COMMAND ${CMAKE_COMMAND}
         -DSPIKEFLY=$<TARGET_FILE:spikefly> -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/neuron_cli_test.cmake)
add_test(NAME cli.train_gridworld COMMAND ${CMAKE_COMMAND} -DSPIKEFLY=$<TARGET_FILE:spikefly>
         -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/train_cli_test.cmake)
add_test(NAME cli.ball COMMAND ${CMAKE_COMMAND} -DSPIKEFLY=$<TARGET_FILE:spikefly>
         -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/ball_cli_test.cmake)
add_test(NAME cli.window COMMAND ${CMAKE_COMMAND} -DSPIKEFLY=$<TARGET_FILE:spikefly>
         -DWORKDIR=${CMAKE_CURRENT_BINARY_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/window_cli_test.cmake)
add_test(NAME cli.physics COMMAND ${CMAKE_COMMAND}
         -DSPIKEFLY=$<TARGET_FILE:spikefly> -DOUT=${CMAKE_CURRENT_BINARY_DIR}/cli_physics_out
         -P ${CMAKE_CURRENT_SOURCE_DIR}/cli/physics_cli_test.cmake)
set_tests_properties(cli.neuron cli.train_gridworld cli.ball cli.physics PROPERTIES LABELS cli)

# Data-parallel training, faults and resume, and a sweep under mpirun -np 2.
add_test(NAME cli.mpi COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/mpi_cli_test.sh $<TARGET_FILE:spikefly>
         ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(cli.mpi PROPERTIES PROCESSORS 2 TIMEOUT ${SPIKEFLY_MPI_TEST_TIMEOUT})

# Benchmarks: not tests. Run with build/tests/spikefly_bench.
add_executable(spikefly_bench
  bench/snn_bench.cc
  bench/physics_bench.cc
  bench/ball_bench.cc
  bench/window_bench.cc
)
target_link_libraries(spikefly_bench PRIVATE spikefly_snn benchmark::benchmark spikefly_options)
target_link_libraries(spikefly_bench PRIVATE spikefly_scenarios spikefly_engine)

# The server: storage and formats without sockets, then the real server over
# real sockets (Beast client in http_client.cc only).
add_executable(server_unit_test
  server/safetensors_test.cc
  server/run_store_test.cc
  server/external_run_test.cc
)
target_link_libraries(server_unit_test PRIVATE spikefly_runs GTest::gtest_main spikefly_options)
gtest_discover_tests(server_unit_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS server)

add_library(spikefly_test_http_client STATIC server/http_client.cc)
target_include_directories(spikefly_test_http_client PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_test_http_client PUBLIC nlohmann_json::nlohmann_json PRIVATE Boost::headers spikefly_options)
set_source_files_properties(server/http_client.cc PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

add_executable(server_test server/server_test.cc)
target_link_libraries(server_test PRIVATE spikefly_http spikefly_test_http_client GTest::gtest_main spikefly_options)
gtest_discover_tests(server_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${SPIKEFLY_SERVER_TEST_TIMEOUT} LABELS server)

# The adversarial probe's defects, each over real sockets.
add_executable(server_hardening_test server/hardening_test.cc)
target_link_libraries(server_hardening_test PRIVATE spikefly_http spikefly_engine spikefly_test_http_client
                      GTest::gtest_main spikefly_options)
gtest_discover_tests(server_hardening_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${SPIKEFLY_SERVER_TEST_TIMEOUT} LABELS server)

add_executable(gridworld_server_test server/gridworld_server_test.cc server/sweep_server_test.cc)
target_link_libraries(gridworld_server_test PRIVATE spikefly_http spikefly_engine spikefly_test_http_client
                      GTest::gtest_main spikefly_options)
gtest_discover_tests(gridworld_server_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${SPIKEFLY_SERVER_TEST_TIMEOUT} LABELS server)

# The real binary as a subprocess: kill -9, restart, resume; SIGTERM.
add_executable(serve_process_test server/serve_process_test.cc)
target_link_libraries(serve_process_test PRIVATE spikefly_runs spikefly_test_http_client GTest::gtest_main spikefly_options)
target_compile_definitions(serve_process_test PRIVATE SPIKEFLY_BIN="$<TARGET_FILE:spikefly>")
add_dependencies(serve_process_test spikefly)
gtest_discover_tests(serve_process_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${SPIKEFLY_SERVER_TEST_TIMEOUT} LABELS server)

# Soak and crash loops (label soak): short here, long with SPIKEFLY_SOAK=long (make soak).
add_executable(server_soak_test server/soak_test.cc)
target_link_libraries(server_soak_test PRIVATE spikefly_http spikefly_engine spikefly_test_http_client
                      GTest::gtest_main spikefly_options)
target_compile_definitions(server_soak_test PRIVATE SPIKEFLY_BIN="$<TARGET_FILE:spikefly>")
add_dependencies(server_soak_test spikefly)
gtest_discover_tests(server_soak_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 1800 LABELS "soak;server")

# Server measurements (throughput with stream clients, request latency under
# load, a stalled client's memory): build/tests/server_bench.
add_executable(server_bench bench/server_bench.cc)
target_link_libraries(server_bench PRIVATE spikefly_http spikefly_engine Boost::headers spikefly_options)
set_source_files_properties(bench/server_bench.cc PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)
# The server's one worker pool: 8 ball runs together vs 1 alone: build/tests/server_pool_bench.
add_executable(server_pool_bench bench/server_pool_bench.cc)
target_link_libraries(server_pool_bench PRIVATE spikefly_runs spikefly_engine spikefly_options)
# What a ball POST /runs waits for, beside what it used to: build/tests/server_create_bench.
add_executable(server_create_bench bench/server_create_bench.cc)
target_link_libraries(server_create_bench PRIVATE spikefly_runs spikefly_engine spikefly_scenarios spikefly_options)

# The dashboard's pure modules (run-state reducer, decimation, palette) in
# node, without a browser; node comes with scripts/install-deps.sh.
find_program(SPIKEFLY_NODE node)
if(SPIKEFLY_NODE)
  add_test(NAME web.state COMMAND ${SPIKEFLY_NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/web/state_test.mjs)
  set_tests_properties(web.state PROPERTIES TIMEOUT 60)
endif()

# The dashboard in a real browser (chromium + playwright-core) against a real
# `spikefly serve`; skipped (code 77) only when chromium is not installed.
add_test(NAME web.dashboard
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/web/run_dashboard_test.sh $<TARGET_FILE:spikefly>
                 ${SPIKEFLY_ROOT}/web ${CMAKE_CURRENT_BINARY_DIR}/web)
set_tests_properties(web.dashboard PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 180 LABELS browser)
add_subdirectory(fuzz)
