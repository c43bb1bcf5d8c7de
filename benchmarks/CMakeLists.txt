add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE bpc bpc_warnings benchmark::benchmark)
# The top-level build puts benchmark binaries in build/ (README: ./build/bench_kernels).
set_target_properties(bench_kernels PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
