# allegro-fw: the SocketCAN + LCM shell around allegro_core (needs allegro_codec from
# protocol.cmake and the generated LCM headers).
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
# sd_notify (READY / WATCHDOG / STOPPING) for tools/allegro_tools/deploy/systemd/allegro-fw.service (Type=notify)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

add_library(allegro_shell STATIC
  src/shell/auth_reject.cc
  src/shell/can_socket.cc
  src/shell/control_loop.cc
  src/shell/fw_app.cc
  src/shell/hand_session.cc
  src/shell/lcm_convert.cc
  src/shell/lcm_input.cc
  src/shell/lcm_url.cc
  src/shell/lcm_route.cc
  src/shell/realtime.cc
  src/shell/status_publisher.cc)
target_link_libraries(allegro_shell PUBLIC allegro_core allegro_config allegro_codec allegro_lcm_types Threads::Threads PkgConfig::SYSTEMD
  allegro_auth   # auth.cmake: setpoint authentication (network mode)
  allegro_rt_check)  # rt_check.cmake: ResolveLoopCpu, ParseCpuList for realtime.cpu = "auto"
# lcm-gen's headers do not pass -Wconversion; -isystem (which wins over the plain -I from
# allegro_lcm_types) keeps -Werror for our code only
target_include_directories(allegro_shell PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src/shell")
target_include_directories(allegro_shell SYSTEM PUBLIC "${ALLEGRO_LCM_GEN_DIR}")

add_executable(allegro-fw src/shell/main.cc)
# allegro_rt_check: firmware/cmake/rt_check.cmake (`--check-rt`)
target_link_libraries(allegro-fw PRIVATE allegro_shell allegro_rt_check CLI11::CLI11)
target_compile_definitions(allegro-fw PRIVATE
  ALLEGRO_DEFAULT_CONFIG="${CMAKE_CURRENT_SOURCE_DIR}/config/allegro_v4_right.toml")

add_executable(allegro_shell_test test/control_loop_test.cc test/fw_app_test.cc test/hand_session_test.cc test/log_budget_test.cc
  test/setpoint_rejects_test.cc test/status_publisher_test.cc test/lcm_convert_test.cc test/lcm_input_fuzz_test.cc
  test/lcm_route_test.cc test/lcm_untrusted_test.cc test/lcm_url_test.cc test/realtime_test.cc test/spsc_queue_test.cc)
target_link_libraries(allegro_shell_test PRIVATE allegro_shell GTest::gtest_main)
target_compile_definitions(allegro_shell_test PRIVATE ALLEGRO_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/config")
gtest_discover_tests(allegro_shell_test DISCOVERY_MODE PRE_TEST)
