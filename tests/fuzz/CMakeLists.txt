# tests/fuzz - libFuzzer targets (issue #12), built with -DBPC_FUZZ=ON and clang (scripts/fuzz.sh does both):
#   fuzz_npz         .npz / .npy reader           fuzz_bvh   BVH reader + conversion to features
#   fuzz_edit        edit grammar + apply_edits   fuzz_model_json   model directory loader (model.json)
# Each runs with ASan + UBSan. Seed corpora: tests/fuzz/make_corpus.sh (from the repo's own small files).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "BPC_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang")
endif()
set(BPC_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
foreach(t npz bvh edit model_json)
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  # the header-only parsers need no compiled library; the model loader is src/pipeline.cpp, reached through
  # bpc_cxx (the C++ API: bpc itself carries only the C API's include path)
  target_link_libraries(fuzz_${t} PRIVATE $<IF:$<STREQUAL:${t},model_json>,bpc_cxx,bpc_headers>)
  target_compile_options(fuzz_${t} PRIVATE ${BPC_FUZZ_FLAGS})
  target_link_options(fuzz_${t} PRIVATE ${BPC_FUZZ_FLAGS})
  target_compile_definitions(fuzz_${t} PRIVATE BPC_DATA_DIR="${BPC_DATA_DIR}")
endforeach()
