# The `bpc` command-line program (build/bpc). The library target is already called `bpc`, hence bpc_cli.
add_executable(bpc_cli bpc_main.cpp batch.cpp response.cpp)
target_link_libraries(bpc_cli PRIVATE bpc_cxx bpc_warnings)
set_target_properties(bpc_cli PROPERTIES OUTPUT_NAME bpc RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
# The default model when neither --model nor $BPC_MODEL_DIR / $BPC_MODEL is given: bpc::default_model_dir()
# (PREFIX/share/bpc/model next to the installed program), then this source tree's data/model (the build tree).
target_compile_definitions(bpc_cli PRIVATE BPC_DEFAULT_MODEL_DIR="${PROJECT_SOURCE_DIR}/data/model")
