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
