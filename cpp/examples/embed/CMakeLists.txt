# A downstream controller that embeds rrnn through its installed CMake package.
cmake_minimum_required(VERSION 3.20)
project(rrnn_embed_example LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(rrnn REQUIRED)
add_executable(embed_tip_pose main.cpp)
target_link_libraries(embed_tip_pose PRIVATE rrnn::rrnn)
target_compile_definitions(embed_tip_pose PRIVATE RRNN_URDF_DIR="${rrnn_URDF_DIR}")
