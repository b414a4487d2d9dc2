cmake_minimum_required(VERSION 3.16)
project(silhouette_core VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Threads REQUIRED)

add_library(silhouette_core SHARED
  src/c_api.cpp
  src/distance_bound.cpp
  src/environment.cpp
  src/dual_bvh.cpp
  src/integrator.cpp
  src/isoline_filter.cpp
  src/lights.cpp
  src/isolines.cpp
  src/mesh.cpp
  src/ray_bvh.cpp
  src/scene.cpp
  src/sh_basis.cpp
  src/sh_environment.cpp
  src/sh_isolines.cpp
  src/sh_lamps.cpp
  src/sh_rotation.cpp
  src/surface_point.cpp
  src/thread_pool.cpp
  src/unresolved_arrays.cpp
)
target_include_directories(silhouette_core PUBLIC include PRIVATE src)
target_compile_definitions(silhouette_core PRIVATE SB_VERSION_STRING="${PROJECT_VERSION}")
target_link_libraries(silhouette_core PRIVATE Threads::Threads)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # No -ffast-math: the predicates and the closed forms rely on IEEE semantics.
  target_compile_options(silhouette_core PRIVATE -Wall -Wextra -Wno-unused-parameter -fno-math-errno -ffp-contract=off)
  # The filter's selects must vectorise; it raises no floating-point traps a caller could see, and
  # the flag changes no result.
  set_source_files_properties(src/isoline_filter.cpp src/unresolved_arrays.cpp PROPERTIES COMPILE_OPTIONS
                              "-fno-trapping-math")
  if(NOT APPLE)
    # Keep the C++ runtime inside the library so it loads in any Blender/Python process.
    target_link_options(silhouette_core PRIVATE -static-libstdc++ -static-libgcc)
  endif()
endif()

# Developer benchmark (not installed): see native/bench/core_bench.cpp.
add_executable(core_bench EXCLUDE_FROM_ALL bench/core_bench.cpp)
target_link_libraries(core_bench PRIVATE silhouette_core)

# Unit tests of the bounded-distance geometry (not installed): run by tests/test_native_units.py.
add_executable(distance_bound_test EXCLUDE_FROM_ALL src/distance_bound_test.cpp src/distance_bound.cpp
  src/ray_bvh.cpp src/isolines.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(distance_bound_test PRIVATE -Wall -Wextra -ffp-contract=off)
endif()

# Unit tests of the single-precision candidate tests (not installed): run by tests/test_native_units.py.
add_executable(unresolved_arrays_test EXCLUDE_FROM_ALL src/unresolved_arrays_test.cpp src/unresolved_arrays.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(unresolved_arrays_test PRIVATE -Wall -Wextra -ffp-contract=off)
endif()

# Unit tests of the SH basis, its meridian integrals and rotations (not installed): run by
# tests/test_native_units.py.
add_executable(sh_basis_test EXCLUDE_FROM_ALL src/sh_basis_test.cpp src/sh_basis.cpp src/sh_rotation.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(sh_basis_test PRIVATE -Wall -Wextra -ffp-contract=off)
endif()

# The C ABI structs' sizes and offsets as JSON (not installed): checked against the Python binding's
# ctypes mirrors by tests/test_abi_layout.py.
add_executable(c_abi_layout EXCLUDE_FROM_ALL src/c_abi_layout.cpp)
target_include_directories(c_abi_layout PRIVATE include)
