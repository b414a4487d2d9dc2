# Cross-compiles the core for 64-bit Windows with Debian's mingw-w64 (apt-get install mingw-w64).
# The -posix variant of the compiler is the one with std::thread (winpthreads, linked statically by
# CMakeLists.txt so the DLL needs nothing beside it but Windows' own KERNEL32 and msvcrt).
set(CMAKE_SYSTEM_NAME Windows)
set(CMAKE_SYSTEM_PROCESSOR AMD64)
set(SB_MINGW_PREFIX x86_64-w64-mingw32)
find_program(CMAKE_CXX_COMPILER NAMES ${SB_MINGW_PREFIX}-g++-posix REQUIRED)
find_program(CMAKE_RC_COMPILER NAMES ${SB_MINGW_PREFIX}-windres)
set(CMAKE_FIND_ROOT_PATH /usr/${SB_MINGW_PREFIX})
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
