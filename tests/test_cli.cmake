# tests/test_cli.cmake - two uses in one file:
#
# 1. include()d from tests/CMakeLists.txt: adds the API tests of issue #3:
#      bpc_api_tests   (GoogleTest, test_pipeline.cpp: golden end-to-end on data/test_model, threads, bad input)
#      c_api           (test_c_api.c compiled as C99 with -Wall -Wextra -pedantic, linked and run)
#      cli_*           (the bpc program: good and bad input, exit status and message checked)
# 2. run as a script (cmake -DCLI=... -DARGS=a|b|c -DEXPECT_RC=n -DEXPECT_RE=regex -P test_cli.cmake): runs one
#    CLI case. ARGS separates arguments with '|'; %SEMI% in ARGS is a ';' inside an argument.
#    Optional: -DSET_MODEL_ENV=dir (sets $BPC_MODEL),
#    -DUNSET_MODEL_ENV=1, -DCOPY_FROM=src -DCOPY_TO=dst (a scratch input), -DWRITE_BAD_BVH=path (a malformed
#    BVH), -DUNCHANGED=path (the file's SHA-256 must be the same after the run), -DEXISTS=path (must exist),
#    -DCOPY_DIR_FROM=dir -DCOPY_DIR_TO=dir (a scratch copy of a folder, e.g. a model directory).
if(CMAKE_SCRIPT_MODE_FILE)
  string(REPLACE "|" ";" args "${ARGS}")
  string(REPLACE "%SEMI%" "\\;" args "${args}")  # a literal ';' inside an argument (bpc generate --timeline)
  if(DEFINED SET_MODEL_ENV)
    set(ENV{BPC_MODEL} "${SET_MODEL_ENV}")
  endif()
  if(DEFINED UNSET_MODEL_ENV)
    unset(ENV{BPC_MODEL})
  endif()
  if(DEFINED COPY_FROM)
    configure_file("${COPY_FROM}" "${COPY_TO}" COPYONLY)
  endif()
  if(DEFINED COPY_DIR_FROM)
    file(REMOVE_RECURSE "${COPY_DIR_TO}")
    file(COPY "${COPY_DIR_FROM}/" DESTINATION "${COPY_DIR_TO}")
  endif()
  if(DEFINED WRITE_BAD_BVH)
    file(WRITE "${WRITE_BAD_BVH}" "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.05\n0 0 0 0 0 0\n")
  endif()
  if(DEFINED UNCHANGED)
    file(SHA256 "${UNCHANGED}" before)
  endif()
  if(DEFINED EXISTS)
    file(REMOVE "${EXISTS}")
  endif()
  execute_process(COMMAND "${CLI}" ${args} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message("$ bpc ${args}\n--- exit ${rc}\n--- stdout\n${out}--- stderr\n${err}")
  if(NOT "${rc}" STREQUAL "${EXPECT_RC}")
    message(FATAL_ERROR "expected exit status ${EXPECT_RC}, got ${rc}")
  endif()
  if(DEFINED EXPECT_RE AND NOT "${out}${err}" MATCHES "${EXPECT_RE}")
    message(FATAL_ERROR "output does not match '${EXPECT_RE}'")
  endif()
  if(DEFINED UNCHANGED)
    file(SHA256 "${UNCHANGED}" after)
    if(NOT before STREQUAL after)
      message(FATAL_ERROR "the input '${UNCHANGED}' was modified")
    endif()
  endif()
  if(DEFINED EXISTS AND NOT EXISTS "${EXISTS}")
    message(FATAL_ERROR "the output '${EXISTS}' was not written")
  endif()
else()
  # ---- GoogleTest: the pipeline ----
  bpc_add_test_binary(bpc_api_tests test_pipeline.cpp test_shipped.cpp test_part_edits_shipped.cpp)

  # ---- the C API from C ----
  # bpc_add_c99_test(test target source workdir): a C99 test program (-Wall -Wextra -pedantic -Werror) run by ctest
  function(bpc_add_c99_test test target source workdir)
    add_executable(${target} ${source})
    target_link_libraries(${target} PRIVATE bpc)
    set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
      LINKER_LANGUAGE CXX)
    target_compile_options(${target} PRIVATE -Wall -Wextra -pedantic -Werror)
    target_compile_definitions(${target} PRIVATE BPC_DATA_DIR="${BPC_DATA_DIR}")
    add_test(NAME ${test} COMMAND ${target} WORKING_DIRECTORY ${workdir})
    set_tests_properties(${test} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
  endfunction()
  bpc_add_c99_test(c_api bpc_c_api_test test_c_api.c ${CMAKE_CURRENT_BINARY_DIR})

  # ---- the CLI ----
  set(_m ${BPC_DATA_DIR}/test_model)
  set(_ref ${BPC_DATA_DIR}/golden/pipeline_synthetic.bvh)
  set(_o ${CMAKE_CURRENT_BINARY_DIR}/cli_out)
  file(MAKE_DIRECTORY ${_o})
  set(_t "a person waves with the right hand")
  # bpc_cli_test(name rc regex "arg|arg|..." [extra -D definitions...])
  function(bpc_cli_test name rc regex args)
    add_test(NAME cli_${name} COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli> "-DARGS=${args}" -DEXPECT_RC=${rc}
      "-DEXPECT_RE=${regex}" ${ARGN} -P ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.cmake)
    set_tests_properties(cli_${name} PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
  endfunction()
  # good input
  bpc_cli_test(help 0 "usage: bpc <command>" "--help")
  bpc_cli_test(version 0 "bpc 0\\.1\\.0" "--version")
  bpc_cli_test(inspect 0 "denoiser_lcm.*total" "inspect|${_m}")
  bpc_cli_test(inspect_env 0 "bpc-test-tiny" "inspect" -DSET_MODEL_ENV=${_m})
  bpc_cli_test(generate 0 "generated 20 frames \\(lcm"
    "generate|--model|${_m}|--text|${_t}|--frames|20|--seed|7|--out|${_o}/wave.bvh|--json|${_o}/wave.json"
    -DEXISTS=${_o}/wave.bvh)
  bpc_cli_test(generate_ddim 0 "generated 12 frames \\(ddim, 3 steps"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|ddim|--steps|3|--guidance|2.5|--out|${_o}/ddim.bvh")
  bpc_cli_test(generate_flow 0 "generated 12 frames \\(flow, 4 steps"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|flow|--json|${_o}/flow.json" -DEXISTS=${_o}/flow.json)
  bpc_cli_test(generate_flow_late 0 "generated 12 frames \\(flow, 4 steps"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|flow|--late-guidance|6|--late-guidance-t|0.5|--out|${_o}/late.bvh"
    -DEXISTS=${_o}/late.bvh)
  bpc_cli_test(late_guidance_lcm 1 "late guidance is a flow sampler setting \\(sampler lcm\\)"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--late-guidance|6|--out|${_o}/x.bvh")
  bpc_cli_test(late_guidance_t_range 1 "must be in \\[0, 1\\], got 2"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|flow|--late-guidance-t|2|--out|${_o}/x.bvh")
  # autoguidance: refused without a guide backbone (the test model has none) and for LCM (exit 1); 0 is CFG
  bpc_cli_test(autoguidance_no_guide 1 "autoguidance 2: the model has no guide backbone \\(component denoiser_flow_guide\\)"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|flow|--autoguidance|2|--out|${_o}/x.bvh")
  bpc_cli_test(autoguidance_lcm 1 "autoguidance is a flow sampler setting \\(sampler lcm\\)"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--autoguidance|2|--out|${_o}/x.bvh")
  bpc_cli_test(autoguidance_off 0 "generated 12 frames \\(flow, 4 steps"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|flow|--autoguidance|0|--out|${_o}/ag0.bvh"
    -DEXISTS=${_o}/ag0.bvh)
  bpc_cli_test(inpaint_ramp_range 2 "--inpaint-ramp 1001 is out of range \\[0, 1000\\]"
    "generate|--model|${_m}|--text|${_t}|--frames|12|--sampler|flow|--inpaint-ramp|1001|--out|${_o}/x.bvh")
  bpc_cli_test(generate_control 0 "phase control"
    "generate|--model|${_m}|--text|${_t}|--control|${_ref}|--edit|right_arm.A*=1.5|--edit|legs.F*=0.5|--edit|right_arm.S+=0.125|--edit-mode|control|--strength|1|--out|${_o}/edited.bvh"
    -DUNCHANGED=${_ref} -DEXISTS=${_o}/edited.bvh)
  bpc_cli_test(generate_edit_own_phase 0 "generated 16 frames .*phase control"
    "generate|--model|${_m}|--text|${_t}|--frames|16|--edit|right_arm.A*=1.5|--edit-mode|control|--out|${_o}/own.bvh")
  bpc_cli_test(generate_unknown_word 0 "warning: unknown words ignored as <unk>: moonwalks"
    "generate|--model|${_m}|--text|a person moonwalks|--frames|8|--out|${_o}/moon.bvh")
  bpc_cli_test(phase 0 "right_up +0" "phase|${_ref}|--model|${_m}")
  bpc_cli_test(phase_json 0 "\"parameters\".*\"trunk\"" "phase|${_ref}|--json|--model|${_m}")
  # bad input: usage errors exit 2, runtime errors 1
  bpc_cli_test(no_command 2 "no command given" "")
  bpc_cli_test(unknown_command 2 "unknown command 'frobnicate'" "frobnicate")
  bpc_cli_test(unknown_flag 2 "unknown option '--frobnicate'" "generate|--text|${_t}|--frobnicate|--out|x.bvh")
  bpc_cli_test(missing_value 2 "missing value for --frames" "generate|--text|${_t}|--out|x.bvh|--frames")
  bpc_cli_test(bad_number 2 "bad number for --frames: '12x'" "generate|--text|${_t}|--frames|12x|--out|x.bvh")
  bpc_cli_test(bad_seed 2 "bad number for --seed" "generate|--text|${_t}|--seed|-3|--out|x.bvh")
  bpc_cli_test(bad_guidance 2 "bad number for --guidance: 'nan'" "generate|--text|${_t}|--guidance|nan|--out|x.bvh")
  bpc_cli_test(bad_sampler 2 "unknown sampler 'euler'" "generate|--text|${_t}|--sampler|euler|--out|x.bvh")
  bpc_cli_test(no_output 2 "needs --out" "generate|--text|${_t}")
  bpc_cli_test(no_text 2 "needs --text" "generate|--out|x.bvh")
  bpc_cli_test(strength_alone 2 "--strength needs --control" "generate|--text|${_t}|--strength|1|--out|x.bvh")
  bpc_cli_test(frames_zero 1 "n_frames 0 is outside \\[1, 64\\]"
    "generate|--model|${_m}|--text|${_t}|--frames|0|--out|${_o}/x.bvh")
  bpc_cli_test(frames_too_many 1 "n_frames 1000 is outside \\[1, 64\\]"
    "generate|--model|${_m}|--text|${_t}|--frames|1000|--out|${_o}/x.bvh")
  bpc_cli_test(default_frames_too_many 1 "n_frames 120 is outside"
    "generate|--model|${_m}|--text|${_t}|--out|${_o}/x.bvh")
  bpc_cli_test(unknown_part 1 "unknown body part 'tail'"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--edit|tail.A*=2|--out|${_o}/x.bvh")
  bpc_cli_test(bad_edit 1 "A and F are scaled"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--edit|right_arm.A+=2|--out|${_o}/x.bvh")
  bpc_cli_test(edit_b 1 "does not carry B"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--edit|right_arm.B+=0.1|--edit-mode|control|--out|${_o}/x.bvh")
  bpc_cli_test(missing_control 1 "control BVH '/nonexistent/ref.bvh' not found"
    "generate|--model|${_m}|--text|${_t}|--control|/nonexistent/ref.bvh|--out|${_o}/x.bvh")
  bpc_cli_test(malformed_bvh 1 "bad\\.bvh:[0-9]+: "
    "generate|--model|${_m}|--text|${_t}|--control|${_o}/bad.bvh|--out|${_o}/x.bvh" -DWRITE_BAD_BVH=${_o}/bad.bvh)
  bpc_cli_test(phase_malformed_bvh 1 "bad2\\.bvh:[0-9]+: " "phase|${_o}/bad2.bvh|--model|${_m}"
    -DWRITE_BAD_BVH=${_o}/bad2.bvh)
  bpc_cli_test(control_frames_mismatch 1 "--frames 30 differs from the control reference"
    "generate|--model|${_m}|--text|${_t}|--control|${_ref}|--frames|30|--out|${_o}/x.bvh")
  bpc_cli_test(out_is_control 1 "refusing to overwrite the input '.*ref_copy.bvh' with the output"
    "generate|--model|${_m}|--text|${_t}|--control|${_o}/ref_copy.bvh|--out|${_o}/ref_copy.bvh"
    -DCOPY_FROM=${_ref} -DCOPY_TO=${_o}/ref_copy.bvh -DUNCHANGED=${_o}/ref_copy.bvh)
  # issue #12: every output is checked before anything is written (a.bvh used to be replaced, then --json fail)
  bpc_cli_test(json_folder_missing 1 "--json '/nonexistent/x.json': the folder '/nonexistent' does not exist"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--out|${_o}/keep.bvh|--json|/nonexistent/x.json"
    -DCOPY_FROM=${_ref} -DCOPY_TO=${_o}/keep.bvh -DUNCHANGED=${_o}/keep.bvh)
  bpc_cli_test(out_is_model_file 1 "refusing to overwrite the input '.*model_copy/model.json' with the output"
    "generate|--model|${_o}/model_copy|--text|${_t}|--frames|8|--out|${_o}/x.bvh|--json|${_o}/model_copy/model.json"
    -DCOPY_DIR_FROM=${_m} -DCOPY_DIR_TO=${_o}/model_copy -DUNCHANGED=${_o}/model_copy/model.json)
  file(MAKE_DIRECTORY ${_o}/a_directory.bvh)  # a directory with an output's name: refused before anything is written
  bpc_cli_test(out_is_directory 1 "--out '${_o}/a_directory.bvh' is a directory"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--out|${_o}/a_directory.bvh")
  bpc_cli_test(missing_model 1 "no model.json"
    "generate|--model|/nonexistent/model|--text|${_t}|--frames|8|--out|${_o}/x.bvh")
  bpc_cli_test(phase_missing_file 1 "BVH file '/nonexistent.bvh' not found" "phase|/nonexistent.bvh|--model|${_m}")
  bpc_cli_test(phase_no_file 2 "phase needs exactly one BVH file" "phase|--model|${_m}")
  # issue 10: five extract -> edit -> regenerate rounds keep the frame count (tests/test_roundtrip.cmake; the
  # kinematic edit mode's rounds: cli_kinematic_round_trip, tests/test_edit_mode.cmake)
  add_test(NAME cli_control_round_trip COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli> -DMODEL=${_m}
           -DWORK=${_o}/roundtrip -DFRAMES=24 -DEDIT_MODE=control -P ${CMAKE_CURRENT_SOURCE_DIR}/test_roundtrip.cmake)
  set_tests_properties(cli_control_round_trip PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
  if(NOT EXISTS ${PROJECT_SOURCE_DIR}/data/model)
    bpc_cli_test(no_default_model 1 "no default model: none of the default model directories .*data/model" "inspect"
      -DUNSET_MODEL_ENV=1)
  endif()
endif()
