# tests/test_render.cmake - the previews of issue #13 (bpc render, bpc phase --plot, bpc generate --preview),
# two uses in one file:
#
# 1. include()d from tests/CMakeLists.txt (after test_cli.cmake, whose bpc_cli_test it uses): adds
#      cli_render_*        good and bad arguments of bpc render, phase --plot, generate --preview (exit status and
#                          message checked)
#      cli_render_images   renders two different motions and one of them twice, as PNG and SVG: every PNG has the
#                          signature, an IHDR of the expected size and ends with IEND; the SVG is an <svg> document
#                          with stick-figure polylines; the same motion gives the same bytes, another motion other
#                          bytes, --highlight other bytes.
# 2. run as a script (cmake -DCLI=... -DMODEL=... -DREF=... -DWORK=... -P test_render.cmake): the images case.
if(CMAKE_SCRIPT_MODE_FILE)
  include(${CMAKE_CURRENT_LIST_DIR}/script_run.cmake)  # run()
  # check_png(file width height): signature, IHDR first with that size, IEND last
  function(check_png f w h)
    file(READ "${f}" hex HEX)
    string(SUBSTRING "${hex}" 0 16 sig)
    if(NOT sig STREQUAL "89504e470d0a1a0a")
      message(FATAL_ERROR "${f}: not a PNG (signature ${sig})")
    endif()
    string(SUBSTRING "${hex}" 16 16 ihdr)  # length 13, "IHDR"
    if(NOT ihdr STREQUAL "0000000d49484452")
      message(FATAL_ERROR "${f}: the first chunk is not a 13-byte IHDR (${ihdr})")
    endif()
    string(SUBSTRING "${hex}" 32 16 size)
    math(EXPR ew "${w}" OUTPUT_FORMAT HEXADECIMAL)
    math(EXPR eh "${h}" OUTPUT_FORMAT HEXADECIMAL)
    string(SUBSTRING "${size}" 0 8 gw)
    string(SUBSTRING "${size}" 8 8 gh)
    math(EXPR gw "0x${gw}")
    math(EXPR gh "0x${gh}")
    if(NOT gw EQUAL w OR NOT gh EQUAL h)
      message(FATAL_ERROR "${f}: ${gw} x ${gh} pixels, expected ${w} x ${h}")
    endif()
    string(LENGTH "${hex}" n)
    math(EXPR at "${n} - 24")
    string(SUBSTRING "${hex}" ${at} 24 tail)
    if(NOT tail STREQUAL "0000000049454e44ae426082")
      message(FATAL_ERROR "${f}: does not end with the IEND chunk (${tail})")
    endif()
  endfunction()

  file(REMOVE_RECURSE "${WORK}")
  file(MAKE_DIRECTORY "${WORK}")
  run("${CLI}" generate --model "${MODEL}" --text "a person walks forward" --frames 30 --seed 1 --out "${WORK}/b.bvh")
  run("${CLI}" render "${REF}" --model "${MODEL}" --out "${WORK}/a.png")
  run("${CLI}" render "${REF}" --model "${MODEL}" --out "${WORK}/a2.png")
  run("${CLI}" render "${WORK}/b.bvh" --model "${MODEL}" --out "${WORK}/b.png")
  run("${CLI}" render "${REF}" --model "${MODEL}" --highlight right_arm --out "${WORK}/a_hl.png")
  run("${CLI}" render "${REF}" --model "${MODEL}" --panels 3 --view front --panel-size 100x150 --out "${WORK}/a.svg")
  check_png("${WORK}/a.png" 1120 230)
  check_png("${WORK}/b.png" 1120 230)
  check_png("${WORK}/a_hl.png" 1120 230)
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files "${WORK}/a.png" "${WORK}/a2.png" RESULT_VARIABLE same)
  if(NOT same EQUAL 0)
    message(FATAL_ERROR "the same motion rendered twice gave different files")
  endif()
  foreach(other b a_hl)
    execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files "${WORK}/a.png" "${WORK}/${other}.png" RESULT_VARIABLE same)
    if(same EQUAL 0)
      message(FATAL_ERROR "${other}.png is the same picture as a.png")
    endif()
  endforeach()
  file(READ "${WORK}/a.svg" svg)
  if(NOT svg MATCHES "^<\\?xml[^\n]*\n<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"300\" height=\"150\"" OR
     NOT svg MATCHES "</svg>\n$")
    message(FATAL_ERROR "a.svg is not a 300 x 150 SVG document")
  endif()
  string(REGEX MATCHALL "<circle " heads "${svg}")
  list(LENGTH heads n_heads)
  if(NOT n_heads EQUAL 3)
    message(FATAL_ERROR "a.svg has ${n_heads} heads, expected 3 (one per panel)")
  endif()
  # the phase plot of two motions
  run("${CLI}" phase "${REF}" --model "${MODEL}" --plot "${WORK}/phase.png" --compare "${WORK}/b.bvh")
  file(READ "${WORK}/phase.png" hex LIMIT 8 HEX)
  if(NOT hex STREQUAL "89504e470d0a1a0a")
    message(FATAL_ERROR "phase.png is not a PNG")
  endif()
  return()
endif()

set(_m ${BPC_DATA_DIR}/test_model)
set(_ref ${BPC_DATA_DIR}/golden/pipeline_synthetic.bvh)
set(_o ${CMAKE_CURRENT_BINARY_DIR}/cli_out)
set(_t "a person waves with the right hand")
add_test(NAME cli_render_images COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:bpc_cli> -DMODEL=${_m} -DREF=${_ref}
  -DWORK=${CMAKE_CURRENT_BINARY_DIR}/render_images -P ${CMAKE_CURRENT_SOURCE_DIR}/test_render.cmake)
