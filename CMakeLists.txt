cmake_minimum_required(VERSION 3.25)
project(spikefly VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the benchmarks and the learning tests want optimised code.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(SPIKEFLY_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SPIKEFLY_WERROR "Treat warnings as errors" OFF)
option(SPIKEFLY_TSAN "Build with ThreadSanitizer (implies SPIKEFLY_TARGET_CLONES=OFF)" OFF)
option(SPIKEFLY_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)
option(SPIKEFLY_TARGET_CLONES "Compile the SNN inner loops for several instruction sets (GCC target_clones)" ON)
if(SPIKEFLY_TSAN OR SPIKEFLY_FUZZ)
  set(SPIKEFLY_TARGET_CLONES OFF CACHE BOOL "" FORCE)
endif()
set(SPIKEFLY_ARCH "x86-64-v3" CACHE STRING
    "Value for -march (x86-64-v3 = AVX2+FMA; 'native' for this CPU; empty for the compiler default)")

include(cmake/SpikeflyWarnings.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
# Bullet in double precision (Debian ships both); only physics/ links it.
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet-float64)
include(cmake/OpenCVParts.cmake)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Boost 1.81 EXACT REQUIRED)
find_package(Threads REQUIRED)
# Data-parallel training over several processes/machines (server/engine/mpi_reducer.*);
# only the engine's MPI library and the CLI link it.
set(MPI_CXX_SKIP_MPICXX ON)  # the C API from C++; not the deprecated C++ bindings
find_package(MPI REQUIRED COMPONENTS CXX)
# PNG files (physics/png.h): libpng instead of OpenCV's imgcodecs and its GDAL/Mesa tail.
find_package(PNG REQUIRED)

# Every target includes from the repository root: #include "snn/lif.h".
set(SPIKEFLY_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

include(CTest)

add_subdirectory(snn)
add_subdirectory(physics)
add_subdirectory(scenarios)
add_subdirectory(server)

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests)
endif()
