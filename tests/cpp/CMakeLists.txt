find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB RRNN_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
add_executable(rrnn_tests ${RRNN_TEST_SOURCES})
target_link_libraries(rrnn_tests PRIVATE rrnn::rrnn GTest::gtest GTest::gtest_main GTest::gmock)
target_compile_definitions(rrnn_tests PRIVATE
  RRNN_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf"
  RRNN_FIXTURE_DIR="${PROJECT_SOURCE_DIR}/tests/fixtures")
gtest_discover_tests(rrnn_tests DISCOVERY_TIMEOUT 60)

# The README's C++ snippet, extracted at configure time, built as the complete program it is and
# run: it fails the test if it does not compile, if a step reports an error or if the tool point
# ends further off than the snippet itself allows.
set(RRNN_README "${PROJECT_SOURCE_DIR}/README.md")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${RRNN_README}")
file(READ "${RRNN_README}" RRNN_README_TEXT)
string(FIND "${RRNN_README_TEXT}" "```cpp\n" RRNN_SNIPPET_BEGIN)
if(RRNN_SNIPPET_BEGIN EQUAL -1)
  message(FATAL_ERROR "README.md has no ```cpp block to test")
endif()
math(EXPR RRNN_SNIPPET_BEGIN "${RRNN_SNIPPET_BEGIN} + 7")
string(SUBSTRING "${RRNN_README_TEXT}" ${RRNN_SNIPPET_BEGIN} -1 RRNN_SNIPPET)
string(FIND "${RRNN_SNIPPET}" "\n```" RRNN_SNIPPET_END)
string(SUBSTRING "${RRNN_SNIPPET}" 0 ${RRNN_SNIPPET_END} RRNN_SNIPPET)
file(CONFIGURE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/readme_snippet.cpp"
     CONTENT "// Extracted from README.md at configure time: edit the README, not this file.\n${RRNN_SNIPPET}\n"
     @ONLY)
add_executable(readme_snippet "${CMAKE_CURRENT_BINARY_DIR}/readme_snippet.cpp")
target_link_libraries(readme_snippet PRIVATE rrnn::rrnn)
target_compile_definitions(readme_snippet PRIVATE RRNN_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")
add_test(NAME readme_cpp_snippet COMMAND readme_snippet)
