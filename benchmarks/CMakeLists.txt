add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE bpc_cxx bpc_warnings benchmark::benchmark)
# The top-level build puts benchmark binaries in build/ (README: ./build/bench_kernels).
set_target_properties(bench_kernels PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_executable(bench_aits bench_aits.cpp)  # AITS of the whole pipeline (docs/performance.md, scripts/bench_aits.sh)
target_link_libraries(bench_aits PRIVATE bpc_cxx bpc_warnings)
# --paper random reads the skeleton from the source tree by default (--skeleton overrides).
target_compile_definitions(bench_aits PRIVATE BPC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(bench_aits PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
add_executable(bench_long bench_long.cpp)  # long motions: time against length (docs/long_motion.md)
target_link_libraries(bench_long PRIVATE bpc_cxx bpc_warnings)
set_target_properties(bench_long PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
