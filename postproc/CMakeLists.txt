# Reference solutions and the other reusable pieces of the postprocessor, so the tests can link them
# without going through main(). Headers sit next to the sources and are included by file name
# ("reference.hpp").
file(GLOB MLPGR_POSTPROC_LIB_SOURCES CONFIGURE_DEPENDS
     "${CMAKE_CURRENT_SOURCE_DIR}/lib/*.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/lib/*.c")
add_library(mlpgr_postproc_lib STATIC ${MLPGR_POSTPROC_LIB_SOURCES})
target_include_directories(mlpgr_postproc_lib PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/lib")
# libcerf is C99 (double _Complex); only lib/faddeeva.c includes <cerf.h>.
target_link_libraries(mlpgr_postproc_lib PRIVATE mlpgr_engine PkgConfig::CERF)

add_executable(mlpgr-postproc src/main.cpp)
target_link_libraries(mlpgr-postproc PRIVATE mlpgr_postproc_lib mlpgr_engine CLI11::CLI11)

set(MLPGR_TEST_LIBS_postproc mlpgr_postproc_lib PARENT_SCOPE)
