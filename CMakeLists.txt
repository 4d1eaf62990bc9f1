cmake_minimum_required(VERSION 3.18)
project(pronghorn LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
option(PRONGHORN_BUILD_TESTS "Build the GoogleTest suite of the core" OFF)
# -march=native changes Eigen's alignment and crashes against the PyPI Pinocchio binaries
# (measured: segfault on the first tick); keep it off unless Pinocchio is built the same way.
option(PRONGHORN_NATIVE "Compile with -march=native" OFF)

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)

# Pinocchio and proxsuite come from their PyPI wheels (cmeel prefix).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
find_package(pinocchio REQUIRED)
find_package(proxsuite REQUIRED)

# The core: one source per header of cpp/include/pronghorn. Only robot_model.cpp includes
# Pinocchio and only contact_qp.cpp proxsuite; the others are Eigen only (controller.cpp: the
# tick; projection.cpp, impedance.cpp: its maths; types.cpp: status messages; ekf.cpp; the
# planner's per-tick path in locomotion.cpp; the safety layer's torque guard in torque_guard.cpp).
add_library(
  pronghorn_core STATIC
  cpp/src/types.cpp
  cpp/src/robot_model.cpp
  cpp/src/projection.cpp
  cpp/src/impedance.cpp
  cpp/src/controller.cpp
  cpp/src/contact_qp.cpp
  cpp/src/ekf.cpp
  cpp/src/locomotion.cpp
  cpp/src/torque_guard.cpp)
target_include_directories(pronghorn_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/cpp/include)
target_link_libraries(pronghorn_core PUBLIC pinocchio::pinocchio_default pinocchio::pinocchio_parsers
                                            proxsuite::proxsuite)
target_compile_options(pronghorn_core PRIVATE -Wall -Wextra)
if(PRONGHORN_NATIVE)
  target_compile_options(pronghorn_core PUBLIC -march=native)
endif()

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)
nanobind_add_module(_core STABLE_ABI NB_STATIC cpp/bindings/core.cpp)
target_link_libraries(_core PRIVATE pronghorn_core)
# The package sits beside cmeel.prefix in site-packages.
set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
install(TARGETS _core LIBRARY DESTINATION pronghorn)

if(PRONGHORN_BUILD_TESTS)
  find_package(GTest REQUIRED)
  add_executable(pronghorn_tests cpp/tests/test_core.cpp)
  target_link_libraries(pronghorn_tests PRIVATE pronghorn_core GTest::gtest GTest::gtest_main)
  set_target_properties(pronghorn_tests PROPERTIES BUILD_RPATH "${CMEEL_PREFIX}/lib")
endif()
