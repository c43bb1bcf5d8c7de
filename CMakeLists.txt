cmake_minimum_required(VERSION 3.18)
project(bpc VERSION 0.1.0 LANGUAGES C CXX)

# bpc as the top-level project (a clone built on its own) or as a subproject (add_subdirectory, FetchContent):
# only the top-level build gets bpc's default build type, tests and benchmarks.
if(CMAKE_CURRENT_SOURCE_DIR STREQUAL CMAKE_SOURCE_DIR)
  set(BPC_TOP_LEVEL ON)
else()
  set(BPC_TOP_LEVEL OFF)
endif()

# ---- options -------------------------------------------------------------------------------------------
option(BPC_NATIVE "Compile bpc's own code with -march=native (never passed to consumers)" ON)
option(BPC_BUILD_TESTS "Build the GoogleTest binaries and register the ctests" ${BPC_TOP_LEVEL})
option(BPC_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ${BPC_TOP_LEVEL})
option(BPC_BUILD_TOOLS "Build the bpc command-line program (tools/cli)" ${BPC_TOP_LEVEL})
option(BPC_BUILD_EXAMPLES "Build the C example programs (examples/)" ${BPC_TOP_LEVEL})
option(BPC_INSTALL "Generate install rules (library, headers, CMake and pkg-config files, CLI, model)" ${BPC_TOP_LEVEL})
option(BUILD_SHARED_LIBS "Build libbpc as a shared library (exports the C API only)" OFF)
option(BPC_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; everything with ASan + UBSan; scripts/fuzz.sh)" OFF)

