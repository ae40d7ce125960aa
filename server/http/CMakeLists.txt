# The HTTP side: REST routing and error mapping (api.cc, no Beast) and the
# Boost.Beast listener (server.cc, the one translation unit that includes Beast).

# The OpenAPI document is served from the binary; it is edited as JSON.
set(SPIKEFLY_OPENAPI ${CMAKE_CURRENT_SOURCE_DIR}/openapi.json)
file(READ ${SPIKEFLY_OPENAPI} OPENAPI_JSON)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${SPIKEFLY_OPENAPI})
configure_file(openapi.cc.in ${CMAKE_CURRENT_BINARY_DIR}/openapi.cc @ONLY)

add_library(spikefly_api
  api.cc
  ${CMAKE_CURRENT_BINARY_DIR}/openapi.cc
)
target_include_directories(spikefly_api PUBLIC ${SPIKEFLY_ROOT})
target_link_libraries(spikefly_api PUBLIC spikefly_runs spikefly_engine spikefly_safetensors nlohmann_json::nlohmann_json
                      PRIVATE spikefly_options)

add_library(spikefly_http server.cc)
target_link_libraries(spikefly_http PUBLIC spikefly_api PRIVATE Boost::headers spikefly_options)
# GCC 12's -Wnull-dereference fires inside inlined Asio internals.
set_source_files_properties(server.cc PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)
