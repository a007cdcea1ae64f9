# Examples build against the in-tree target and run as tests, so they cannot rot.
add_executable(01_track_circle 01_track_circle.cpp)
target_link_libraries(01_track_circle PRIVATE rrnn::rrnn)
target_compile_definitions(01_track_circle PRIVATE RRNN_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")
add_test(NAME example_01_track_circle COMMAND 01_track_circle)
