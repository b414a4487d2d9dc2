# Cross-compiles the core with zig (the ziglang package from PyPI): its clang, its libc++ (linked
# statically) and its own libc stubs (glibc of a chosen version, Apple's libSystem), so neither a
# macOS SDK nor an old Linux is needed to build for them.
#   cmake -DCMAKE_TOOLCHAIN_FILE=zig.cmake -DSB_ZIG=/path/to/zig -DSB_ZIG_TARGET=aarch64-macos.11.0
# build.py passes both (tools/platform_builds.py names the target of each platform).
if(NOT SB_ZIG OR NOT SB_ZIG_TARGET)
  message(FATAL_ERROR "zig.cmake needs -DSB_ZIG=<zig executable> and -DSB_ZIG_TARGET=<arch>-<os>[.<version>][-<abi>]")
endif()
string(REGEX MATCH "^([a-z0-9_]+)-([a-z]+)" SB_ZIG_TRIPLE_HEAD "${SB_ZIG_TARGET}")
set(SB_ZIG_ARCH "${CMAKE_MATCH_1}")
if(CMAKE_MATCH_2 STREQUAL "macos")
  set(CMAKE_SYSTEM_NAME Darwin)
elseif(CMAKE_MATCH_2 STREQUAL "linux")
  set(CMAKE_SYSTEM_NAME Linux)
else()
  message(FATAL_ERROR "zig.cmake builds for macos and linux targets, not '${SB_ZIG_TARGET}'")
endif()
set(CMAKE_SYSTEM_PROCESSOR "${SB_ZIG_ARCH}")
# The minimum OS (or glibc) version rides on the target (zig ignores -mmacosx-version-min), and the
# CPU is the architecture's baseline, never the build machine's.
set(CMAKE_CXX_COMPILER "${SB_ZIG}" c++ -target ${SB_ZIG_TARGET} -mcpu=baseline)
# Naming the target to CMake too makes its compiler identification compile only ("-c --target=...",
# CMakeDetermineCXXCompiler.cmake) instead of linking a program first: that link built a Debug
# libc++ for zig's cache that nothing else uses (about two minutes per platform on 2 cores, in every
# fresh checkout: zig's cache entries are tied to the path of the zig that built them). CMake then
# also passes --target= with the same value to every compile and link: the same files, byte for byte.
set(CMAKE_CXX_COMPILER_TARGET "${SB_ZIG_TARGET}")
set(CMAKE_OSX_DEPLOYMENT_TARGET "")
# No debug information in what zig links (its libc++ carries some, with the paths of this
# machine's build folders in it): the files then do not depend on where they were built.
set(CMAKE_SHARED_LINKER_FLAGS_INIT "-Wl,-S")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-Wl,-S")
# CMake's checks at configure time compile without linking: every link with zig builds zig's libc++
# for the flags of that link (a few minutes on 2 cores where zig's cache has none), and a check's
# link (Debug, stripped) would build one that nothing else uses.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
# try_compile runs in its own project: hand the two settings on.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES SB_ZIG SB_ZIG_TARGET)
