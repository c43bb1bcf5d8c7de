cmake_minimum_required(VERSION 3.18)
project(bpc VERSION 0.1.0 LANGUAGES C CXX)

# ---- options -------------------------------------------------------------------------------------------
option(BPC_NATIVE "Compile with -march=native" ON)
option(BPC_BUILD_TESTS "Build the GoogleTest binaries" ON)
option(BPC_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(BPC_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; everything with ASan + UBSan; scripts/fuzz.sh)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(BPC_FUZZ)  # coverage instrumentation and sanitizers for every target, the library included
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- dependencies (Debian packages, see scripts/setup.sh) ------------------------------------------------
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(glm REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# ---- the library: public headers (include/) + a static library for src/*.cpp when there is any ------------
add_library(bpc_headers INTERFACE)
target_include_directories(bpc_headers INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(bpc_headers INTERFACE Eigen3::Eigen glm::glm nlohmann_json::nlohmann_json ZLIB::ZLIB
  OpenMP::OpenMP_CXX)
target_compile_features(bpc_headers INTERFACE cxx_std_17)
# Eigen puts GEMM packing buffers on the stack up to this size (default 128 KiB, else malloc per product):
# 4 MiB keeps single-threaded paper-size products allocation-free (the no-allocation-after-first-call
# promise). Must be the same in every TU, hence here. Eigen's multi-threaded GEMM still allocates.
target_compile_definitions(bpc_headers INTERFACE EIGEN_STACK_ALLOCATION_LIMIT=4194304)
if(BPC_NATIVE)
  target_compile_options(bpc_headers INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-march=native>)
endif()

# Warnings for bpc's own targets (not applied to consumers of the headers).
add_library(bpc_warnings INTERFACE)
target_compile_options(bpc_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-unknown-pragmas
  # gcc 12 false positives from AVX-512 intrinsics inlined through Eigen:
  $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)

file(GLOB BPC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(BPC_SOURCES)
  add_library(bpc STATIC ${BPC_SOURCES})
  target_link_libraries(bpc PUBLIC bpc_headers PRIVATE bpc_warnings)
  target_include_directories(bpc PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
else()
  add_library(bpc INTERFACE)
  target_link_libraries(bpc INTERFACE bpc_headers)
endif()
add_library(bpc::bpc ALIAS bpc)

# The bpc command-line program (tools/cli) once it has a CMakeLists.txt.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tools/cli/CMakeLists.txt)
  add_subdirectory(tools/cli)
endif()

# ---- tests and benchmarks ---------------------------------------------------------------------------------
set(BPC_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data CACHE PATH "Data directory the tests read (golden files)")
if(BPC_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(BPC_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()
add_subdirectory(examples)  # C examples of the C API (examples/generate_edit.c, also a ctest)
if(BPC_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
