find_package(benchmark REQUIRED)
add_executable(engine_bench engine_bench.cpp)
target_link_libraries(engine_bench PRIVATE fractal::engine benchmark::benchmark_main)

# Contact-time solver: naive against stable formula, accuracy and cost (tools/speed_accuracy.py).
add_executable(contact_time_accuracy contact_time_accuracy.cpp)
target_link_libraries(contact_time_accuracy PRIVATE fractal::engine)

# A timed segment of the elastic gas, for A/B runs of the event loop (bench/RESULTS.md).
# It runs in huge pages as fractal-ed does (the CLI's huge_pages.cpp).
add_executable(gas_segment gas_segment.cpp ${PROJECT_SOURCE_DIR}/src/cli/huge_pages.cpp)
target_include_directories(gas_segment PRIVATE ${PROJECT_SOURCE_DIR}/src/cli)
target_link_libraries(gas_segment PRIVATE fractal::engine)

# Dependent-load latency against the working set: what a random access costs on this machine.
add_executable(load_latency load_latency.cpp)
