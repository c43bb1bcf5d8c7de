# The `bpc` command-line program (build/bpc). The library target is already called `bpc`, hence bpc_cli.
add_executable(bpc_cli bpc_main.cpp batch.cpp response.cpp)
target_link_libraries(bpc_cli PRIVATE bpc bpc_warnings)
set_target_properties(bpc_cli PROPERTIES OUTPUT_NAME bpc RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
# Default model directory when neither --model nor $BPC_MODEL is given.
target_compile_definitions(bpc_cli PRIVATE BPC_DEFAULT_MODEL_DIR="${CMAKE_SOURCE_DIR}/data/model")
