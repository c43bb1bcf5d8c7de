# examples/consumer_cpp - a C++ program built against an INSTALLED bpc (not part of bpc's own build):
#
#   cmake -S examples/consumer_cpp -B build-consumer-cpp -DCMAKE_PREFIX_PATH=/path/to/prefix
#   cmake --build build-consumer-cpp && ./build-consumer-cpp/consumer_cpp [MODEL_DIR] [OUT.gltf]
#
# It uses the C API from C++ (works with the shared and the static library) and a header-only C++ module
# (bpc/skeleton/skeleton.hpp) through bpc::headers, which carries the C++ requirements (C++17, Eigen, GLM,
# nlohmann-json, OpenMP, EIGEN_STACK_ALLOCATION_LIMIT) - bpc::bpc alone passes none of them.
cmake_minimum_required(VERSION 3.18)
project(consumer_cpp LANGUAGES CXX)

find_package(bpc 0.1 CONFIG REQUIRED)

add_executable(consumer_cpp main.cpp)
target_link_libraries(consumer_cpp PRIVATE bpc::bpc bpc::headers)
target_compile_options(consumer_cpp PRIVATE -Wall -Wextra -pedantic -Werror)
