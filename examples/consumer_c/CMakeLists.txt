# examples/consumer_c - a C program built against an INSTALLED bpc (not part of bpc's own build):
#
#   cmake -S examples/consumer_c -B build-consumer -DCMAKE_PREFIX_PATH=/path/to/prefix
#   cmake --build build-consumer && ./build-consumer/consumer_c [MODEL_DIR] [OUT_PREFIX]
#
# A shared bpc (BUILD_SHARED_LIBS=ON) links from plain C. The static libbpc.a is C++ inside, so it needs the
# C++ linker and runtime: configure with -DCONSUMER_STATIC_BPC=ON (enables CXX; bpcConfig.cmake says so too).
cmake_minimum_required(VERSION 3.18)
project(consumer_c LANGUAGES C)
option(CONSUMER_STATIC_BPC "bpc is the static libbpc.a: enable the C++ language it links with" OFF)
if(CONSUMER_STATIC_BPC)
  enable_language(CXX)
endif()

find_package(bpc 0.1 CONFIG REQUIRED)

add_executable(consumer_c main.c)
target_link_libraries(consumer_c PRIVATE bpc::bpc)
set_target_properties(consumer_c PROPERTIES C_STANDARD 90 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(consumer_c PRIVATE -Wall -Wextra -pedantic -Werror)
