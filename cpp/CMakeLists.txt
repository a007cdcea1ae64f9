include(rrnnDependencies)

# One .cpp per concept; globbing keeps parallel work on separate files free of edits here.
file(GLOB RRNN_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(rrnn ${RRNN_SOURCES})
add_library(rrnn::rrnn ALIAS rrnn)
target_include_directories(rrnn PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_compile_definitions(rrnn PRIVATE RRNN_VERSION="${PROJECT_VERSION}")
# The public headers need C++17: a consumer linking rrnn::rrnn gets it without asking.
target_compile_features(rrnn PUBLIC cxx_std_17)
target_link_libraries(rrnn PUBLIC Eigen3::Eigen rrnn::orocos_kdl PRIVATE urdfdom::urdfdom_model)
target_compile_options(rrnn PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
set_target_properties(rrnn PROPERTIES EXPORT_NAME rrnn)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS rrnn EXPORT rrnnTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/rrnn DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(RRNN_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/rrnn)
install(EXPORT rrnnTargets NAMESPACE rrnn:: DESTINATION ${RRNN_CMAKE_DIR})
set(RRNN_INSTALL_URDF_DIR ${CMAKE_INSTALL_DATADIR}/rrnn/urdf)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/rrnnConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/rrnnConfig.cmake INSTALL_DESTINATION ${RRNN_CMAKE_DIR}
  PATH_VARS RRNN_INSTALL_URDF_DIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/rrnnConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/rrnnConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/rrnnConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/rrnnDependencies.cmake
  DESTINATION ${RRNN_CMAKE_DIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/urdf/ DESTINATION ${RRNN_INSTALL_URDF_DIR})

if(RRNN_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()
if(RRNN_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
