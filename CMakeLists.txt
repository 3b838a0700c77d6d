cmake_minimum_required(VERSION 3.25)
project(flexdem VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(FLEXDEM_BUILD_TESTS "Build the test suite" ON)
option(FLEXDEM_BUILD_BENCH "Build the benchmarks" OFF)
option(FLEXDEM_NATIVE "Optimise for this CPU (-march=native)" OFF)
option(FLEXDEM_WERROR "Treat warnings as errors" ON)
option(FLEXDEM_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
option(FLEXDEM_BUILD_FUZZ "Build the libFuzzer targets (clang)" OFF)

find_package(fmt REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenMP)

add_library(flexdem_warnings INTERFACE)
target_compile_options(flexdem_warnings INTERFACE -Wall -Wextra -Wpedantic $<$<BOOL:${FLEXDEM_WERROR}>:-Werror>)
# No contraction of a * b + c into a fused multiply-add (GCC contracts by default in C++ once
# the target has FMA, as -march=native does): every SIMD lane of the contact kernel then does
# the IEEE operations of the scalar law, and a native build gives the portable build's numbers.
target_compile_options(flexdem_warnings INTERFACE -ffp-contract=off)
# No errno from the math functions (nothing reads it): a square root is then the instruction
# alone, not the instruction, a test and a call kept for a negative argument (68 such calls in
# the wall rows alone), and loops with square roots can be vectorised. Same IEEE results.
target_compile_options(flexdem_warnings INTERFACE -fno-math-errno)
if(FLEXDEM_NATIVE)
  target_compile_options(flexdem_warnings INTERFACE -march=native)
endif()
if(FLEXDEM_SANITIZE)
  # -fno-sanitize-recover: undefined behaviour fails the test instead of printing and going on
  target_compile_options(flexdem_warnings INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=all
                                                    -fno-omit-frame-pointer)
  target_link_options(flexdem_warnings INTERFACE -fsanitize=address,undefined)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

# The engine: one library, folders in dependency order (see docs/architecture.md).
file(GLOB FLEXDEM_SOURCES CONFIGURE_DEPENDS
  src/core/*.cpp src/particles/*.cpp src/contact/*.cpp src/boundary/*.cpp
  src/engine/*.cpp src/lab/*.cpp src/io/*.cpp)
add_library(flexdem_engine STATIC ${FLEXDEM_SOURCES})
target_include_directories(flexdem_engine PUBLIC src)
target_compile_definitions(flexdem_engine PUBLIC FLEXDEM_VERSION="${PROJECT_VERSION}")
target_link_libraries(flexdem_engine PUBLIC fmt::fmt tomlplusplus::tomlplusplus PRIVATE flexdem_warnings)
if(OpenMP_CXX_FOUND)
  target_link_libraries(flexdem_engine PUBLIC OpenMP::OpenMP_CXX)
endif()

add_executable(flexdem src/app/main.cpp)
target_link_libraries(flexdem PRIVATE flexdem_engine CLI11::CLI11 flexdem_warnings)
target_compile_definitions(flexdem PRIVATE FLEXDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(FLEXDEM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FLEXDEM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(FLEXDEM_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
