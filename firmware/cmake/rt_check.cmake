# `allegro-fw --check-rt`: kernel, scheduling/memory-locking rights, CPU isolation, CAN interface.
# Pure evaluation + a file-reading shell, tested against fake sysfs/procfs roots.
add_library(allegro_rt_check STATIC src/rt_check/rt_check.cc)
target_include_directories(allegro_rt_check PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src/rt_check")
target_link_libraries(allegro_rt_check PRIVATE nlohmann_json::nlohmann_json)

add_executable(rt_check_test test/rt_check_test.cc)
target_link_libraries(rt_check_test PRIVATE allegro_rt_check nlohmann_json::nlohmann_json GTest::gtest_main)
gtest_discover_tests(rt_check_test)
