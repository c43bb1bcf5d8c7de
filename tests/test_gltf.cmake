# tests/test_gltf.cmake - glTF and BVH output for engines and DCC tools (issue #13), include()d from
# tests/CMakeLists.txt after test_cli.cmake (bpc_cli_test):
#   cli_gltf, cli_glb, cli_bvh_metres  the CLI writes x.gltf, x.glb and a BVH in metres (fixture gltf_files)
#   cli_bad_out_ext, cli_units_gltf    usage errors: --out x.fbx, --units m with a glTF output
#   gltf_validator                     the Khronos glTF validator (node + npm gltf-validator) reports 0 errors
#                                      for both files; skipped when node is absent (not registered) or the
#                                      validator is not installed (exit 77). npm install --prefix
#                                      <build>/npm gltf-validator, or -DBPC_NODE_PATH=<a node_modules folder>.
#   blender_gltf_import, blender_bvh_import   Blender headless (Debian's blender) imports the GLB / the metres
#                                      BVH: >= 21 bones, none zero-length, 20 frames, human-sized; registered
#                                      only when blender is found.
set(_go ${CMAKE_CURRENT_BINARY_DIR}/gltf_out)
file(MAKE_DIRECTORY ${_go})
bpc_cli_test(gltf 0 "generated 20 frames .*x\\.gltf"
  "generate|--model|${_m}|--text|${_t}|--frames|20|--seed|3|--out|${_go}/x.gltf" -DEXISTS=${_go}/x.gltf)
bpc_cli_test(glb 0 "generated 20 frames .*x\\.glb"
  "generate|--model|${_m}|--text|${_t}|--frames|20|--seed|3|--out|${_go}/x.glb" -DEXISTS=${_go}/x.glb)
bpc_cli_test(bvh_metres 0 "generated 20 frames"
  "generate|--model|${_m}|--text|${_t}|--frames|20|--seed|3|--units|m|--out|${_go}/x_m.bvh" -DEXISTS=${_go}/x_m.bvh)
set_tests_properties(cli_gltf cli_glb cli_bvh_metres PROPERTIES FIXTURES_SETUP gltf_files)
bpc_cli_test(bad_out_ext 2 "unknown format '\\.fbx' \\(use \\.bvh, \\.gltf or \\.glb\\)"
  "generate|--text|${_t}|--out|${_go}/x.fbx")
bpc_cli_test(units_gltf 2 "--units applies to BVH output" "generate|--text|${_t}|--units|m|--out|${_go}/y.glb")
bpc_cli_test(bad_units 2 "--units 'mm': use cm or m" "generate|--text|${_t}|--units|mm|--out|${_go}/y.bvh")
bpc_cli_test(generate_help 0 "--units cm\\|m.*--model DIR" "generate|--help")

set(BPC_NODE_PATH "" CACHE PATH "node_modules folder with gltf-validator (default: <build>/npm/node_modules)")
find_program(BPC_NODE node)
if(BPC_NODE)
  set(_np "${BPC_NODE_PATH}")
  if(NOT _np)
    set(_np ${PROJECT_BINARY_DIR}/npm/node_modules)
  endif()
  add_test(NAME gltf_validator COMMAND ${BPC_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/gltf_validate.js ${_go}/x.gltf ${_go}/x.glb)
  set_tests_properties(gltf_validator PROPERTIES FIXTURES_REQUIRED gltf_files SKIP_RETURN_CODE 77
    ENVIRONMENT "NODE_PATH=${_np}")
else()
  message(STATUS "bpc: gltf_validator test skipped (no node)")
endif()

find_program(BPC_BLENDER blender)
if(BPC_BLENDER)
  foreach(_f x.glb x_m.bvh)
    string(REGEX REPLACE ".*\\." "" _ext ${_f})
    set(_name blender_gltf_import)
    if(_ext STREQUAL "bvh")
      set(_name blender_bvh_import)
    endif()
    add_test(NAME ${_name} COMMAND ${BPC_BLENDER} -b --factory-startup --python-exit-code 1
      -P ${CMAKE_CURRENT_SOURCE_DIR}/blender_import.py -- ${_go}/${_f} 21 20 20)
    set_tests_properties(${_name} PROPERTIES FIXTURES_REQUIRED gltf_files PASS_REGULAR_EXPRESSION "\nOK\n" TIMEOUT 1200)
  endforeach()
else()
  message(STATUS "bpc: Blender import tests skipped (no blender)")
endif()
