# tests/test_response.cmake - `bpc response` (tools/cli/response.cpp), two uses in one file:
#
# 1. include()d from tests/CMakeLists.txt (after test_cli.cmake, whose bpc_cli_test it uses): adds
#      cli_response          the tiny test model: the table is printed, the JSON is written and valid (every
#                            part with its extractor and model-free measures; the edited part flagged)
#      cli_response_shipped  the same on the shipped data/model (default 120 frames), when it exists
#      cli_response_help / _unknown_part / _no_edit / _bad_frames   usage and errors (exit status, message)
# 2. run as a script (cmake -DCLI=... -DMODEL=... -DJSON=... [-DFRAMES=n] -P test_response.cmake): one run
#    of `bpc response` on the wave with right_arm.A*=1.5 and the JSON checks.
if(CMAKE_SCRIPT_MODE_FILE)
  set(frames_args "")
  if(DEFINED FRAMES)
    set(frames_args --frames ${FRAMES})
  endif()
  file(REMOVE "${JSON}")
  execute_process(COMMAND "${CLI}" response --model "${MODEL}" --text "a person waves with the right hand"
                  ${frames_args} --seed 3 --edit right_arm.A*=1.5 --json "${JSON}"
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message("$ bpc response ...\n--- exit ${rc}\n--- stdout\n${out}--- stderr\n${err}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "expected exit status 0, got ${rc}")
  endif()
  foreach(re "extractor \\(closed loop\\)" "model-free" "right_up +yes +\\| +1\\.50 " "trunk +\\| +1\\.00 "
             "edit right_arm\\.A\\*=1\\.5: right_up A x" "locality: the non-edited parts moved at most")
    if(NOT out MATCHES "${re}")
      message(FATAL_ERROR "stdout does not match '${re}'")
    endif()
  endforeach()
  if(NOT EXISTS "${JSON}")
    message(FATAL_ERROR "${JSON} not written")
  endif()
  file(READ "${JSON}" j)
  string(JSON edited_part ERROR_VARIABLE e GET "${j}" edited_parts 0)
  if(e OR NOT edited_part STREQUAL "right_up")
    message(FATAL_ERROR "edited_parts[0] is '${edited_part}' (${e}), expected right_up")
  endif()
  foreach(part left_up right_up left_low right_low trunk)
    foreach(path "extractor;A;commanded_ratio" "extractor;A;realized_ratio" "extractor;advance_rate;realized_ratio"
                 "extractor;S;realized_shift" "model_free;amplitude;ratio" "model_free;frequency;ratio"
                 "model_free;lag_cycles" "model_free;change_m" "model_free;locality")
      string(JSON type ERROR_VARIABLE e TYPE "${j}" parts ${part} ${path})
      if(e OR NOT (type STREQUAL "NUMBER" OR type STREQUAL "NULL"))
        message(FATAL_ERROR "parts.${part}.${path}: ${type} ${e}")
      endif()
    endforeach()
  endforeach()
  string(JSON cmd GET "${j}" parts right_up extractor A commanded_ratio)
  if(cmd LESS 1.499 OR cmd GREATER 1.501)
    message(FATAL_ERROR "right_up commanded A ratio ${cmd}, expected 1.5")
  endif()
  string(JSON loc TYPE "${j}" parts right_up model_free locality)
  if(NOT loc STREQUAL "NULL")
    message(FATAL_ERROR "the edited part's locality must be null, is ${loc}")
  endif()
else()
  set(_m ${BPC_DATA_DIR}/test_model)
  set(_o ${CMAKE_CURRENT_BINARY_DIR}/cli_out)
  set(_t "a person waves with the right hand")
  add_test(NAME cli_response COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli> -DMODEL=${_m} -DFRAMES=40
    -DJSON=${_o}/response.json -P ${CMAKE_CURRENT_SOURCE_DIR}/test_response.cmake)
  set_tests_properties(cli_response PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
  if(EXISTS ${CMAKE_SOURCE_DIR}/data/model/model.json)
    add_test(NAME cli_response_shipped COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli>
      -DMODEL=${CMAKE_SOURCE_DIR}/data/model -DJSON=${_o}/response_shipped.json
      -P ${CMAKE_CURRENT_SOURCE_DIR}/test_response.cmake)
    set_tests_properties(cli_response_shipped PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
  endif()
  bpc_cli_test(response_help 0 "usage: bpc response.*--frames N +frames to generate \\(default 120\\)"
    "response|--help")
  bpc_cli_test(response_unknown_part 1 "bpc: error: edit 'tail\\.A\\*=2': unknown body part 'tail' \\(known: "
    "response|--model|${_m}|--text|${_t}|--frames|20|--edit|tail.A*=2")
  bpc_cli_test(response_no_edit 2 "response needs at least one --edit" "response|--model|${_m}|--text|${_t}")
  bpc_cli_test(response_bad_frames 2 "bad number for --frames: 'x'"
    "response|--text|${_t}|--edit|right_arm.A*=1.5|--frames|x")
  bpc_cli_test(response_too_short 1 "need at least 4"
    "response|--model|${_m}|--text|${_t}|--frames|3|--edit|right_arm.A*=1.5")
endif()
