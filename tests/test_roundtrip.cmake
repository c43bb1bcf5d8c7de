# tests/test_roundtrip.cmake - five extract -> edit -> regenerate rounds at a fixed --frames keep the frame count
# (issue 10: a T-frame BVH used to read back as T - 1 feature rows, so round 2 was refused).
#   cmake -DCLI=path/to/bpc -DMODEL=dir -DWORK=dir -DFRAMES=n [-DEDIT_MODE=kinematic|control] [-DEDIT=e]
#         -P test_roundtrip.cmake
# EDIT (default right_arm.A*=1.2) is applied each round, in the edit mode EDIT_MODE (default: bpc's default).
if(NOT DEFINED EDIT)
  set(EDIT "right_arm.A*=1.2")
endif()
set(mode_args)
if(DEFINED EDIT_MODE)
  set(mode_args --edit-mode "${EDIT_MODE}")
endif()
file(MAKE_DIRECTORY "${WORK}")
function(run_bpc)
  execute_process(COMMAND "${CLI}" ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "bpc ${ARGN} exited ${rc}:\n${out}${err}")
  endif()
endfunction()
function(expect_frames path)
  file(STRINGS "${path}" line REGEX "^Frames:")
  if(NOT line STREQUAL "Frames: ${FRAMES}")
    message(FATAL_ERROR "${path}: '${line}', expected 'Frames: ${FRAMES}'")
  endif()
endfunction()
run_bpc(generate --model "${MODEL}" --text "a person walks forward" --frames ${FRAMES} --seed 3 --out "${WORK}/round0.bvh")
expect_frames("${WORK}/round0.bvh")
foreach(i RANGE 1 5)
  math(EXPR prev "${i} - 1")
  run_bpc(generate --model "${MODEL}" --text "a person walks forward" --frames ${FRAMES} --seed 3
          --control "${WORK}/round${prev}.bvh" --edit "${EDIT}" ${mode_args} --out "${WORK}/round${i}.bvh")
  expect_frames("${WORK}/round${i}.bvh")
endforeach()
message("5 rounds at ${FRAMES} frames (${EDIT} ${mode_args}) kept ${FRAMES} frames")
