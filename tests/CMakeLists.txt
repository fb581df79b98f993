find_package(GTest REQUIRED)
include(GoogleTest)

add_library(fractal_reference STATIC reference/brute_force.cpp)
target_include_directories(fractal_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fractal_reference PUBLIC fractal::engine)

set(FRACTAL_UNIT_TESTS
  analysis_test
  broad_phase_test
  checkpoint_test
  cluster_tree_test
  contact_filter_test
  contact_time_test
  elastic_gas_test
  elastic_gas_strips_test
  event_queue_test
  floor_test
  index_sort_test
  initial_csv_fuzz_test
  initial_state_test
  narrow_phase_test
  output_files_test
  particle_event_calendar_test
  particle_state_test
  radius_bins_test
  release_pages_test
  simulation_test
  simulation_reference_test
  vec_test
)
foreach(name IN LISTS FRACTAL_UNIT_TESTS)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE fractal::engine fractal_reference GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)
endforeach()

add_executable(stability_test stability_test.cpp)
target_link_libraries(stability_test PRIVATE fractal::engine fractal_reference GTest::gtest_main)
gtest_discover_tests(stability_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS stability)

add_executable(determinism_test determinism_test.cpp)
target_link_libraries(determinism_test PRIVATE fractal::engine GTest::gtest_main)
gtest_discover_tests(determinism_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS determinism)
add_test(NAME determinism_cli_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/determinism_cli_test.sh $<TARGET_FILE:fractal-ed>)
set_tests_properties(determinism_cli_test PROPERTIES LABELS determinism)

# The command line, as a user runs it: exit codes, error lines, output files.
add_test(NAME cli_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:fractal-ed>)
set_tests_properties(cli_test PROPERTIES LABELS cli)
add_test(NAME analyze_cli_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/analyze_cli_test.sh $<TARGET_FILE:fractal-ed>)
set_tests_properties(analyze_cli_test PROPERTIES LABELS cli)
# The Python tools (paper-figures, plot-speedup) at a tiny size, as a user runs them.
add_test(NAME tools_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tools_test.sh $<TARGET_FILE:fractal-ed>)
set_tests_properties(tools_test PROPERTIES LABELS cli)
# The benchmark programs and scripts at tiny sizes (they are never timed here).
if(FRACTAL_BUILD_BENCHMARKS)
  add_test(NAME bench_smoke_test
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/bench_smoke_test.sh $<TARGET_FILE:fractal-ed> $<TARGET_FILE:engine_bench>
                   $<TARGET_FILE:gas_segment> $<TARGET_FILE:load_latency>)
  set_tests_properties(bench_smoke_test PROPERTIES LABELS cli)
endif()
