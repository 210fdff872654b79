# allegro_codec: the Allegro V4 CAN codec (pure: no allocation, no exceptions, no I/O).
# Spec: protocol/allegro_v4_can.md; vectors: protocol/vectors/*.json (shared with the Python codec).
add_library(allegro_codec STATIC src/can_codec.cc)
target_include_directories(allegro_codec PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/src")
target_compile_features(allegro_codec PUBLIC cxx_std_20)

add_executable(can_codec_test test/can_codec_test.cc)
target_link_libraries(can_codec_test PRIVATE allegro_codec GTest::gtest GTest::gtest_main nlohmann_json::nlohmann_json)
target_compile_definitions(can_codec_test PRIVATE ALLEGRO_VECTOR_DIR="${ALLEGRO_PROTOCOL_DIR}/vectors")
gtest_discover_tests(can_codec_test DISCOVERY_TIMEOUT 30)

# Benchmark (not a test): ns per decode/encode of the loop's frames.
add_executable(can_codec_bench test/can_codec_bench.cc)
target_link_libraries(can_codec_bench PRIVATE allegro_codec)
