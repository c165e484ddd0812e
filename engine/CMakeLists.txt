# One file per idea of the method (../shared/style.md); every .cpp under src/ belongs to the library.
file(GLOB MLPGR_ENGINE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(mlpgr_engine STATIC ${MLPGR_ENGINE_SOURCES})
target_include_directories(mlpgr_engine PUBLIC include "${CMAKE_BINARY_DIR}/generated")
target_link_libraries(mlpgr_engine PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX PRIVATE SuiteSparse::UMFPACK)
