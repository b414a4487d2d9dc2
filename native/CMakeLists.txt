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
  src/exact_strips.cpp
  src/dual_bvh.cpp
  src/integrator.cpp
  src/lone_search.cpp
  src/margin_walk.cpp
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
  src/simd.cpp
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
  if(MINGW)
    # Windows: the C++ runtime and winpthreads inside the DLL, so it needs nothing beside it but
    # KERNEL32 and msvcrt; no link time in the PE header, so two builds are byte-identical.
    target_link_options(silhouette_core PRIVATE -static -Wl,--no-insert-timestamp)
  elseif(APPLE)
    # macOS: an install name without the build folder in it, so the file does not depend on where
    # it was built (zig, cmake/zig.cmake, links its own libc++ statically).
    set_target_properties(silhouette_core PROPERTIES INSTALL_NAME_DIR "@loader_path" BUILD_WITH_INSTALL_NAME_DIR ON)
  else()
    # ELF: export the sb_* functions only (no runtime or std:: template symbols that could
    # interpose on the host process's own).
    target_link_options(silhouette_core PRIVATE -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/cmake/silhouette_core.map)
    set_target_properties(silhouette_core PROPERTIES LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmake/silhouette_core.map)
    if(NOT SB_ZIG)
      # Keep the C++ runtime inside the library so it loads in any Blender/Python process (zig,
      # cmake/zig.cmake, links its own libc++ statically anyway).
      target_link_options(silhouette_core PRIVATE -static-libstdc++ -static-libgcc)
    endif()
  endif()
endif()
if(WIN32)
  # silhouette_core.dll, the name addon/core.py looks for (MinGW would write libsilhouette_core.dll).
  set_target_properties(silhouette_core PROPERTIES PREFIX "")
endif()

# The executables below run where the library runs (under wine for a Windows build): on MinGW they
# carry their runtime too.
function(sb_test_executable target)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra -ffp-contract=off)
  endif()
  if(MINGW)
    target_link_options(${target} PRIVATE -static -Wl,--no-insert-timestamp)
  endif()
endfunction()

# Developer benchmark (not installed): see native/bench/core_bench.cpp.
add_executable(core_bench EXCLUDE_FROM_ALL bench/core_bench.cpp)
target_link_libraries(core_bench PRIVATE silhouette_core)

# Unit tests of the bounded-distance geometry (not installed): run by tests/test_native_units.py.
add_executable(distance_bound_test EXCLUDE_FROM_ALL src/distance_bound_test.cpp src/distance_bound.cpp
  src/ray_bvh.cpp src/isolines.cpp src/thread_pool.cpp)
sb_test_executable(distance_bound_test)
target_link_libraries(distance_bound_test PRIVATE Threads::Threads)

# Unit tests of the single-precision candidate tests (not installed): run by tests/test_native_units.py.
add_executable(unresolved_arrays_test EXCLUDE_FROM_ALL src/unresolved_arrays_test.cpp src/unresolved_arrays.cpp
  src/simd.cpp)
sb_test_executable(unresolved_arrays_test)

# A C-ABI client that replays integration jobs written by tests/abi_driver_jobs.py (not installed):
# tests/test_platform_builds.py runs it on Linux and, built for Windows, under wine, and compares.
add_executable(abi_driver EXCLUDE_FROM_ALL tests/abi_driver.cpp)
target_link_libraries(abi_driver PRIVATE silhouette_core)
sb_test_executable(abi_driver)

# Unit tests of the SH basis, its meridian integrals and rotations (not installed): run by
# tests/test_native_units.py.
add_executable(sh_basis_test EXCLUDE_FROM_ALL src/sh_basis_test.cpp src/sh_basis.cpp src/sh_rotation.cpp)
sb_test_executable(sh_basis_test)

# The C ABI structs' sizes and offsets as JSON (not installed): checked against the Python binding's
# ctypes mirrors by tests/test_abi_layout.py.
add_executable(c_abi_layout EXCLUDE_FROM_ALL src/c_abi_layout.cpp)
target_include_directories(c_abi_layout PRIVATE include)

# Unit tests of where a lifted shade point stops (not installed): run by tests/test_native_units.py.
add_executable(surface_point_test EXCLUDE_FROM_ALL src/surface_point_test.cpp src/surface_point.cpp src/mesh.cpp
  src/ray_bvh.cpp src/thread_pool.cpp)
sb_test_executable(surface_point_test)
target_link_libraries(surface_point_test PRIVATE Threads::Threads)

# Unit tests of the BVH builder (not installed): run by tests/test_native_units.py.
add_executable(bvh_builder_test EXCLUDE_FROM_ALL src/bvh_builder_test.cpp src/thread_pool.cpp)
sb_test_executable(bvh_builder_test)
target_link_libraries(bvh_builder_test PRIVATE Threads::Threads)
