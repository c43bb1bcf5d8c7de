# tests/test_authoring.cmake - issue 14 (authoring beyond one clip), include()d from tests/CMakeLists.txt:
#   c_authoring        test_c_authoring.c (C99): word map, refused texts, 2,000 frames, a timeline, bad input
#   cli_authoring_*    the bpc program on the shipped model: "jogging" -> jogs, "qwerty" refused, --frames 2000,
#                      --timeline, --prefix and their errors
#   long_motion_seams  a 2,000-frame walk; tools/bpc_ref/seams.py fails when the seams' velocity change exceeds
#                      1.5 x the motion's own (needs the Python reference stack); _flow: the flow sampler's, 1.35 x
set(_sm ${BPC_DATA_DIR}/model)
set(_ao ${CMAKE_CURRENT_BINARY_DIR}/authoring_out)
file(MAKE_DIRECTORY ${_ao})

bpc_add_c99_test(c_authoring bpc_c_authoring_test test_c_authoring.c ${_ao})

set(_g "generate|--model|${_sm}")
bpc_cli_test(authoring_word_map 0 "bpc: mapped jogging -> jogs.*generated 120 frames"
  "${_g}|--text|a person jogging|--out|${_ao}/jogging.bvh")
bpc_cli_test(authoring_word_map_stroll 0 "bpc: mapped strolls -> walks"
  "${_g}|--text|a person strolls forward|--frames|40|--out|${_ao}/stroll.bvh")
bpc_cli_test(authoring_jogs_is_known 0 "^generated 40 frames"
  "${_g}|--text|a person jogs|--frames|40|--out|${_ao}/jogs.bvh")
bpc_cli_test(authoring_no_known_word 1 "bpc: error: text 'qwerty': no word is known to the model \\(unknown: qwerty\\)"
  "${_g}|--text|qwerty|--out|${_ao}/qwerty.bvh")
bpc_cli_test(authoring_long 0 "generated 2000 frames \\(lcm, [0-9]+ steps?, seed 7, 12 windows, seam mismatch"
  "${_g}|--text|a person walks forward|--frames|2000|--seed|7|--out|${_ao}/long.bvh" -DEXISTS=${_ao}/long.bvh)
bpc_cli_test(authoring_long_flow 0 "generated 2000 frames \\(flow, 20 steps, seed 7, 12 windows, seam mismatch"
  "${_g}|--text|a person walks forward|--frames|2000|--seed|7|--sampler|flow|--out|${_ao}/long_flow.bvh"
  -DEXISTS=${_ao}/long_flow.bvh)
