# Reference solutions and the other reusable pieces of the postprocessor (run-directory access, metrics,
# interface reconstruction, VTK output, CSV comparison), so the tests can link them without going through
# main(). Headers sit next to the sources and are included by file name ("reference.hpp").
file(GLOB MLPGR_POSTPROC_LIB_SOURCES CONFIGURE_DEPENDS
     "${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/lib/*.c")
add_library(mlpgr_postproc_lib STATIC ${MLPGR_POSTPROC_LIB_SOURCES})
target_include_directories(mlpgr_postproc_lib PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/lib")
# libcerf is C99 (double _Complex); only lib/faddeeva.c includes <cerf.h>.
target_link_libraries(mlpgr_postproc_lib PUBLIC mlpgr_store mlpgr_engine nlohmann_json::nlohmann_json
                      ${VTK_LIBRARIES} PRIVATE PkgConfig::CERF)
vtk_module_autoinit(TARGETS mlpgr_postproc_lib MODULES ${VTK_LIBRARIES})

file(GLOB MLPGR_POSTPROC_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_executable(mlpgr-postproc ${MLPGR_POSTPROC_SOURCES})
target_link_libraries(mlpgr-postproc PRIVATE mlpgr_postproc_lib mlpgr_engine CLI11::CLI11)
# `plot` runs this script (found next to the sources unless MLPGR_PLOT_SCRIPT is set at run time).
target_compile_definitions(mlpgr-postproc PRIVATE MLPGR_PLOT_SCRIPT_DEFAULT="${CMAKE_CURRENT_SOURCE_DIR}/plot.py")
vtk_module_autoinit(TARGETS mlpgr-postproc MODULES ${VTK_LIBRARIES})

# What the postproc tests link: the library, and the path of the program for the command-line tests
# (MLPGR_POSTPROC_EXE), which must be built before them.
add_library(mlpgr_postproc_testenv INTERFACE)
target_link_libraries(mlpgr_postproc_testenv INTERFACE mlpgr_postproc_lib)
target_compile_definitions(mlpgr_postproc_testenv INTERFACE MLPGR_POSTPROC_EXE="$<TARGET_FILE:mlpgr-postproc>")
add_dependencies(mlpgr_postproc_testenv mlpgr-postproc)
set(MLPGR_TEST_LIBS_postproc mlpgr_postproc_testenv PARENT_SCOPE)
