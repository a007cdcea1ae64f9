find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB RRNN_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp")
add_executable(rrnn_tests ${RRNN_TEST_SOURCES})
target_link_libraries(rrnn_tests PRIVATE rrnn::rrnn GTest::gtest GTest::gtest_main GTest::gmock)
target_compile_definitions(rrnn_tests PRIVATE
  RRNN_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf"
  RRNN_FIXTURE_DIR="${PROJECT_SOURCE_DIR}/tests/fixtures")
gtest_discover_tests(rrnn_tests DISCOVERY_TIMEOUT 60)
