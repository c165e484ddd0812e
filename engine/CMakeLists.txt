# One file per idea of the method (../shared/style.md); every .cpp under src/ belongs to the library.
file(GLOB MLPGR_ENGINE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp")
add_library(mlpgr_engine STATIC ${MLPGR_ENGINE_SOURCES})
target_include_directories(mlpgr_engine PUBLIC include "${CMAKE_BINARY_DIR}/generated")
target_link_libraries(mlpgr_engine PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX PRIVATE SuiteSparse::UMFPACK)
# The MLS and WLS lanes (detail::mls_quadratic_lanes, detail::wls_quadratic_lanes) vectorise only
# when sqrt need not set errno and a comparison may be evaluated unconditionally (no trapping floating
# point). Neither changes a value (no reassociation, no reciprocals, signed zeros and NaN kept), so
# the bytes do not change. -ffp-contract=off keeps the AVX2 / AVX-512F versions of the lanes
# (target_clones in mls.cpp and wls.cpp) from fusing a * b + c into one rounding, so every version
# gives the baseline's bytes.
set_source_files_properties(src/mls.cpp src/wls.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math;-ffp-contract=off")