set_tests_properties(cli_render_images PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")
# good input
bpc_cli_test(render_png 0 "rendered 8 of [0-9]+ frames \\(side view, 1120 x 230 pixels\\)"
  "render|${_ref}|--model|${_m}|--out|${_o}/strip.png" -DEXISTS=${_o}/strip.png -DUNCHANGED=${_ref})
bpc_cli_test(render_svg_compare 0 "rendered 4 of"
  "render|${_ref}|--model|${_m}|--compare|${_ref}|--highlight|legs|--highlight|trunk|--panels|4|--title|a title|--out|${_o}/strip.svg"
  -DEXISTS=${_o}/strip.svg)
bpc_cli_test(render_help 0 "usage: bpc render MOTION.bvh --out STRIP.png\\|STRIP.svg" "render|--help")
bpc_cli_test(phase_plot 0 "plotted A, F, S of 5 parts x [0-9]+ channels"
  "phase|${_ref}|--model|${_m}|--plot|${_o}/phase.svg" -DEXISTS=${_o}/phase.svg)
bpc_cli_test(generate_preview 0 "generated 16 frames .*phase control.* -> .*preview.png"
  "generate|--model|${_m}|--text|${_t}|--frames|16|--edit|right_arm.A*=1.5|--edit-mode|control|--preview|${_o}/preview.png"
  -DEXISTS=${_o}/preview.png)
bpc_cli_test(generate_preview_kinematic 0 "gain 1\\.5.*\ngenerated 16 frames \\(lcm, 1 step, seed 0\\) -> .*preview_kinematic.png"
  "generate|--model|${_m}|--text|${_t}|--frames|16|--edit|right_arm.A*=1.5|--preview|${_o}/preview_kinematic.png"
  -DEXISTS=${_o}/preview_kinematic.png)
bpc_cli_test(generate_preview_control 0 "-> .*preview_control.svg"
  "generate|--model|${_m}|--text|${_t}|--control|${_ref}|--edit|legs.F*=0.5|--out|${_o}/pc.bvh|--preview|${_o}/preview_control.svg"
  -DEXISTS=${_o}/preview_control.svg)
# bad input: usage errors exit 2, runtime errors 1
bpc_cli_test(render_no_file 2 "render needs exactly one BVH file" "render|--model|${_m}|--out|${_o}/x.png")
bpc_cli_test(render_no_out 2 "render needs --out STRIP.png\\|STRIP.svg" "render|${_ref}|--model|${_m}")
bpc_cli_test(render_bad_format 2 "--out '[^']*x.jpg': unknown image format '.jpg' \\(use .png or .svg\\)"
  "render|${_ref}|--model|${_m}|--out|${_o}/x.jpg")
bpc_cli_test(render_bad_panels 2 "--panels 0 is out of range \\[1, 64\\]" "render|${_ref}|--model|${_m}|--panels|0|--out|${_o}/x.png")
bpc_cli_test(render_bad_view 2 "--view 'top': use side or front" "render|${_ref}|--model|${_m}|--view|top|--out|${_o}/x.png")
bpc_cli_test(render_bad_panel_size 2 "bad value for --panel-size: '140' \\(expected WxH"
  "render|${_ref}|--model|${_m}|--panel-size|140|--out|${_o}/x.png")
bpc_cli_test(render_small_panel 2 "--panel-size width 10 is out of range \\[32, 2048\\]"
  "render|${_ref}|--model|${_m}|--panel-size|10x100|--out|${_o}/x.png")
bpc_cli_test(render_unknown_part 1 "unknown body part 'tail'" "render|${_ref}|--model|${_m}|--highlight|tail|--out|${_o}/x.png")
bpc_cli_test(render_missing_bvh 1 "BVH file '/nonexistent.bvh' not found" "render|/nonexistent.bvh|--model|${_m}|--out|${_o}/x.png")
bpc_cli_test(render_missing_compare 1 "comparison BVH '/nonexistent.bvh' not found"
  "render|${_ref}|--model|${_m}|--compare|/nonexistent.bvh|--out|${_o}/x.png")
bpc_cli_test(render_out_is_input 1 "refusing to overwrite the input '[^']*cmp.svg'"
  "render|${_ref}|--model|${_m}|--compare|${_o}/cmp.svg|--out|${_o}/cmp.svg" -DCOPY_FROM=${_ref} -DCOPY_TO=${_o}/cmp.svg
  -DUNCHANGED=${_o}/cmp.svg)
bpc_cli_test(render_unknown_option 2 "unknown option '--fps' for 'bpc render'" "render|${_ref}|--fps|30|--out|${_o}/x.png")
bpc_cli_test(phase_compare_without_plot 2 "--compare needs --plot" "phase|${_ref}|--model|${_m}|--compare|${_ref}")
bpc_cli_test(phase_plot_bad_format 2 "--plot '[^']*p.gif': unknown image format '.gif'"
  "phase|${_ref}|--model|${_m}|--plot|${_o}/p.gif")
bpc_cli_test(generate_preview_bad_format 2 "--preview '[^']*p.bmp': unknown image format '.bmp'"
  "generate|--model|${_m}|--text|${_t}|--preview|${_o}/p.bmp")
