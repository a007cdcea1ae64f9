# Examples build against the in-tree target and run as tests, so they cannot rot.
add_executable(01_track_circle 01_track_circle.cpp)
target_link_libraries(01_track_circle PRIVATE rrnn::rrnn)
target_compile_definitions(01_track_circle PRIVATE RRNN_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")
add_test(NAME example_01_track_circle COMMAND 01_track_circle)

# The README's C++ snippet with exactly the README's CMake lines, as a downstream project built
# against this build installed to a scratch prefix (readme_downstream.cmake).
add_test(NAME readme_cpp_downstream
  COMMAND ${CMAKE_COMMAND} "-DRRNN_BUILD_DIR=${PROJECT_BINARY_DIR}"
    "-DRRNN_README=${PROJECT_SOURCE_DIR}/README.md"
    "-DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/readme_downstream" "-DGENERATOR=${CMAKE_GENERATOR}"
    "-DCXX=${CMAKE_CXX_COMPILER}" -P "${CMAKE_CURRENT_SOURCE_DIR}/readme_downstream.cmake")
set_tests_properties(readme_cpp_downstream PROPERTIES TIMEOUT 900)
