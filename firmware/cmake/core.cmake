# allegro_core: the pure control core (no sockets, no threads, no LCM, no file parsing) and its
# unit tests; allegro_config: the TOML configuration and hand model files read into the core's
# types (config depends on core, never the other way).
add_library(allegro_core STATIC
  src/core/controller.cc
  src/core/cycle_assembler.cc
  src/core/fw_state.cc
  src/core/gravity.cc
  src/core/hand_model.cc
  src/core/setpoint_interpolator.cc
  src/core/setpoint_validation.cc
  src/core/timing_stats.cc
  src/core/torque_limits.cc
  src/core/velocity_filter.cc)
target_include_directories(allegro_core PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src/core")
target_link_libraries(allegro_core PUBLIC Eigen3::Eigen)
set_target_properties(allegro_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_library(allegro_config STATIC
  src/config/firmware_config.cc
  src/config/hand_model_file.cc
  src/config/toml_helpers.cc)
target_include_directories(allegro_config PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src/config")
target_link_libraries(allegro_config PUBLIC allegro_core PRIVATE PkgConfig::TOMLPP)
set_target_properties(allegro_config PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(ALLEGRO_CONFIG_DIR "${CMAKE_CURRENT_SOURCE_DIR}/config")

# the core's tests read the default configuration and model file (allegro_config) for their numbers
add_executable(allegro_core_test
  test/controller_test.cc
  test/cycle_assembler_test.cc
  test/gravity_test.cc
  test/hand_model_test.cc
  test/impedance_law_test.cc
  test/latest_slot_test.cc
  test/setpoint_interpolator_test.cc
  test/setpoint_validation_test.cc
  test/timing_stats_test.cc
  test/torque_limits_test.cc
  test/velocity_filter_test.cc)
target_link_libraries(allegro_core_test PRIVATE allegro_core allegro_config GTest::gtest_main)
target_compile_definitions(allegro_core_test PRIVATE ALLEGRO_CONFIG_DIR="${ALLEGRO_CONFIG_DIR}")
gtest_discover_tests(allegro_core_test DISCOVERY_MODE PRE_TEST)

add_executable(allegro_config_test
  test/firmware_config_test.cc
  test/hand_model_file_test.cc)
target_link_libraries(allegro_config_test PRIVATE allegro_config GTest::gtest_main)
target_compile_definitions(allegro_config_test PRIVATE ALLEGRO_CONFIG_DIR="${ALLEGRO_CONFIG_DIR}")
gtest_discover_tests(allegro_config_test DISCOVERY_MODE PRE_TEST)

# "no heap allocation in the cycle": its own binary, because it replaces malloc and operator new
add_executable(allegro_no_alloc_test test/no_alloc_test.cc)
target_link_libraries(allegro_no_alloc_test PRIVATE allegro_core allegro_config GTest::gtest)
target_compile_definitions(allegro_no_alloc_test PRIVATE ALLEGRO_CONFIG_DIR="${ALLEGRO_CONFIG_DIR}")
gtest_discover_tests(allegro_no_alloc_test DISCOVERY_MODE PRE_TEST)
