find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
file(GLOB RRNN_BINDING_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
pybind11_add_module(_core MODULE ${RRNN_BINDING_SOURCES})
target_link_libraries(_core PRIVATE rrnn::rrnn)
target_compile_definitions(_core PRIVATE RRNN_VERSION="${PROJECT_VERSION}")
# Only the module and the robot models go into the wheel; the C++ SDK is installed by the plain
# CMake install (component "sdk" below is the default component).
install(TARGETS _core LIBRARY DESTINATION rrnn COMPONENT python)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/urdf/ DESTINATION rrnn/urdf COMPONENT python)
