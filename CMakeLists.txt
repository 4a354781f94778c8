cmake_minimum_required(VERSION 3.25)
project(xmap VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

option(XMAP_WERROR "Treat warnings as errors" OFF)
option(XMAP_ASAN "Build with AddressSanitizer" OFF)
option(XMAP_UBSAN "Build with UndefinedBehaviorSanitizer" OFF)
option(XMAP_TSAN "Build with ThreadSanitizer" OFF)
option(XMAP_FUZZ "Build the libFuzzer targets (clang; see scripts/fuzz.sh)" OFF)
option(XMAP_BUILD_TESTS "Build the tests and benchmarks" ON)

# Every target of ours links this for its warnings and sanitizer flags.
add_library(xmap_warnings INTERFACE)
target_compile_options(xmap_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
  -Wcast-align -Woverloaded-virtual
  $<$<BOOL:${XMAP_WERROR}>:-Werror>)
set(xmap_sanitizers "")
if(XMAP_ASAN)
  list(APPEND xmap_sanitizers address)
endif()
if(XMAP_UBSAN)
  list(APPEND xmap_sanitizers undefined)
endif()
if(XMAP_TSAN)
  list(APPEND xmap_sanitizers thread)
endif()
if(XMAP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "XMAP_FUZZ needs clang (libFuzzer): configure with CMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage for libFuzzer in every target of ours; the fuzz targets link libFuzzer's main.
  target_compile_options(xmap_warnings INTERFACE -fsanitize=fuzzer-no-link)
  target_link_options(xmap_warnings INTERFACE -fsanitize=fuzzer-no-link)
endif()
if(xmap_sanitizers)
  list(JOIN xmap_sanitizers "," xmap_san)
  target_compile_options(xmap_warnings INTERFACE -fsanitize=${xmap_san} -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)
  target_link_options(xmap_warnings INTERFACE -fsanitize=${xmap_san})
  # The instrumentation's tables hold about 760,000 pointers that a position-independent
  # executable relocates at every start (0.16 s of each xmap run under ASan and UBSan); a
  # position-dependent one has them resolved by the linker (0.11 s).
  if(XMAP_ASAN OR XMAP_UBSAN)
    target_link_options(xmap_warnings INTERFACE
      $<$<STREQUAL:$<TARGET_PROPERTY:TYPE>,EXECUTABLE>:-no-pie>)
  endif()
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBGIT2 REQUIRED IMPORTED_TARGET libgit2>=1.5)
# Debian's split build of cpp-httplib: the .pc carries the -DCPPHTTPLIB_* flags the shared
# library was built with, which the header must see identically.
pkg_check_modules(CPPHTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib>=0.11)
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(simdjson REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(ZLIB REQUIRED)
find_package(yaml-cpp 0.7 REQUIRED)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc features2d calib3d imgcodecs videoio)

add_subdirectory(libxmap)
add_subdirectory(cli)

if(XMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
