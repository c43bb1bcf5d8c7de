# tests/script_run.cmake - run(cmd args...) for the test scripts (cmake -P): runs a command, prints it with its
# output, fails the test when it exits non-zero, and leaves stdout + stderr in run_out.
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  string(REPLACE ";" " " cmd "${ARGN}")
  message("$ ${cmd}\n${out}${err}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (exit ${rc}): ${cmd}")
  endif()
  set(run_out "${out}${err}" PARENT_SCOPE)
endfunction()
