# tests/test_packaging.cmake - packaging tests (issue #13), two uses in one file:
#
# 1. include()d from tests/CMakeLists.txt: adds
#      packaging_install   cmake --install into a scratch prefix; the installed files are there; the installed
#                          CLI finds the installed model on its own (no --model, no $BPC_MODEL_DIR); then the C
#                          and C++ consumer projects (examples/consumer_c, examples/consumer_cpp) are configured
#                          with find_package(bpc CONFIG), built and run; and the C consumer is compiled by hand
#                          with the flags of pkg-config --cflags --libs bpc (when pkg-config exists) and run.
#      packaging_other_flavour  the other library flavour (shared in a static build, static in a shared one) from
#                          the objects of this build (BPC_PREBUILT_OBJECTS: nothing of src/ is compiled again), no
#                          CLI: configured, built, installed into a scratch prefix, then the consumer projects and
#                          the pkg-config builds of the install case against it. With packaging_install, both
#                          flavours are tested end to end whichever one CI builds.
#      shared_exports      nm -D --defined-only libbpc.so (the library, or build/shared/libbpc.so of a static
#                          build) lists exactly the BPC_API functions of bpc.h: every symbol starts with bpc_ and
#                          every declared one is there; and it imports no C library function that returns a block
#                          for the caller to free() (the allocator hook binds bpc's free() calls, alloc_wrap.cpp).
#      c_api_alloc         tests/test_c_alloc.c (C89) against the shared library: counting allocators through
#                          bpc_set_allocator; c_api_alloc_static: the static library refuses the hook.
#      c_api_hooks         tests/test_c_hooks.c (C89): skeleton query, unknown words, threads, progress / cancel,
#                          log callback, glTF / metres BVH writers, default model directory.
#      docs_api_blocks     tests/test_docs.cmake: the C and C++ code blocks of docs/api.md compile.
#      packaging_subproject  a parent project add_subdirectory()s bpc: no build type, tools, tests or benchmarks
#                          are set up, bpc::bpc has no compile options / definitions, and the parent's target
#                          compiles without -march=native, -fopenmp or the Eigen definition.
#      c_header_strict     bpc.h compiles as C89, C99 and C11 with -pedantic -Werror -Wall -Wextra.
# 2. run as a script: cmake -DCASE=install|other|subproject|exports|header ... -P test_packaging.cmake.
if(CMAKE_SCRIPT_MODE_FILE)
  cmake_policy(VERSION 3.18)  # IN_LIST
  include(${CMAKE_CURRENT_LIST_DIR}/script_run.cmake)  # run()

  if(CASE STREQUAL "header")
    file(WRITE "${WORK}/header.c" "#include \"bpc/bpc.h\"\nint main(void) { return bpc_version() == 0; }\n")
    file(MAKE_DIRECTORY "${WORK}")
    foreach(std c89 c99 c11)
      run(${CC} -std=${std} -pedantic -Werror -Wall -Wextra -I${SRC}/include -fsyntax-only ${WORK}/header.c)
    endforeach()
    return()
  endif()

  if(CASE STREQUAL "subproject")
    # a parent project that add_subdirectory()s bpc: nothing of bpc's own build leaks into it
    file(REMOVE_RECURSE "${WORK}")
    file(MAKE_DIRECTORY "${WORK}/src")
    file(WRITE "${WORK}/src/game.c" "#include <bpc/bpc.h>\nint main(void) { return bpc_version() == 0; }\n")
    file(WRITE "${WORK}/src/CMakeLists.txt" "cmake_minimum_required(VERSION 3.18)
project(game C CXX)
add_subdirectory(\"${SRC}\" bpc)
add_executable(game game.c)
target_link_libraries(game PRIVATE bpc::bpc)
get_target_property(o bpc INTERFACE_COMPILE_OPTIONS)
get_target_property(d bpc INTERFACE_COMPILE_DEFINITIONS)
if(o OR d OR CMAKE_BUILD_TYPE OR TARGET bpc_cli OR TARGET bpc_core_tests OR TARGET bench_aits)
  message(FATAL_ERROR \"bpc leaks into its parent: options '\${o}', definitions '\${d}', build type '\${CMAKE_BUILD_TYPE}', or tools / tests / benchmarks were added\")
endif()
")
    run(${CMAKE_COMMAND} -S "${WORK}/src" -B "${WORK}/build" "-DCMAKE_C_COMPILER=${CC}" "-DCMAKE_CXX_COMPILER=${CXX}")
    file(READ "${WORK}/build/CMakeFiles/game.dir/flags.make" fl)
    if(fl MATCHES "march=native|fopenmp|EIGEN_STACK_ALLOCATION_LIMIT")
      message(FATAL_ERROR "bpc leaks a private compile option into its parent's target:\n${fl}")
    endif()
    return()
  endif()

  if(CASE STREQUAL "exports")
    find_program(NM nm REQUIRED)
    run(${NM} -D --defined-only ${LIB})
    string(REGEX MATCHALL "[^\n]+" lines "${run_out}")
    set(exported "")
    foreach(l IN LISTS lines)
      if(l MATCHES "^[0-9a-fA-F]+ [A-Za-z] ([^ ]+)$")
        list(APPEND exported "${CMAKE_MATCH_1}")
      endif()
    endforeach()
    list(LENGTH exported n)
    file(READ "${SRC}/include/bpc/bpc.h" header)
    string(REGEX MATCHALL "BPC_API [^(;]+ (bpc_[a-z0-9_]+)\\(" decls "${header}")
    set(declared "")
    foreach(d IN LISTS decls)
      string(REGEX REPLACE ".* (bpc_[a-z0-9_]+)\\($" "\\1" name "${d}")
      list(APPEND declared "${name}")
    endforeach()
    list(LENGTH declared nd)
    message("libbpc exports ${n} symbols; bpc.h declares ${nd} BPC_API functions")
    # every function bpc.h declares is BPC_API (a plain declaration would be hidden in libbpc.so)
    string(REGEX MATCHALL "\n[A-Za-z_][^\n(;]* [*]?bpc_[a-z0-9_]+\\(" all_decls "${header}")
    foreach(d IN LISTS all_decls)
      string(STRIP "${d}" d)
      if(NOT d MATCHES "^(BPC_API|typedef) ")
        message(FATAL_ERROR "bpc.h declares '${d}' without BPC_API (not exported by libbpc.so)")
      endif()
    endforeach()
    foreach(s IN LISTS exported)
      if(NOT s MATCHES "^bpc_")
        message(FATAL_ERROR "libbpc exports '${s}', which is not part of the C API (bpc_*)")
      endif()
      if(NOT s IN_LIST declared)
        message(FATAL_ERROR "libbpc exports '${s}', which bpc.h does not declare BPC_API")
      endif()
    endforeach()
    foreach(s IN LISTS declared)
      if(NOT s IN_LIST exported)
        message(FATAL_ERROR "bpc.h declares '${s}' but libbpc does not export it")
      endif()
    endforeach()
    if(nd LESS 21)
      message(FATAL_ERROR "bpc.h parse found only ${nd} BPC_API functions")
    endif()
    # blocks that libc hands to the caller to free(): bpc's free() is the allocator hook's (alloc_wrap.cpp)
    run(${NM} -D --undefined-only ${LIB})
    foreach(fn strdup strndup wcsdup realpath canonicalize_file_name get_current_dir_name getline getdelim asprintf
               vasprintf open_memstream scandir tempnam backtrace_symbols posix_memalign aligned_alloc memalign
               valloc pvalloc)
      if(run_out MATCHES "[ \t]U ${fn}(@|\n|$)")
        message(FATAL_ERROR "libbpc imports ${fn}, whose result would be freed through the allocator hook")
      endif()
    endforeach()
    return()
  endif()

  if(CASE STREQUAL "other")
    # the other flavour from this build's objects, then the install case on it (without the CLI)
    file(REMOVE_RECURSE "${WORK}")
    file(MAKE_DIRECTORY "${WORK}")
    string(REPLACE "|" ";" objects "${OBJECTS}")
    foreach(o IN LISTS objects)
      if(NOT EXISTS "${o}")
        message(FATAL_ERROR "object '${o}' of the build under test is missing")
      endif()
    endforeach()
    file(WRITE "${WORK}/init.cmake" "set(BPC_PREBUILT_OBJECTS \"${objects}\" CACHE STRING \"\")\n")
    set(gen "")
    if(GENERATOR)
      set(gen -G "${GENERATOR}")
    endif()
    run(${CMAKE_COMMAND} ${gen} -C "${WORK}/init.cmake" -S "${SRC}" -B "${WORK}/build" -DBUILD_SHARED_LIBS=${SHARED}
        -DBPC_BUILD_TESTS=OFF -DBPC_BUILD_BENCHMARKS=OFF -DBPC_BUILD_TOOLS=OFF -DBPC_BUILD_EXAMPLES=OFF
        -DBPC_NATIVE=${NATIVE} -DCMAKE_BUILD_TYPE=${CONFIG} "-DCMAKE_C_COMPILER=${CC}" "-DCMAKE_CXX_COMPILER=${CXX}"
        -DCMAKE_INSTALL_LIBDIR=${LIBDIR} -DCMAKE_INSTALL_BINDIR=${BINDIR} -DCMAKE_INSTALL_DATADIR=${DATADIR})
    run(${CMAKE_COMMAND} --build "${WORK}/build" --config "${CONFIG}")
    file(GLOB_RECURSE compiled "${WORK}/build/CMakeFiles/bpc_objects.dir/*.o")
    if(compiled)
      message(FATAL_ERROR "the other flavour compiled src/ again: ${compiled}")
    endif()
    set(BUILD "${WORK}/build")
    set(WORK "${WORK}/install")
    set(HAS_CLI OFF)
  endif()

  # CASE install (and the end of CASE other)
  if(NOT DEFINED HAS_CLI)
    set(HAS_CLI ON)
  endif()
  set(prefix "${WORK}/prefix")
  file(REMOVE_RECURSE "${WORK}")
  file(MAKE_DIRECTORY "${WORK}")
  run(${CMAKE_COMMAND} --install "${BUILD}" --prefix "${prefix}" --config "${CONFIG}")
  # the installed files (libdir as the build's GNUInstallDirs: lib, lib64 or lib/<multiarch>)
  set(cli_file "")
  if(HAS_CLI)
    set(cli_file bin/bpc)
  endif()
  foreach(f include/bpc/bpc.h include/bpc/pipeline.hpp include/bpc/skeleton/gltf.hpp ${LIBDIR}/cmake/bpc/bpcConfig.cmake
            ${LIBDIR}/cmake/bpc/bpcConfigVersion.cmake ${LIBDIR}/cmake/bpc/bpcTargets.cmake ${LIBDIR}/pkgconfig/bpc.pc
            ${cli_file} share/bpc/model/model.json share/bpc/model/skeleton.json)
    if(NOT EXISTS "${prefix}/${f}")
      message(FATAL_ERROR "not installed: ${f}")
    endif()
  endforeach()
  if(SHARED)
    file(GLOB sonames "${prefix}/${LIBDIR}/libbpc.so.${SOVERSION}")
    if(NOT sonames OR NOT EXISTS "${prefix}/${LIBDIR}/libbpc.so")
      message(FATAL_ERROR "libbpc.so / libbpc.so.${SOVERSION} not installed")
    endif()
    find_program(READELF readelf)
    if(READELF)
      run(${READELF} -d "${prefix}/${LIBDIR}/libbpc.so")
      if(NOT run_out MATCHES "SONAME[^\n]*libbpc\\.so\\.${SOVERSION}\\]")
        message(FATAL_ERROR "libbpc.so has no soname libbpc.so.${SOVERSION}")
      endif()
    endif()
    set(consumer_static OFF)
  else()
    if(NOT EXISTS "${prefix}/${LIBDIR}/libbpc.a")
      message(FATAL_ERROR "libbpc.a not installed")
    endif()
    set(consumer_static ON)
  endif()
  if(EXISTS "${prefix}/share/bpc/model/training_logs")
    message(FATAL_ERROR "the model's training logs were installed")
  endif()

  # the installed CLI finds the installed model by itself
  unset(ENV{BPC_MODEL_DIR})
  unset(ENV{BPC_MODEL})
  if(HAS_CLI)
    run("${prefix}/bin/bpc" inspect)
    if(NOT run_out MATCHES "prefix/share/bpc/model")
      message(FATAL_ERROR "the installed bpc did not use PREFIX/share/bpc/model")
    endif()
    run("${prefix}/bin/bpc" generate --help)
    if(NOT run_out MATCHES "--frames     1 \\.\\. [0-9]+")
      message(FATAL_ERROR "bpc generate --help shows no model limits")
    endif()
  elseif(EXISTS "${prefix}/bin/bpc")
    message(FATAL_ERROR "bin/bpc was installed by a build without the CLI")
  endif()

  # find_package(bpc CONFIG): the C and the C++ consumer projects
  set(gen "")
  if(GENERATOR)
    set(gen -G "${GENERATOR}")
  endif()
  foreach(lang c cpp)
    run(${CMAKE_COMMAND} ${gen} -S "${SRC}/examples/consumer_${lang}" -B "${WORK}/consumer_${lang}"
        "-DCMAKE_PREFIX_PATH=${prefix}" -DCMAKE_BUILD_TYPE=Release -DCONSUMER_STATIC_BPC=${consumer_static}
        "-DCMAKE_C_COMPILER=${CC}" "-DCMAKE_CXX_COMPILER=${CXX}")
    run(${CMAKE_COMMAND} --build "${WORK}/consumer_${lang}")
  endforeach()
  # the consumers' compile lines carry no -march=native, no -fopenmp, no EIGEN_ define from bpc::bpc
  file(GLOB_RECURSE flags_files "${WORK}/consumer_c/*flags.make")
  foreach(f IN LISTS flags_files)
    file(READ "${f}" fl)
    if(fl MATCHES "march=native|fopenmp|EIGEN_STACK_ALLOCATION_LIMIT")
      message(FATAL_ERROR "bpc::bpc leaks a private compile option into the C consumer: ${f}:\n${fl}")
    endif()
  endforeach()
  run("${WORK}/consumer_c/consumer_c" "${MODEL}" "${WORK}/c_out")
  run("${WORK}/consumer_cpp/consumer_cpp" "${MODEL}" "${WORK}/cpp_out.gltf")
  # no model argument: bpc_default_model_dir() via $BPC_MODEL_DIR
  set(ENV{BPC_MODEL_DIR} "${MODEL}")
  run("${WORK}/consumer_c/consumer_c")
  unset(ENV{BPC_MODEL_DIR})
  foreach(f c_out.glb c_out.bvh cpp_out.gltf)
    if(NOT EXISTS "${WORK}/${f}")
      message(FATAL_ERROR "the consumers did not write ${f}")
    endif()
  endforeach()

  # pkg-config: compile the C consumer by hand
  find_program(PKG_CONFIG pkg-config)
  if(NOT PKG_CONFIG)
    message("pkg-config not found: the pkg-config build is skipped")
    return()
  endif()
  set(ENV{PKG_CONFIG_PATH} "${prefix}/${LIBDIR}/pkgconfig")
  set(static_flag "")
  if(NOT SHARED)
    set(static_flag --static)
  endif()
  run(${PKG_CONFIG} --cflags bpc)
  separate_arguments(cflags UNIX_COMMAND "${run_out}")
  run(${PKG_CONFIG} --libs ${static_flag} bpc)
  separate_arguments(libs UNIX_COMMAND "${run_out}")
  run(${PKG_CONFIG} --variable=modeldir bpc)
  string(STRIP "${run_out}" pc_model)
  if(NOT EXISTS "${pc_model}/model.json")
    message(FATAL_ERROR "pkg-config --variable=modeldir bpc: '${pc_model}' holds no model.json")
  endif()
  run(${CC} -std=c99 -Wall -Wextra -pedantic -Werror ${cflags} "${SRC}/examples/consumer_c/main.c" -o
      "${WORK}/consumer_c_pkgconfig" ${libs} "-Wl,-rpath,${prefix}/${LIBDIR}")
  run("${WORK}/consumer_c_pkgconfig" "${MODEL}" "${WORK}/pc_out")
  # C++ via pkg-config: the C API + the header-only skeleton module (GLM, nlohmann-json)
  run(${PKG_CONFIG} --cflags --libs ${static_flag} bpc glm nlohmann_json)
  separate_arguments(cxxflags UNIX_COMMAND "${run_out}")
  run(${CXX} -std=c++17 -Wall -Wextra -pedantic -Werror "${SRC}/examples/consumer_cpp/main.cpp" -o
      "${WORK}/consumer_cpp_pkgconfig" ${cxxflags} "-Wl,-rpath,${prefix}/${LIBDIR}")
  run("${WORK}/consumer_cpp_pkgconfig" "${MODEL}" "${WORK}/pc_out.gltf")
else()
  set(_pk ${CMAKE_CURRENT_SOURCE_DIR}/test_packaging.cmake)
  # A sanitised build (the asan preset) installs a library that only sanitised programs can link, and these
  # consumers are built plain (as a user's would be): the install cases run in unsanitised builds only.
  string(FIND "${CMAKE_CXX_FLAGS}" "-fsanitize" _bpc_sanitised)
  if(BPC_INSTALL AND _bpc_sanitised EQUAL -1)
    get_target_property(_bpc_soversion bpc SOVERSION)
    add_test(NAME packaging_install COMMAND ${CMAKE_COMMAND} -DCASE=install -DBUILD=${PROJECT_BINARY_DIR}
      -DSRC=${PROJECT_SOURCE_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/packaging -DCONFIG=$<CONFIG>
      -DLIBDIR=${CMAKE_INSTALL_LIBDIR} -DSHARED=${BUILD_SHARED_LIBS} -DSOVERSION=${_bpc_soversion}
      -DMODEL=${BPC_DATA_DIR}/test_model "-DGENERATOR=${CMAKE_GENERATOR}" -DCC=${CMAKE_C_COMPILER}
      -DCXX=${CMAKE_CXX_COMPILER} -P ${_pk})
    set_tests_properties(packaging_install PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" TIMEOUT 1500)
    if(NOT BPC_PREBUILT_OBJECTS AND NOT WIN32)
      if(BUILD_SHARED_LIBS)
        set(_other OFF)
      else()
        set(_other ON)
      endif()
      add_test(NAME packaging_other_flavour COMMAND ${CMAKE_COMMAND} -DCASE=other -DSHARED=${_other}
        "-DOBJECTS=$<JOIN:$<TARGET_OBJECTS:bpc_objects>,|>" -DSRC=${PROJECT_SOURCE_DIR}
        -DWORK=${CMAKE_CURRENT_BINARY_DIR}/packaging_other -DCONFIG=$<CONFIG> -DNATIVE=${BPC_NATIVE}
        -DLIBDIR=${CMAKE_INSTALL_LIBDIR} -DBINDIR=${CMAKE_INSTALL_BINDIR} -DDATADIR=${CMAKE_INSTALL_DATADIR}
        -DSOVERSION=${_bpc_soversion} -DMODEL=${BPC_DATA_DIR}/test_model "-DGENERATOR=${CMAKE_GENERATOR}"
        -DCC=${CMAKE_C_COMPILER} -DCXX=${CMAKE_CXX_COMPILER} -P ${_pk})
      set_tests_properties(packaging_other_flavour PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2" TIMEOUT 1500)
    endif()
  endif()
  if(BPC_SHARED_TARGET)
    add_test(NAME shared_exports COMMAND ${CMAKE_COMMAND} -DCASE=exports -DLIB=$<TARGET_FILE:${BPC_SHARED_TARGET}>
      -DSRC=${PROJECT_SOURCE_DIR} -P ${_pk})
    # the allocator hook, from C89, against the shared library
    add_executable(bpc_c_alloc_test test_c_alloc.c)
    target_link_libraries(bpc_c_alloc_test PRIVATE ${BPC_SHARED_TARGET})
    set_target_properties(bpc_c_alloc_test PROPERTIES C_STANDARD 90 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
    target_compile_options(bpc_c_alloc_test PRIVATE -Wall -Wextra -pedantic -Werror)
    target_compile_definitions(bpc_c_alloc_test PRIVATE BPC_DATA_DIR="${BPC_DATA_DIR}")
    add_test(NAME c_api_alloc COMMAND bpc_c_alloc_test)
    set_tests_properties(c_api_alloc PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")
  endif()
  if(NOT BUILD_SHARED_LIBS)
    add_executable(bpc_c_alloc_static_test test_c_alloc.c)
    target_link_libraries(bpc_c_alloc_static_test PRIVATE bpc)
    set_target_properties(bpc_c_alloc_static_test PROPERTIES C_STANDARD 90 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
      LINKER_LANGUAGE CXX)
    target_compile_options(bpc_c_alloc_static_test PRIVATE -Wall -Wextra -pedantic -Werror)
    target_compile_definitions(bpc_c_alloc_static_test PRIVATE BPC_DATA_DIR="${BPC_DATA_DIR}" BPC_EXPECT_STATIC=1)
    add_test(NAME c_api_alloc_static COMMAND bpc_c_alloc_static_test)
    set_tests_properties(c_api_alloc_static PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=1")
  endif()
  # the engine hooks of the C API, from C89
  add_executable(bpc_c_hooks_test test_c_hooks.c)
  target_link_libraries(bpc_c_hooks_test PRIVATE bpc)
  set_target_properties(bpc_c_hooks_test PROPERTIES C_STANDARD 90 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
    LINKER_LANGUAGE CXX)
  target_compile_options(bpc_c_hooks_test PRIVATE -Wall -Wextra -pedantic -Werror)
  target_compile_definitions(bpc_c_hooks_test PRIVATE BPC_DATA_DIR="${BPC_DATA_DIR}")
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/c_hooks)
  add_test(NAME c_api_hooks COMMAND bpc_c_hooks_test WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/c_hooks)
  set_tests_properties(c_api_hooks PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2;BPC_MODEL_DIR=${BPC_DATA_DIR}/test_model")
  # the code blocks of docs/api.md compile against the headers
  get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
  get_target_property(_json_inc nlohmann_json::nlohmann_json INTERFACE_INCLUDE_DIRECTORIES)
  add_test(NAME docs_api_blocks COMMAND ${CMAKE_COMMAND} -DDOC=${PROJECT_SOURCE_DIR}/docs/api.md
    -DSRC=${PROJECT_SOURCE_DIR} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/docs_blocks -DCC=${CMAKE_C_COMPILER}
    -DCXX=${CMAKE_CXX_COMPILER} "-DINCLUDES=${_eigen_inc}\;${_json_inc}" -P ${CMAKE_CURRENT_SOURCE_DIR}/test_docs.cmake)
  add_test(NAME packaging_subproject COMMAND ${CMAKE_COMMAND} -DCASE=subproject -DSRC=${PROJECT_SOURCE_DIR}
    -DWORK=${CMAKE_CURRENT_BINARY_DIR}/subproject -DCC=${CMAKE_C_COMPILER} -DCXX=${CMAKE_CXX_COMPILER} -P ${_pk})
  add_test(NAME c_header_strict COMMAND ${CMAKE_COMMAND} -DCASE=header -DSRC=${PROJECT_SOURCE_DIR}
    -DWORK=${CMAKE_CURRENT_BINARY_DIR}/header_check -DCC=${CMAKE_C_COMPILER} -P ${_pk})
endif()
