# allegro_core_py: Python bindings of the control core (firmware/python), for native repeated
# closed-loop runs with the simulated hand (tools/allegro_tools/sim/ablation.py). Built into
# <build>/python; `make setup` puts that directory on the venv's sys.path. Skipped when pybind11 or
# the Python headers are missing (the firmware itself does not need them).
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
find_package(pybind11 CONFIG QUIET)
if(pybind11_FOUND AND Python3_FOUND)
  pybind11_add_module(allegro_core_py python/allegro_core_py.cc)
  target_link_libraries(allegro_core_py PRIVATE allegro_core allegro_config)
  # commands come in as lcmt_allegro_control.COMMAND_* (src/shell/lcm_command.h, header-only): the
  # generated headers and lcm_coretypes.h, not liblcm
  add_dependencies(allegro_core_py allegro_lcm_gen)
  target_link_libraries(allegro_core_py PRIVATE lcm-coretypes)
  target_include_directories(allegro_core_py PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src/shell")
  target_include_directories(allegro_core_py SYSTEM PRIVATE "${ALLEGRO_LCM_GEN_DIR}")
  set_target_properties(allegro_core_py PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/python")
else()
  message(STATUS "allegro_core_py: pybind11 (pybind11-dev) or Python headers not found; Python bindings skipped")
endif()
