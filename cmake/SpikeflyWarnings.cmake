# Compile options shared by every spikefly target: warnings on, optional
# sanitizers, a fixed instruction-set level so results do not depend on the
# machine that built the binary.
add_library(spikefly_options INTERFACE)
target_compile_options(spikefly_options INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
  -Wcast-align -Woverloaded-virtual -Wdouble-promotion
  -Wimplicit-fallthrough)
if(SPIKEFLY_WERROR)
  target_compile_options(spikefly_options INTERFACE -Werror)
endif()
if(SPIKEFLY_ARCH)
  target_compile_options(spikefly_options INTERFACE -march=${SPIKEFLY_ARCH})
endif()
if(SPIKEFLY_SANITIZE)
  target_compile_options(spikefly_options INTERFACE
    -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(spikefly_options INTERFACE -fsanitize=address,undefined)
  target_compile_definitions(spikefly_options INTERFACE SPIKEFLY_SANITIZE=1)
endif()
if(SPIKEFLY_TSAN)
  # ThreadSanitizer: no target_clones (their ifunc resolvers run before the
  # TSan runtime is up), see SPIKEFLY_TARGET_CLONES.
  target_compile_options(spikefly_options INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(spikefly_options INTERFACE -fsanitize=thread)
  target_compile_definitions(spikefly_options INTERFACE SPIKEFLY_TSAN=1)
endif()
if(SPIKEFLY_FUZZ)
  # libFuzzer coverage (clang only) on every library; the fuzz targets add
  # -fsanitize=fuzzer to link libFuzzer's main.
  target_compile_options(spikefly_options INTERFACE
    -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(spikefly_options INTERFACE -fsanitize=address,undefined)
  target_compile_definitions(spikefly_options INTERFACE SPIKEFLY_FUZZ=1)
endif()
if(NOT SPIKEFLY_TARGET_CLONES)
  target_compile_definitions(spikefly_options INTERFACE SPIKEFLY_NO_TARGET_CLONES=1)
endif()
