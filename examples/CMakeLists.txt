# examples/: C programs using the C API (include/bpc/bpc.h).
add_executable(generate_edit generate_edit.c)
target_link_libraries(generate_edit PRIVATE bpc)
# C99, strict; the C++ static library needs the C++ linker.
set_target_properties(generate_edit PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
  LINKER_LANGUAGE CXX)
target_compile_options(generate_edit PRIVATE -Wall -Wextra -pedantic)
target_compile_definitions(generate_edit PRIVATE BPC_EXAMPLE_MODEL_DIR="${PROJECT_SOURCE_DIR}/data/model")
if(BPC_BUILD_TESTS)
  add_test(NAME example_generate_edit
    COMMAND generate_edit ${PROJECT_SOURCE_DIR}/data/test_model ${CMAKE_CURRENT_BINARY_DIR}/generate_edit)
  set_tests_properties(example_generate_edit PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
endif()
