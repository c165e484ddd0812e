# Debian 12's libsuitesparse-dev (5.12) ships neither CMake configs nor pkg-config files; this module
# finds the headers and libraries and defines SuiteSparse 7-style imported targets (SuiteSparse::UMFPACK ...).
find_path(SuiteSparse_INCLUDE_DIR NAMES umfpack.h PATH_SUFFIXES suitesparse)
set(_ss_libs umfpack cholmod amd camd colamd ccolamd suitesparseconfig)
set(_ss_vars)
foreach(_l IN LISTS _ss_libs)
  string(TOUPPER ${_l} _L)
  find_library(SuiteSparse_${_L}_LIBRARY NAMES ${_l})
  list(APPEND _ss_vars SuiteSparse_${_L}_LIBRARY)
endforeach()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(SuiteSparseLegacy REQUIRED_VARS SuiteSparse_INCLUDE_DIR ${_ss_vars})
if(SuiteSparseLegacy_FOUND)
  foreach(_l IN LISTS _ss_libs)
    string(TOUPPER ${_l} _L)
    if(NOT TARGET SuiteSparse::${_L})
      add_library(SuiteSparse::${_L} UNKNOWN IMPORTED)
      set_target_properties(SuiteSparse::${_L} PROPERTIES
        IMPORTED_LOCATION "${SuiteSparse_${_L}_LIBRARY}"
        INTERFACE_INCLUDE_DIRECTORIES "${SuiteSparse_INCLUDE_DIR}")
    endif()
  endforeach()
  set_property(TARGET SuiteSparse::UMFPACK APPEND PROPERTY INTERFACE_LINK_LIBRARIES
    SuiteSparse::AMD SuiteSparse::CHOLMOD SuiteSparse::SUITESPARSECONFIG)
  set_property(TARGET SuiteSparse::CHOLMOD APPEND PROPERTY INTERFACE_LINK_LIBRARIES
    SuiteSparse::AMD SuiteSparse::CAMD SuiteSparse::COLAMD SuiteSparse::CCOLAMD SuiteSparse::SUITESPARSECONFIG)
endif()
