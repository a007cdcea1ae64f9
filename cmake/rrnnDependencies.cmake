# Shared by the build and by the installed rrnnConfig.cmake, so a downstream project resolves the
# same imported targets the library was built against.
include(CMakeFindDependencyMacro)
find_dependency(Eigen3 3.3 NO_MODULE)
find_dependency(urdfdom)
find_dependency(orocos_kdl)

# Debian's orocos_kdl config exports only a bare library name and include dirs; give it a target so
# consumers link it like everything else.
if(NOT TARGET rrnn::orocos_kdl)
  find_library(RRNN_OROCOS_KDL_LIBRARY NAMES ${orocos_kdl_LIBRARIES} orocos-kdl
               HINTS ${orocos_kdl_LIBRARY_DIRS})
  if(NOT RRNN_OROCOS_KDL_LIBRARY)
    message(FATAL_ERROR "rrnn: Orocos KDL library not found (apt-get install liborocos-kdl-dev)")
  endif()
  add_library(rrnn::orocos_kdl UNKNOWN IMPORTED)
  set_target_properties(rrnn::orocos_kdl PROPERTIES
    IMPORTED_LOCATION "${RRNN_OROCOS_KDL_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${orocos_kdl_INCLUDE_DIRS}"
    INTERFACE_LINK_LIBRARIES Eigen3::Eigen)
endif()

# KDL's JntArray, Jacobian and solvers hold dynamic Eigen matrices that the prebuilt library
# allocates and reads itself, compiled for baseline x86-64 (16-byte Eigen alignment). Code built
# with -mavx… would assume 32/64-byte aligned heap blocks: aligned loads on KDL's buffers segfault,
# and Eigen's aligned free of KDL's malloc'ed blocks corrupts the heap. Pinning the alignment keeps
# every target that sees KDL's headers (rrnn, its tests, its users) on KDL's Eigen ABI; AVX code
# still runs, with unaligned loads.
set_property(TARGET rrnn::orocos_kdl PROPERTY INTERFACE_COMPILE_DEFINITIONS EIGEN_MAX_ALIGN_BYTES=16)
