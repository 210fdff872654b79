# Benchmarks of the control cycle (make bench): Google Benchmark, numbers not pass/fail.
find_package(benchmark REQUIRED)
add_executable(allegro_cycle_bench bench/cycle_bench.cc)
target_link_libraries(allegro_cycle_bench PRIVATE allegro_core allegro_config allegro_codec benchmark::benchmark)
target_compile_definitions(allegro_cycle_bench PRIVATE ALLEGRO_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/config")
