# A downstream controller that embeds rrnn through its installed CMake package: find_package and
# one target_link_libraries line, nothing else (the package gives C++17 and RRNN_URDF_DIR).
cmake_minimum_required(VERSION 3.20)
project(rrnn_embed_example LANGUAGES CXX)
find_package(rrnn REQUIRED)
add_executable(embed_tip_pose main.cpp)
target_link_libraries(embed_tip_pose PRIVATE rrnn::rrnn)
