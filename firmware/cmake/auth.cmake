# Setpoint authentication (network mode): HMAC-SHA256 from OpenSSL libcrypto, replay protection.
# allegro-fw links allegro_auth; see tools/allegro_tools/deploy/README.md.
find_package(OpenSSL 3.0 REQUIRED COMPONENTS Crypto)

add_library(allegro_auth STATIC src/auth/setpoint_auth.cc)
target_include_directories(allegro_auth PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src/auth")
target_link_libraries(allegro_auth PUBLIC OpenSSL::Crypto)

add_executable(setpoint_auth_test test/setpoint_auth_test.cc)
target_link_libraries(setpoint_auth_test PRIVATE allegro_auth nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(setpoint_auth_test PRIVATE
  ALLEGRO_AUTH_VECTORS="${ALLEGRO_PROTOCOL_DIR}/vectors/auth.json")
gtest_discover_tests(setpoint_auth_test)