bpc_cli_test(authoring_frames_limit 1 "n_frames 20001 is outside \\[1, 20000\\]"
  "${_g}|--text|a person walks|--frames|20001|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_overlap_too_long 1 "overlap_frames 120 is more than half a window \\(98 frames"
  "${_g}|--text|a person walks|--frames|400|--overlap|120|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline 0 "generated 260 frames .*segments at frames 0 100 160"
  "${_g}|--timeline|0:walks forward%SEMI% 5s:waves with the right hand%SEMI% 8s:runs|--out|${_ao}/timeline.bvh"
  -DEXISTS=${_ao}/timeline.bvh)
bpc_cli_test(authoring_timeline_frames 0 "generated 300 frames .*segments at frames 0 40"
  "${_g}|--timeline|0:a person walks%SEMI%2s:a person runs%SEMI%|--frames|300|--transition|1s|--out|${_ao}/tl2.bvh")
bpc_cli_test(authoring_timeline_no_colon 2 "--timeline entry 1 '5s walks': expected TIME:TEXT"
  "${_g}|--timeline|0:runs%SEMI% 5s walks|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_empty_text 2 "--timeline entry 0 '0:': empty text"
  "${_g}|--timeline|0:%SEMI% 5s:runs|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_bad_time 2 "bad time 'five'" "${_g}|--timeline|0:runs%SEMI% five:walks|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_empty 2 "--timeline: no entries" "${_g}|--timeline| %SEMI% |--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_first 1 "timeline segment 0 \\(frame 40\\): the first segment must start at frame 0"
  "${_g}|--timeline|2s:walks|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_order 1 "timeline segment 2 \\(frame 60\\): starts before or with segment 1"
  "${_g}|--timeline|0:walks%SEMI% 5s:runs%SEMI% 3s:waves|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_short 1 "timeline segment 0 \\(frame 0\\) is 20 frames long .*shorter than the transition"
  "${_g}|--timeline|0:walks%SEMI% 1s:runs|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_range 1 "timeline segment 1 \\(frame 200\\): start frame 200 is outside the motion \\[0, 100\\)"
  "${_g}|--timeline|0:walks%SEMI% 10s:runs|--frames|100|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_timeline_unknown 1 "text 'qwerty': no word is known"
  "${_g}|--timeline|0:walks%SEMI% 5s:qwerty|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_text_and_timeline 2 "give --text or --timeline, not both"
  "${_g}|--text|walks|--timeline|0:walks|--out|${_ao}/x.bvh")

bpc_cli_test(authoring_then_split 0 "'then' splits the text into a timeline: 0:a person walks forward. 100:waves.*generated 200 frames .*segments at frames 0 100"
  "${_g}|--text|a person walks forward and then waves|--out|${_ao}/then.bvh")
bpc_cli_test(authoring_then_no_split 0 "^warning: unknown words ignored as <unk>: then\ngenerated 120 frames \\(lcm, [0-9]+ steps?, seed 0\\)"
  "${_g}|--text|a person walks forward and then waves|--no-split|--out|${_ao}/then1.bvh")
# continuation: the 120-frame motion written by authoring_word_map, continued to 300 frames
bpc_cli_test(authoring_prefix 0 "generated 300 frames \\(lcm, [0-9]+ steps?, seed 3, 2 windows, seam mismatch"
  "${_g}|--text|a person runs|--prefix|${_ao}/jogging.bvh|--frames|300|--seed|3|--out|${_ao}/continued.bvh"
  -DUNCHANGED=${_ao}/jogging.bvh)
bpc_cli_test(authoring_prefix_too_long 1 "prefix has 120 frames. n_frames 100 \\(which counts them\\) must be larger"
  "${_g}|--text|a person runs|--prefix|${_ao}/jogging.bvh|--frames|100|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_prefix_missing 1 "prefix BVH '/nonexistent.bvh' not found"
  "${_g}|--text|a person runs|--prefix|/nonexistent.bvh|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_prefix_is_out 1 "refusing to overwrite the input '.*jogging.bvh'"
  "${_g}|--text|a person runs|--prefix|${_ao}/jogging.bvh|--out|${_ao}/jogging.bvh")
# a prefix continued by a timeline: segment 0 continues it, the frames count it
bpc_cli_test(authoring_prefix_timeline 0 "generated 300 frames .*segments at frames 0 200"
  "${_g}|--timeline|0:a person runs%SEMI% 200:a person waves with the right hand|--prefix|${_ao}/jogging.bvh|--frames|300|--out|${_ao}/continued_tl.bvh"
  -DUNCHANGED=${_ao}/jogging.bvh)
bpc_cli_test(authoring_prefix_timeline_early 1 "timeline segment 1 \\(frame 130\\) starts its transition at frame 116 .*inside the prefix \\(120 frames\\)"
  "${_g}|--timeline|0:a person runs%SEMI% 130:waves|--prefix|${_ao}/jogging.bvh|--out|${_ao}/x.bvh")
bpc_cli_test(authoring_prefix_then 0 "'then' splits the text into a timeline: 0:a person runs. 220:waves.*generated 320 frames"
  "${_g}|--text|a person runs and then waves|--prefix|${_ao}/jogging.bvh|--out|${_ao}/continued_then.bvh")
set_tests_properties(cli_authoring_prefix cli_authoring_prefix_too_long cli_authoring_prefix_is_out
  cli_authoring_prefix_timeline cli_authoring_prefix_timeline_early cli_authoring_prefix_then PROPERTIES
  DEPENDS cli_authoring_word_map)

if(BPC_PYTHON_OK)
  add_test(NAME long_motion_seams COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_SOURCE_DIR}/tools
           ${BPC_PYTHON} -m bpc_ref.seams ${_ao}/long.bvh --window 196 --overlap 32 --max-ratio 1.5)
  set_tests_properties(long_motion_seams PROPERTIES DEPENDS cli_authoring_long)
  # flow with the model's inpaint ramp (6 tokens): 1.12 for this seed; 1.73 with --inpaint-ramp 0
  add_test(NAME long_motion_seams_flow COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_SOURCE_DIR}/tools
           ${BPC_PYTHON} -m bpc_ref.seams ${_ao}/long_flow.bvh --window 196 --overlap 32 --max-ratio 1.35)
  set_tests_properties(long_motion_seams_flow PROPERTIES DEPENDS cli_authoring_long_flow)
endif()