if(BPC_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
if(BPC_TOP_LEVEL)
  set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
endif()

include(GNUInstallDirs)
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

# ---- the header-only C++ modules (include/bpc/**.hpp): bpc::headers -------------------------------------
# What a C++ translation unit that includes bpc's C++ headers needs: C++17, Eigen, GLM, nlohmann-json, zlib,
# OpenMP and EIGEN_STACK_ALLOCATION_LIMIT. Installed and exported as bpc::headers; C API users never need it.
add_library(bpc_headers INTERFACE)
set_target_properties(bpc_headers PROPERTIES EXPORT_NAME headers)
target_include_directories(bpc_headers INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(bpc_headers INTERFACE Eigen3::Eigen glm::glm nlohmann_json::nlohmann_json ZLIB::ZLIB
  OpenMP::OpenMP_CXX)
target_compile_features(bpc_headers INTERFACE cxx_std_17)
# Eigen puts GEMM packing buffers on the stack up to this size (default 128 KiB, else malloc per product):
# 4 MiB keeps single-threaded paper-size products allocation-free (the no-allocation-after-first-call
# promise). Must be the same in every TU that instantiates bpc's Eigen code (the library's and those of a C++
# consumer of the headers or of the static library's C++ API), hence on bpc::headers, not on bpc::bpc.
target_compile_definitions(bpc_headers INTERFACE EIGEN_STACK_ALLOCATION_LIMIT=4194304)
add_library(bpc::headers ALIAS bpc_headers)

# Build options of bpc's own targets only (library, CLI, tests, benchmarks); never exported or installed.
add_library(bpc_native INTERFACE)
if(BPC_NATIVE)
  target_compile_options(bpc_native INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-march=native>)
endif()
add_library(bpc_warnings INTERFACE)
target_compile_options(bpc_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-unknown-pragmas
  # gcc 12 false positives from AVX-512 intrinsics inlined through Eigen:
  $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>)

# ---- the library: bpc::bpc (src/*.cpp) -------------------------------------------------------------------
# One set of objects (position-independent, hidden visibility: only BPC_API symbols are exported) makes
#   bpc       libbpc.a or libbpc.so.0 (BUILD_SHARED_LIBS), installed and exported as bpc::bpc. Its interface
#             is the include directory and, for the static archive, the link-only OpenMP and zlib: no compile
#             options, no definitions (a C or C API user gets nothing else).
#   bpc_cxx   what bpc's own C++ programs (CLI, tests, benchmarks) link: the library with its C++ API (a static
#             archive of the same objects when bpc is shared) + bpc::headers + the native options.
file(GLOB BPC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# BPC_PREBUILT_OBJECTS: the objects of src/*.cpp compiled by another build of the same sources with the same
# compiler, options and install directories (the packaging_other_flavour ctest builds the other library flavour
# from the objects of the build under test, so it compiles nothing). The objects of a static and a shared
# libbpc are the same (position-independent, hidden visibility) except on Windows (BPC_SHARED: dllexport).
set(BPC_PREBUILT_OBJECTS "" CACHE STRING "Prebuilt objects of src/*.cpp (';'-list) instead of compiling them (tests)")
if(BPC_PREBUILT_OBJECTS)
  if(WIN32)
    message(FATAL_ERROR "bpc: BPC_PREBUILT_OBJECTS is not supported on Windows (the flavours' objects differ)")
  endif()
  add_library(bpc_objects OBJECT IMPORTED)
  set_property(TARGET bpc_objects PROPERTY IMPORTED_OBJECTS ${BPC_PREBUILT_OBJECTS})
  # An empty C++ source of the library itself: without one, CMake does not know that libbpc is C++ and the
  # exported static bpc::bpc lacks IMPORTED_LINK_INTERFACE_LANGUAGES CXX (a C consumer then links without the
  # C++ runtime).
  set(BPC_PREBUILT_SOURCE ${PROJECT_BINARY_DIR}/bpc_prebuilt.cpp)
  if(NOT EXISTS ${BPC_PREBUILT_SOURCE})
    file(WRITE ${BPC_PREBUILT_SOURCE} "// libbpc from BPC_PREBUILT_OBJECTS (CMakeLists.txt): no code of its own\n")
  endif()
else()
  set(BPC_PREBUILT_SOURCE "")
  add_library(bpc_objects OBJECT ${BPC_SOURCES})
  set_target_properties(bpc_objects PROPERTIES POSITION_INDEPENDENT_CODE ON
    C_VISIBILITY_PRESET hidden CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  target_link_libraries(bpc_objects PRIVATE bpc_headers bpc_native bpc_warnings)
  target_include_directories(bpc_objects PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_compile_definitions(bpc_objects PRIVATE BPC_BUILDING_LIBRARY $<$<BOOL:${BUILD_SHARED_LIBS}>:BPC_SHARED>)
endif()
# The allocator hook of a shared libbpc (bpc_set_allocator): src/shared/alloc_wrap.cpp, and the linker binds the
# malloc / calloc / realloc / free calls of bpc's objects to it (--wrap; GNU ld, gold and lld on ELF systems).
# The static libbpc.a has neither (its allocations are the program's own; bpc_set_allocator: unsupported).
if(CMAKE_SYSTEM_NAME MATCHES "Linux|BSD|GNU")
  set(BPC_ELF_SHARED ON)
  add_library(bpc_alloc_wrap OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/shared/alloc_wrap.cpp)
  set_target_properties(bpc_alloc_wrap PROPERTIES POSITION_INDEPENDENT_CODE ON CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  target_include_directories(bpc_alloc_wrap PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_compile_features(bpc_alloc_wrap PRIVATE cxx_std_17)
  target_link_libraries(bpc_alloc_wrap PRIVATE bpc_warnings)
  set(BPC_SHARED_OBJECTS $<TARGET_OBJECTS:bpc_objects> $<TARGET_OBJECTS:bpc_alloc_wrap>)
else()
  set(BPC_ELF_SHARED OFF)
  set(BPC_SHARED_OBJECTS $<TARGET_OBJECTS:bpc_objects>)
endif()
# The link options of a shared libbpc: export bpc_* only (the template instantiations of namespace std keep
# default visibility otherwise), no undefined symbols, and the allocator hook's --wrap.
function(bpc_shared_link_options target)
  if(BPC_ELF_SHARED)
    target_link_options(${target} PRIVATE "LINKER:--version-script=${PROJECT_SOURCE_DIR}/cmake/bpc.map"
      "LINKER:--exclude-libs,ALL" "LINKER:--no-undefined"
      "LINKER:--wrap=malloc,--wrap=free,--wrap=calloc,--wrap=realloc")
    set_property(TARGET ${target} APPEND PROPERTY LINK_DEPENDS ${PROJECT_SOURCE_DIR}/cmake/bpc.map)
  endif()
endfunction()
# bpc::default_model_dirs(): the installed model relative to the installed library and programs.
file(RELATIVE_PATH _bpc_rel_lib ${CMAKE_INSTALL_FULL_LIBDIR} ${CMAKE_INSTALL_FULL_DATADIR}/bpc/model)
file(RELATIVE_PATH _bpc_rel_bin ${CMAKE_INSTALL_FULL_BINDIR} ${CMAKE_INSTALL_FULL_DATADIR}/bpc/model)
set_property(SOURCE ${PROJECT_SOURCE_DIR}/src/pipeline.cpp APPEND PROPERTY COMPILE_DEFINITIONS
  BPC_MODEL_REL_FROM_LIB="${_bpc_rel_lib}" BPC_MODEL_REL_FROM_BIN="${_bpc_rel_bin}")

if(BUILD_SHARED_LIBS)
  add_library(bpc ${BPC_SHARED_OBJECTS} ${BPC_PREBUILT_SOURCE})
else()
  add_library(bpc $<TARGET_OBJECTS:bpc_objects> ${BPC_PREBUILT_SOURCE})
endif()
target_include_directories(bpc PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(bpc PRIVATE ZLIB::ZLIB OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})
set_target_properties(bpc PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
  LINKER_LANGUAGE CXX EXPORT_NAME bpc)
if(BUILD_SHARED_LIBS)
  bpc_shared_link_options(bpc)
  # A consumer's BPC_API means "import from the shared library" (bpc.h; matters on Windows).
  target_compile_definitions(bpc INTERFACE BPC_SHARED)
  # The shared library hides the C++ API: bpc's C++ programs link the same objects as a static archive.
  add_library(bpc_cxx STATIC $<TARGET_OBJECTS:bpc_objects>)
  set_target_properties(bpc_cxx PROPERTIES LINKER_LANGUAGE CXX)  # (no sources of its own with BPC_PREBUILT_OBJECTS)
  if(NOT BPC_BUILD_TOOLS AND NOT BPC_BUILD_TESTS AND NOT BPC_BUILD_BENCHMARKS)
    set_target_properties(bpc_cxx PROPERTIES EXCLUDE_FROM_ALL ON)  # nothing of bpc's own links it
  endif()
  target_link_libraries(bpc_cxx PUBLIC bpc_headers bpc_native ${CMAKE_DL_LIBS})
else()
  add_library(bpc_cxx INTERFACE)
  target_link_libraries(bpc_cxx INTERFACE bpc bpc_headers bpc_native)
endif()
add_library(bpc::bpc ALIAS bpc)
# The shared flavour a build's tests check (BPC_SHARED_TARGET): the library itself, or in a static build the same
# objects linked as build/shared/libbpc.so (tests only, never installed): the export check (nm -D) and the
# allocator hook's C test run on it whichever flavour is built.
if(BUILD_SHARED_LIBS)
  set(BPC_SHARED_TARGET bpc)
elseif(BPC_BUILD_TESTS AND BPC_ELF_SHARED)
  add_library(bpc_test_shared SHARED ${BPC_SHARED_OBJECTS})
  target_include_directories(bpc_test_shared PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(bpc_test_shared PRIVATE ZLIB::ZLIB OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})
  target_compile_definitions(bpc_test_shared INTERFACE BPC_SHARED)
  set_target_properties(bpc_test_shared PROPERTIES OUTPUT_NAME bpc VERSION ${PROJECT_VERSION}
    SOVERSION ${PROJECT_VERSION_MAJOR} LINKER_LANGUAGE CXX LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/shared)
  bpc_shared_link_options(bpc_test_shared)
  set(BPC_SHARED_TARGET bpc_test_shared)
else()
  set(BPC_SHARED_TARGET "")
endif()

# The bpc command-line program (tools/cli).
if(BPC_BUILD_TOOLS)
  add_subdirectory(tools/cli)
endif()

# ---- tests and benchmarks ---------------------------------------------------------------------------------
set(BPC_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data CACHE PATH "Data directory the tests read (golden files)")
if(BPC_BUILD_TESTS)
  if(NOT BPC_BUILD_TOOLS)
    message(FATAL_ERROR "bpc: BPC_BUILD_TESTS=ON needs BPC_BUILD_TOOLS=ON (the CLI tests run the bpc program)")
  endif()
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(BPC_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()
if(BPC_BUILD_EXAMPLES OR BPC_BUILD_TESTS)
  add_subdirectory(examples)  # C examples of the C API (examples/generate_edit.c, also a ctest)
endif()

if(BPC_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# ---- install and export (docs/install.md) -----------------------------------------------------------------
if(BPC_INSTALL)
  include(cmake/install.cmake)
endif()
