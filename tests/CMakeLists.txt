# One list of test sources per binary; add a new test file to the list of the binary it belongs to.
# Core / format tests are cheap to compile; the nn and model tests include the Eigen-heavy kernels.
include(GoogleTest)

set(BPC_CORE_TEST_SOURCES
  test_npz.cpp
  test_weights.cpp
  test_config.cpp
  test_io.cpp
)
set(BPC_NN_TEST_SOURCES
  test_nn.cpp
  test_transformer.cpp
)

function(bpc_add_test_binary name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE bpc_cxx bpc_warnings GTest::gtest GTest::gtest_main GTest::gmock)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE BPC_DATA_DIR="${BPC_DATA_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
endfunction()

bpc_add_test_binary(bpc_core_tests ${BPC_CORE_TEST_SOURCES})
bpc_add_test_binary(bpc_nn_tests ${BPC_NN_TEST_SOURCES})
bpc_add_test_binary(bpc_pipeline_tests test_phase.cpp test_sampler.cpp test_skeleton.cpp test_response.cpp
  test_render.cpp test_part_edit.cpp)
bpc_add_test_binary(bpc_model_tests test_models.cpp)
bpc_add_test_binary(bpc_thread_tests test_threads.cpp)  # the tsan preset's test (CMakePresets.json)

# Python reference tests (tools/bpc_ref): run when /usr/bin/python3 has torch and numpy
# (scripts/setup.sh --python installs them); the C++ tests never need Python.
set(BPC_PYTHON /usr/bin/python3 CACHE FILEPATH "Python interpreter with torch and numpy for the reference tests")
execute_process(COMMAND ${BPC_PYTHON} -c "import torch, numpy" RESULT_VARIABLE BPC_PY_STATUS OUTPUT_QUIET ERROR_QUIET)
set(BPC_PYTHON_OK OFF)
if(BPC_PY_STATUS EQUAL 0)
  set(BPC_PYTHON_OK ON)
  add_test(NAME python_reference
           COMMAND ${BPC_PYTHON} -m unittest discover -s ${CMAKE_CURRENT_SOURCE_DIR}/python
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_reference PROPERTIES
                       ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR}/tools;OMP_NUM_THREADS=1;OPENBLAS_NUM_THREADS=1")
else()
  message(STATUS "bpc: Python reference tests skipped (${BPC_PYTHON} lacks torch/numpy; scripts/setup.sh --python)")
endif()
include(test_cli.cmake)  # issue #3: bpc_api_tests (test_pipeline.cpp), c_api (test_c_api.c), cli_* (the bpc program)
include(test_authoring.cmake)  # issue 14: word map, long motions, text timelines (shipped model)
include(test_batch.cmake)  # issue #5: bpc batch (cli_batch, cli_batch_usage)
include(test_edit_mode.cmake)  # kinematic edits: generate --edit-mode, batch edit_mode (cli_edit_mode_*, cli_kinematic_round_trip)
include(test_gltf.cmake)  # issue #13: glTF / GLB / metres BVH, the Khronos validator, Blender import
include(test_packaging.cmake)  # issue #13: install + consumers (packaging_install), shared_exports, c_header_strict
include(test_response.cmake)  # issue #10: bpc response (cli_response, cli_response_shipped, cli_response_*)
include(test_render.cmake)  # issue #13: previews (bpc render, phase --plot, generate --preview: cli_render_*, cli_render_images)
