# Fuzz targets (one LLVMFuzzerTestOneInput each). Every build replays the
# seed corpus through them as ctest tests (fuzz.<name>); the clang build
# with -DSPIKEFLY_FUZZ=ON links libFuzzer instead (`make fuzz`).
set(SPIKEFLY_FUZZ_TARGETS router config safetensors weights_json checkpoint metrics)
set(fuzz_libs_router spikefly_api)
set(fuzz_libs_config spikefly_engine)
set(fuzz_libs_safetensors spikefly_safetensors spikefly_engine)
set(fuzz_libs_weights_json spikefly_engine)
set(fuzz_libs_checkpoint spikefly_runs spikefly_engine)
set(fuzz_libs_metrics spikefly_runs)

foreach(name IN LISTS SPIKEFLY_FUZZ_TARGETS)
  if(SPIKEFLY_FUZZ)
    add_executable(fuzz_${name} fuzz_${name}.cc)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${name} fuzz_${name}.cc replay_main.cc)
    add_test(NAME fuzz.${name} COMMAND fuzz_${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    set_tests_properties(fuzz.${name} PROPERTIES TIMEOUT 120 LABELS fuzz)
  endif()
  target_include_directories(fuzz_${name} PRIVATE ${SPIKEFLY_ROOT})
  target_link_libraries(fuzz_${name} PRIVATE ${fuzz_libs_${name}} spikefly_options)
endforeach()
