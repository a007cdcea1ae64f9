# The one place the project's version is stated: pyproject.toml reads it from here by regex,
# the C++ library gets it as RRNN_VERSION, and Python re-exports it from the compiled module.
cmake_minimum_required(VERSION 3.20)
project(rrnn VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BUILD_TESTING "Build the GoogleTest suite (ctest)" OFF)
option(RRNN_BUILD_PYTHON "Build the pybind11 module rrnn._core" OFF)
option(RRNN_BUILD_BENCHMARKS "Build the Google Benchmark programs" OFF)

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

add_subdirectory(cpp)

if(BUILD_TESTING)
  enable_testing()
  add_subdirectory(tests/cpp)
  add_subdirectory(cpp/examples)
endif()
