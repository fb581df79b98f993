cmake_minimum_required(VERSION 3.25)
project(fractal-ed VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FRACTAL_BUILD_TESTS "Build the GoogleTest suite" ON)
option(FRACTAL_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(FRACTAL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

# Determinism: the same operations on every path, no contraction into FMA, no fast-math.
add_compile_options(-Wall -Wextra -Wpedantic -ffp-contract=off -fno-fast-math)
if(FRACTAL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

add_library(fractal_engine
  src/analysis.cpp
  src/broad_phase.cpp
  src/checkpoint.cpp
  src/cluster_tree.cpp
  src/elastic_gas.cpp
  src/index_sort.cpp
  src/initial_state.cpp
  src/narrow_phase.cpp
  src/output_files.cpp
  src/overlap.cpp
  src/particle_event_calendar.cpp
  src/particle_state.cpp
  src/radius_bins.cpp
  src/simulation.cpp
  src/spatial_order.cpp
)
add_library(fractal::engine ALIAS fractal_engine)
target_include_directories(fractal_engine PUBLIC include)
target_link_libraries(fractal_engine PUBLIC Eigen3::Eigen TBB::tbb PRIVATE PkgConfig::XXHASH)
target_compile_definitions(fractal_engine PUBLIC FRACTAL_VERSION="${PROJECT_VERSION}" EIGEN_DONT_PARALLELIZE)

add_executable(fractal-ed src/cli/main.cpp src/cli/simulate_command.cpp src/cli/speedup_command.cpp
  src/cli/analyze_command.cpp src/cli/observables.cpp src/cli/huge_pages.cpp)
target_compile_definitions(fractal-ed PRIVATE FRACTAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(fractal-ed PRIVATE fractal::engine CLI11::CLI11 nlohmann_json::nlohmann_json)

if(FRACTAL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FRACTAL_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
