cmake_minimum_required(VERSION 3.18...3.31)
project(biofish_core LANGUAGES CXX)

# The compiled closed-loop core of biofish_pin, over the Pinocchio of the `pin` wheel.
# Built by scikit-build-core (pip install); the Pinocchio, Eigen and Boost headers and the
# Pinocchio libraries come from the cmeel wheels of the build environment.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CMEEL_PREFIX)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")
find_package(nanobind CONFIG REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(Boost REQUIRED)
find_package(pinocchio REQUIRED)

# NOMINSIZE: nanobind defaults to -Os, which makes Pinocchio's algorithms ~6x slower.
# No -march=native: it changes Eigen's alignment and so the layout of Model/Data.
# BIOFISH_NOSTRIP keeps the symbols, for a `perf` profile of the step (build with -g as well)
option(BIOFISH_NOSTRIP "keep the extension's symbols (profiling)" OFF)
if(BIOFISH_NOSTRIP)
  set(BIOFISH_STRIP NOSTRIP)
endif()
nanobind_add_module(_core NOMINSIZE NB_STATIC ${BIOFISH_STRIP} plant.cpp loop.cpp sensing.cpp bindings.cpp)
target_include_directories(_core PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(_core PRIVATE pinocchio::pinocchio_default Eigen3::Eigen)
target_compile_options(_core PRIVATE -O3 -DNDEBUG)
target_compile_definitions(_core PRIVATE PINOCCHIO_WITH_URDFDOM=0)
# the extension sits in site-packages/biofish_pin/, the Pinocchio libraries in
# site-packages/cmeel.prefix/lib/
set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
install(TARGETS _core LIBRARY DESTINATION biofish_pin)
# the robot description ships inside the package (biofish_pin/urdf)
install(DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/../urdf/" DESTINATION biofish_pin/urdf
        FILES_MATCHING PATTERN "*.urdf" PATTERN "*.toml" PATTERN "*.obj")
