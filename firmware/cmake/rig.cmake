# Helpers the rig tests (tests/rig, run inside allegro-rig) drive: they need a real SocketCAN
# interface, so they are built here but run only by pytest -m rig, not by ctest.
add_executable(can_probe test/rig/can_probe.cc)
target_link_libraries(can_probe PRIVATE allegro_codec nlohmann_json::nlohmann_json)
