# tests/test_edit_mode.cmake - `bpc generate --edit E [--edit-mode kinematic|control]` and the batch key
# "edit_mode" (kinematic edits: src/part_edits.cpp), two uses in one file:
#
# 1. include()d from tests/CMakeLists.txt (after test_cli.cmake: bpc_cli_test, _m, _t, _o): adds
#      cli_edit_mode_*            usage errors (exit 2) and the kinematic response line (data/test_model)
#      cli_edit_mode_shipped      the shipped model: the kinematic default = --edit-mode kinematic, the response
#                                 lines on stderr (one per edit, in order, gain / rate / frames), the A ratio in
#                                 range, --edit-mode control regenerates (phase control, no response line)
#      cli_kinematic_round_trip   five rounds of generate --control prev.bvh --edit (kinematic) keep the frames
#      cli_batch_edit_mode        bpc batch: edit_mode kinematic (= the default) and control, bad values refused
# 2. run as a script: cmake -DCASE=shipped|batch -DCLI=... -DMODEL=... -DWORK=... -P test_edit_mode.cmake
if(CMAKE_SCRIPT_MODE_FILE)
  file(REMOVE_RECURSE "${WORK}")
  file(MAKE_DIRECTORY "${WORK}")
  set(text "a person waves with the right hand")
  function(run_bpc rc_var out_var err_var)
    execute_process(COMMAND "${CLI}" ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
    message("$ bpc ${ARGN}\n--- exit ${rc}\n--- stdout\n${out}--- stderr\n${err}")
    set(${rc_var} "${rc}" PARENT_SCOPE)
    set(${out_var} "${out}" PARENT_SCOPE)
    set(${err_var} "${err}" PARENT_SCOPE)
  endfunction()
  function(expect_frames path n)
    file(STRINGS "${path}" line REGEX "^Frames:")
    if(NOT line STREQUAL "Frames: ${n}")
      message(FATAL_ERROR "${path}: '${line}', expected 'Frames: ${n}'")
    endif()
  endfunction()

  if(CASE STREQUAL "shipped")
    set(gen generate --model "${MODEL}" --text "${text}" --frames 100 --seed 0)
    run_bpc(rc out err ${gen} --out "${WORK}/plain.bvh")
    if(NOT rc EQUAL 0)
      message(FATAL_ERROR "the plain generation failed")
    endif()
    run_bpc(rc out err ${gen} --edit "right_arm.A*=1.5" --out "${WORK}/default.bvh")
    if(NOT rc EQUAL 0)
      message(FATAL_ERROR "the kinematic edit failed")
    endif()
    if(NOT err MATCHES "^bpc: right_arm\\.A\\*=1\\.5: gain 1\\.5; response of the part: ratio ([0-9.]+) \\(joint positions\\), ([-0-9.]+) \\(phase extractor\\)\ngenerated 100 frames \\(lcm, [0-9]+ steps?, seed 0\\) -> ")
      message(FATAL_ERROR "no response line before the summary on stderr (or the summary says phase control)")
    endif()
    set(ratio "${CMAKE_MATCH_1}")
    if(ratio LESS 1.2 OR ratio GREATER 1.7)
      message(FATAL_ERROR "right_arm.A*=1.5: the part's joint-position response ${ratio} is outside [1.2, 1.7]")
    endif()
    if(out MATCHES "response of the part")
      message(FATAL_ERROR "the response line went to stdout")
    endif()
    run_bpc(rc out err ${gen} --edit "right_arm.A*=1.5" --edit-mode kinematic --out "${WORK}/kinematic.bvh")
    run_bpc(rc2 out err2 ${gen} --edit "right_arm.A*=1.5" --edit-mode control --out "${WORK}/control.bvh")
    if(NOT rc EQUAL 0 OR NOT rc2 EQUAL 0)
      message(FATAL_ERROR "--edit-mode kinematic / control failed")
    endif()
    if(NOT err2 MATCHES "generated 100 frames \\(lcm, [0-9]+ steps?, seed 0, phase control\\)" OR err2 MATCHES "response of the part")
      message(FATAL_ERROR "--edit-mode control: expected a phase-controlled generation without a kinematic response line")
    endif()
    foreach(f plain default kinematic control)
      expect_frames("${WORK}/${f}.bvh" 100)
      file(SHA256 "${WORK}/${f}.bvh" h_${f})
    endforeach()
    if(NOT h_default STREQUAL h_kinematic)
      message(FATAL_ERROR "the default edit mode is not kinematic (outputs differ)")
    endif()
    if(h_default STREQUAL h_plain OR h_control STREQUAL h_plain OR h_control STREQUAL h_default)
      message(FATAL_ERROR "plain, kinematic and control outputs must all differ")
    endif()
    # several edits: one line each, in order, with what was applied
    run_bpc(rc out err ${gen} --edit "right_arm.A*=1.5" --edit "legs.F*=0.5" --edit "right_arm.S+=0.25"
            --out "${WORK}/three.bvh")
    if(NOT rc EQUAL 0 OR NOT err MATCHES
       "bpc: right_arm\\.A\\*=1\\.5: gain 1\\.5;[^\n]*\nbpc: legs\\.F\\*=0\\.5: rate 0\\.5;[^\n]*\nbpc: right_arm\\.S\\+=0\\.25: frames [0-9.]+; response of the part: lag cycles ([-0-9.]+) ")
      message(FATAL_ERROR "three edits: expected three response lines (gain, rate, frames) in order")
    endif()
    expect_frames("${WORK}/three.bvh" 100)
    # kinematic errors name the edit (exit 1), nothing written
    run_bpc(rc out err ${gen} --edit "right_arm.A.0*=2" --out "${WORK}/channel.bvh")
    if(NOT rc EQUAL 1 OR NOT err MATCHES "bpc: error: edit 'right_arm\\.A\\.0\\*=2': a kinematic edit moves a whole body part.*--edit-mode control"
       OR EXISTS "${WORK}/channel.bvh")
      message(FATAL_ERROR "a channel edit in the kinematic mode must fail naming the edit and write nothing")
    endif()
    run_bpc(rc out err ${gen} --edit "right_arm.A*=2@0:500" --out "${WORK}/range.bvh")
    if(NOT rc EQUAL 1 OR NOT err MATCHES "edit 'right_arm\\.A\\*=2@0:500': .*outside the clip of 100" OR EXISTS "${WORK}/range.bvh")
      message(FATAL_ERROR "an edit range beyond the motion must fail naming the edit")
    endif()
  elseif(CASE STREQUAL "batch")
    file(WRITE "${WORK}/jobs.json" [=[
{"defaults": {"text": "a person walks forward", "frames": 40, "seed": 7},
 "jobs": [
  {"out": "plain.npy"},
  {"edits": ["right_arm.A*=1.5"], "out": "default.npy"},
  {"edits": ["right_arm.A*=1.5"], "edit_mode": "kinematic", "out": "kinematic.npy"},
  {"edits": ["right_arm.A*=1.5"], "edit_mode": "control", "strength": 1.0, "out": "control.npy"},
  {"edits": ["right_arm.A*=1.5"], "edit_mode": "bogus", "out": "bogus.npy"},
  {"edits": ["right_arm.A*=1.5"], "strength": 1.0, "out": "strength.npy"},
  {"edits": ["right_arm.A.0*=2"], "out": "channel.npy"},
  {"reconstruct": "plain.npy", "edit_mode": "kinematic", "out": "recon.npy"},
  {"control": "plain.npy", "edits": ["right_arm.A*=1.2"], "out": "controlled.npy"}
 ]}
]=])
    run_bpc(rc out err batch "${WORK}/jobs.json" --out-dir "${WORK}" --model "${MODEL}")
    if(NOT rc EQUAL 1)
      message(FATAL_ERROR "expected exit status 1 (jobs failed), got ${rc}")
    endif()
    foreach(re "job 4: error: 'edit_mode' must be \"kinematic\" or \"control\", got 'bogus'"
               "job 5: error: 'strength' needs 'control' or 'edits' with edit_mode control"
               "job 6: error: edit 'right_arm\\.A\\.0\\*=2': a kinematic edit moves a whole body part"
               "job 7: error: 'reconstruct' takes no 'edit_mode'"
               "9 jobs, 5 ok, 4 failed")
      if(NOT err MATCHES "${re}")
        message(FATAL_ERROR "stderr does not match '${re}'")
      endif()
    endforeach()
    foreach(f bogus strength channel recon)
      if(EXISTS "${WORK}/${f}.npy")
        message(FATAL_ERROR "the failed job wrote ${f}.npy")
      endif()
    endforeach()
    foreach(f plain default kinematic control controlled)
      if(NOT EXISTS "${WORK}/${f}.npy")
        message(FATAL_ERROR "${f}.npy not written")
      endif()
      file(SIZE "${WORK}/${f}.npy" size)
      math(EXPR expect "128 + 40 * 257 * 4")
      if(NOT size EQUAL expect)
        message(FATAL_ERROR "${f}.npy: ${size} bytes, expected ${expect} (40 frames kept)")
      endif()
      file(SHA256 "${WORK}/${f}.npy" h_${f})
    endforeach()
    if(NOT h_default STREQUAL h_kinematic)
      message(FATAL_ERROR "the default edit_mode is not kinematic (outputs differ)")
    endif()
    if(h_kinematic STREQUAL h_plain OR h_control STREQUAL h_plain OR h_control STREQUAL h_kinematic)
      message(FATAL_ERROR "plain, kinematic and control outputs must all differ")
    endif()
  else()
    message(FATAL_ERROR "unknown CASE '${CASE}'")
  endif()
else()
  # usage errors: exit 2, before any model is loaded
  bpc_cli_test(edit_mode_bogus 2 "--edit-mode 'bogus': use kinematic or control"
    "generate|--text|${_t}|--edit|right_arm.A*=1.5|--edit-mode|bogus|--out|x.bvh")
  bpc_cli_test(edit_mode_without_edit 2 "--edit-mode needs --edit" "generate|--text|${_t}|--edit-mode|control|--out|x.bvh")
  bpc_cli_test(edit_mode_missing_value 2 "missing value for --edit-mode" "generate|--text|${_t}|--out|x.bvh|--edit-mode")
  bpc_cli_test(edit_mode_strength_kinematic 2 "--strength applies to --control or --edit-mode control"
    "generate|--text|${_t}|--edit|right_arm.A*=1.5|--strength|1|--out|x.bvh")
  bpc_cli_test(edit_mode_help 0 "--edit-mode M +kinematic \\(default\\)" "generate|--help")
  # the kinematic default on the test model: the response line, then a generation without phase control
  bpc_cli_test(edit_mode_kinematic 0
    "bpc: right_arm\\.A\\*=1\\.5: gain 1\\.5; response of the part: ratio [-0-9.na]+ \\(joint positions\\), [-0-9.na]+ \\(phase extractor\\)\ngenerated 16 frames \\(lcm, 1 step, seed 0\\) -> "
    "generate|--model|${_m}|--text|${_t}|--frames|16|--edit|right_arm.A*=1.5|--out|${_o}/kinematic.bvh"
    -DEXISTS=${_o}/kinematic.bvh)
  bpc_cli_test(edit_mode_kinematic_b 1 "edit 'right_arm\\.B\\+=[0-9.]+': B edits need the control edit mode"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--edit|right_arm.B+=0.1|--out|${_o}/x.bvh")
  bpc_cli_test(edit_mode_kinematic_channel 1 "edit 'right_arm\\.A\\.0\\*=2': a kinematic edit moves a whole body part"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--edit|right_arm.A.0*=2|--out|${_o}/x.bvh")
  bpc_cli_test(edit_mode_control_channel 0 "generated 8 frames .*phase control"
    "generate|--model|${_m}|--text|${_t}|--frames|8|--edit|right_arm.A.0*=2|--edit-mode|control|--out|${_o}/ch.bvh")

  add_test(NAME cli_edit_mode_shipped COMMAND ${CMAKE_COMMAND} -DCASE=shipped -DCLI=$<TARGET_FILE:bpc_cli>
           -DMODEL=${BPC_DATA_DIR}/model -DWORK=${CMAKE_CURRENT_BINARY_DIR}/edit_mode_out
           -P ${CMAKE_CURRENT_SOURCE_DIR}/test_edit_mode.cmake)
  add_test(NAME cli_batch_edit_mode COMMAND ${CMAKE_COMMAND} -DCASE=batch -DCLI=$<TARGET_FILE:bpc_cli>
           -DMODEL=${BPC_DATA_DIR}/test_model -DWORK=${CMAKE_CURRENT_BINARY_DIR}/batch_edit_mode_out
           -P ${CMAKE_CURRENT_SOURCE_DIR}/test_edit_mode.cmake)
  # five extract -> regenerate -> kinematic edit rounds at a fixed --frames keep the frame count
  add_test(NAME cli_kinematic_round_trip COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli> -DMODEL=${_m}
           -DWORK=${_o}/roundtrip_kinematic -DFRAMES=24 -DEDIT_MODE=kinematic -DEDIT=right_arm.A*=1.1
           -P ${CMAKE_CURRENT_SOURCE_DIR}/test_roundtrip.cmake)
  set_tests_properties(cli_edit_mode_shipped cli_batch_edit_mode cli_kinematic_round_trip PROPERTIES
                       ENVIRONMENT "OMP_NUM_THREADS=2")
endif()
