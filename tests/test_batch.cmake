# tests/test_batch.cmake - `bpc batch` (tools/cli/batch.cpp), two uses in one file:
#
# 1. include()d from tests/CMakeLists.txt: adds the ctests cli_batch (a job file on data/test_model: a plain
#    generation that writes the reference, a generation under control of that reference with an edit and
#    phase_out, and a bad job: exit 1, the bad job named by its index, the good outputs written and valid
#    .npy / .npz) and cli_batch_usage (no --out-dir: exit 2).
# 2. run as a script (cmake -DCLI=... -DMODEL=... -DWORK=... -P test_batch.cmake): the cli_batch case.
if(CMAKE_SCRIPT_MODE_FILE)
  file(REMOVE_RECURSE "${WORK}")
  file(MAKE_DIRECTORY "${WORK}")
  # job 1's control is job 0's output: relative paths resolve against the job file's folder = --out-dir here
  file(WRITE "${WORK}/jobs.json" [=[
{"defaults": {"sampler": "lcm", "frames": 40},
 "jobs": [
  {"text": "a person walks forward", "seed": 7, "out": "ref.npy"},
  {"text": "a person walks forward", "seed": 7, "control": "ref.npy", "edits": ["right_arm.A*=1.5", "legs.F*=0.5"],
   "edit_mode": "control", "strength": 1.0, "out": "edited.npy", "phase_out": true},
  {"text": "a person waves", "edits": ["tail.A*=2"], "out": "bad.npy"}
 ]}
]=])
  execute_process(COMMAND "${CLI}" batch "${WORK}/jobs.json" --out-dir "${WORK}" --model "${MODEL}"
                  --report "${WORK}/report.json"
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message("$ bpc batch jobs.json\n--- exit ${rc}\n--- stdout\n${out}--- stderr\n${err}")
  if(NOT rc EQUAL 1)
    message(FATAL_ERROR "expected exit status 1 (one job failed), got ${rc}")
  endif()
  if(NOT err MATCHES "job 2: error: edit 'tail\\.A\\*=2': unknown body part 'tail'")
    message(FATAL_ERROR "the bad job is not reported with its index and message")
  endif()
  if(NOT err MATCHES "3 jobs, 2 ok, 1 failed")
    message(FATAL_ERROR "no summary line '3 jobs, 2 ok, 1 failed'")
  endif()
  if(EXISTS "${WORK}/bad.npy")
    message(FATAL_ERROR "the failed job wrote an output")
  endif()
  foreach(f ref.npy edited.npy)
    if(NOT EXISTS "${WORK}/${f}")
      message(FATAL_ERROR "${f} not written")
    endif()
    file(READ "${WORK}/${f}" head LIMIT 128 HEX)
    string(HEX "{'descr': '<f4', 'fortran_order': False, 'shape': (40, 257), }" dict)
    # magic, version 1.0, header length 118 (0x76): 10 + 118 = 128 bytes, a multiple of 64; ends with '\n'
    if(NOT head MATCHES "^934e554d505901007600${dict}(20)*0a$")
      message(FATAL_ERROR "${f}: not a float32 [40, 257] .npy v1.0 header: ${head}")
    endif()
    file(SIZE "${WORK}/${f}" size)
    math(EXPR expect "128 + 40 * 257 * 4")
    if(NOT size EQUAL expect)
      message(FATAL_ERROR "${f}: ${size} bytes, expected ${expect}")
    endif()
  endforeach()
  file(SHA256 "${WORK}/ref.npy" h0)
  file(SHA256 "${WORK}/edited.npy" h1)
  if(h0 STREQUAL h1)
    message(FATAL_ERROR "the controlled + edited generation equals the plain one")
  endif()
  if(NOT EXISTS "${WORK}/edited_phase.npz")
    message(FATAL_ERROR "phase_out: edited_phase.npz not written")
  endif()
  file(READ "${WORK}/edited_phase.npz" z HEX)
  foreach(entry A F S B)
    string(HEX "${entry}.npy" hx)
    if(NOT z MATCHES "^504b0304" OR NOT z MATCHES "${hx}")
      message(FATAL_ERROR "edited_phase.npz: not a zip with ${entry}.npy")
    endif()
  endforeach()
  # issue #12: a job's output may not replace an input (its own control, the job file), and --report may not
  # replace the job file; both are refused before anything is written.
  file(SHA256 "${WORK}/ref.npy" ref_before)
  file(WRITE "${WORK}/jobs2.json" [=[
[{"text": "a person walks forward", "frames": 40, "control": "ref.npy", "out": "ref.npy"},
 {"text": "a person walks forward", "frames": 8, "out": "jobs2.json"}]
]=])
  execute_process(COMMAND "${CLI}" batch "${WORK}/jobs2.json" --out-dir "${WORK}" --model "${MODEL}"
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message("$ bpc batch jobs2.json\n--- exit ${rc}\n--- stderr\n${err}")
  if(NOT rc EQUAL 1 OR NOT err MATCHES "job 0: error: refusing to overwrite the input '[^']*ref.npy'"
     OR NOT err MATCHES "job 1: error: refusing to overwrite the input '[^']*jobs2.json'")
    message(FATAL_ERROR "a job's output replacing its control input or the job file was not refused")
  endif()
  file(SHA256 "${WORK}/ref.npy" ref_after)
  if(NOT ref_before STREQUAL ref_after OR NOT EXISTS "${WORK}/jobs2.json")
    message(FATAL_ERROR "an input was modified")
  endif()
  execute_process(COMMAND "${CLI}" batch "${WORK}/jobs2.json" --out-dir "${WORK}/x" --model "${MODEL}"
                  --report "${WORK}/jobs2.json" RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 1 OR NOT err MATCHES "refusing to overwrite the input '[^']*jobs2.json' with the output .*--report")
    message(FATAL_ERROR "--report replacing the job file was not refused: ${err}")
  endif()
  # the flow sampler's guidance keys reach the pipeline: late guidance off (t 0) is the plain sampler, byte for
  # byte; on, it changes the motion; autoguidance needs a guide backbone (the test model has none); LCM refuses them
  file(WRITE "${WORK}/jobs3.json" [=[
{"defaults": {"text": "a person waves", "frames": 16, "sampler": "flow", "steps": 4},
 "jobs": [{"out": "flow.npy"}, {"late_guidance": 6, "late_guidance_t": 0, "out": "late_off.npy"},
          {"late_guidance": 6, "late_guidance_t": 0.6, "out": "late_on.npy"}, {"autoguidance": 2, "out": "ag.npy"},
          {"sampler": "lcm", "autoguidance": 0, "out": "lcm_ag.npy"}]}
]=])
  execute_process(COMMAND "${CLI}" batch "${WORK}/jobs3.json" --out-dir "${WORK}/g" --model "${MODEL}"
                  RESULT_VARIABLE rc ERROR_VARIABLE err)
  message("$ bpc batch jobs3.json\n--- exit ${rc}\n--- stderr\n${err}")
  if(NOT rc EQUAL 1 OR NOT err MATCHES "job 3: error: autoguidance 2: the model has no guide backbone"
     OR NOT err MATCHES "job 4: error: autoguidance is a flow sampler setting \\(sampler lcm\\)"
     OR NOT err MATCHES "5 jobs, 3 ok, 2 failed")
    message(FATAL_ERROR "the guidance keys of jobs3.json were not checked as expected")
  endif()
  file(SHA256 "${WORK}/g/flow.npy" h_plain)
  file(SHA256 "${WORK}/g/late_off.npy" h_off)
  file(SHA256 "${WORK}/g/late_on.npy" h_on)
  if(NOT h_plain STREQUAL h_off OR h_plain STREQUAL h_on)
    message(FATAL_ERROR "late_guidance_t 0 must equal the plain flow sampler and 0.6 must not")
  endif()
  file(READ "${WORK}/report.json" rep)
  if(CMAKE_VERSION VERSION_LESS 3.19)
    return()  # string(JSON) needs CMake 3.19
  endif()
  string(JSON n LENGTH "${rep}" jobs)
  string(JSON ok2 GET "${rep}" jobs 2 ok)
  string(JSON ok1 GET "${rep}" jobs 1 ok)
  if(NOT n EQUAL 3 OR ok2 OR NOT ok1)
    message(FATAL_ERROR "report.json: expected 3 jobs, job 1 ok, job 2 failed")
  endif()
else()
  add_test(NAME cli_batch COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli> -DMODEL=${BPC_DATA_DIR}/test_model
           -DWORK=${CMAKE_CURRENT_BINARY_DIR}/batch_out -P ${CMAKE_CURRENT_SOURCE_DIR}/test_batch.cmake)
  set_tests_properties(cli_batch PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
  add_test(NAME cli_batch_usage COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli>
           "-DARGS=batch|${CMAKE_CURRENT_SOURCE_DIR}/test_batch.cmake" -DEXPECT_RC=2 "-DEXPECT_RE=batch needs --out-dir DIR"
           -P ${CMAKE_CURRENT_SOURCE_DIR}/test_cli.cmake)
endif()
