# cmake/install.cmake - install and export rules (included from the top-level CMakeLists.txt when BPC_INSTALL).
#
#   PREFIX/include/bpc/...                     the C header bpc.h and the C++ headers
#   PREFIX/lib/libbpc.a | libbpc.so.0.1.0      the library (BUILD_SHARED_LIBS), soname libbpc.so.0
#   PREFIX/lib/cmake/bpc/                      bpcConfig.cmake, bpcConfigVersion.cmake, bpcTargets.cmake:
#                                              find_package(bpc CONFIG) -> bpc::bpc (the library) and
#                                              bpc::headers (the header-only C++ modules)
#   PREFIX/lib/pkgconfig/bpc.pc                pkg-config --cflags --libs bpc (add --static for libbpc.a)
#   PREFIX/bin/bpc                             the CLI (BPC_BUILD_TOOLS)
#   PREFIX/share/bpc/model/                    the default model (data/model, without its training logs and
#                                              figures), found by the CLI relative to its own location
# Components: Runtime (the shared library, CLI, model), Development (headers, archive, CMake / pkg-config).
include(CMakePackageConfigHelpers)

set(BPC_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/bpc CACHE STRING "Where bpcConfig.cmake is installed")
set(BPC_INSTALL_MODEL ON CACHE BOOL "Install data/model as PREFIX/share/bpc/model")

install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/bpc DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT Development
        FILES_MATCHING PATTERN "*.h" PATTERN "*.hpp")
install(TARGETS bpc bpc_headers EXPORT bpcTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT Development
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT Runtime NAMELINK_COMPONENT Development
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT Runtime
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT bpcTargets NAMESPACE bpc:: DESTINATION ${BPC_INSTALL_CMAKEDIR} COMPONENT Development)
# The same targets for a build tree used without installing (CMAKE_PREFIX_PATH=<build>).
export(EXPORT bpcTargets NAMESPACE bpc:: FILE ${PROJECT_BINARY_DIR}/bpcTargets.cmake)

if(BUILD_SHARED_LIBS)
  set(BPC_CONFIG_STATIC OFF)
else()
  set(BPC_CONFIG_STATIC ON)
endif()
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/bpcConfig.cmake.in ${PROJECT_BINARY_DIR}/bpcConfig.cmake
                              INSTALL_DESTINATION ${BPC_INSTALL_CMAKEDIR}
                              PATH_VARS CMAKE_INSTALL_INCLUDEDIR CMAKE_INSTALL_DATADIR)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/bpcConfigVersion.cmake VERSION ${PROJECT_VERSION}
                                 COMPATIBILITY SameMinorVersion)  # 0.x: minor versions may break the API
install(FILES ${PROJECT_BINARY_DIR}/bpcConfig.cmake ${PROJECT_BINARY_DIR}/bpcConfigVersion.cmake
        DESTINATION ${BPC_INSTALL_CMAKEDIR} COMPONENT Development)

# pkg-config: the C API. libbpc.a needs the C++ runtime, OpenMP and zlib at link time: Libs.private
# (pkg-config --static) for a shared install, Libs for a static one.
set(_bpc_pc_private "")
foreach(_lib IN LISTS OpenMP_CXX_LIB_NAMES)
  string(APPEND _bpc_pc_private " -l${_lib}")
endforeach()
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  string(APPEND _bpc_pc_private " -lc++ -lm")
else()
  string(APPEND _bpc_pc_private " -lstdc++ -lm")
endif()
if(BUILD_SHARED_LIBS)
  set(BPC_PC_LIBS "-L\${libdir} -lbpc")
  set(BPC_PC_LIBS_PRIVATE "${_bpc_pc_private}")
  set(BPC_PC_CFLAGS "-I\${includedir} -DBPC_SHARED")
else()
  set(BPC_PC_LIBS "-L\${libdir} -lbpc${_bpc_pc_private}")
  set(BPC_PC_LIBS_PRIVATE "")
  set(BPC_PC_CFLAGS "-I\${includedir}")
endif()
if(IS_ABSOLUTE "${CMAKE_INSTALL_LIBDIR}")
  set(BPC_PC_LIBDIR "${CMAKE_INSTALL_LIBDIR}")
else()
  set(BPC_PC_LIBDIR "\${prefix}/${CMAKE_INSTALL_LIBDIR}")
endif()
if(IS_ABSOLUTE "${CMAKE_INSTALL_INCLUDEDIR}")
  set(BPC_PC_INCLUDEDIR "${CMAKE_INSTALL_INCLUDEDIR}")
else()
  set(BPC_PC_INCLUDEDIR "\${prefix}/${CMAKE_INSTALL_INCLUDEDIR}")
endif()
configure_file(${CMAKE_CURRENT_LIST_DIR}/bpc.pc.in ${PROJECT_BINARY_DIR}/bpc.pc @ONLY)
# ${pcfiledir}-relative prefix: the installed prefix can be moved (lib/pkgconfig -> ../..).
install(FILES ${PROJECT_BINARY_DIR}/bpc.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT Development)

if(BPC_BUILD_TOOLS)
  install(TARGETS bpc_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT Runtime)
endif()
if(BPC_INSTALL_MODEL AND EXISTS ${PROJECT_SOURCE_DIR}/data/model/model.json)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/data/model/ DESTINATION ${CMAKE_INSTALL_DATADIR}/bpc/model
          COMPONENT Runtime PATTERN "training_logs" EXCLUDE PATTERN "figures" EXCLUDE)
endif()
