cmake_minimum_required(VERSION 3.25)
project(mlpgr VERSION 0.1.0 LANGUAGES C CXX)  # C: FindHDF5's C component needs it

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

option(MLPGR_WERROR "Treat warnings as errors (scripts/test.sh and CI turn this on)" OFF)
option(MLPGR_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MLPGR_BUILD_TESTS "Build the tests" ON)
option(MLPGR_BUILD_BENCH "Build the Google Benchmark cases" ON)

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bin")

add_compile_options(-Wall -Wextra)
if(MLPGR_WERROR)
  add_compile_options(-Werror)
endif()
if(MLPGR_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED CONFIG)
find_package(SuiteSparseLegacy REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
set(HDF5_PREFER_PARALLEL OFF)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 2.1 REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)
find_package(VTK 9.1 REQUIRED COMPONENTS CommonCore CommonDataModel IOXML)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CERF REQUIRED IMPORTED_TARGET libcerf)
find_path(VALIJSON_INCLUDE_DIR valijson/schema.hpp REQUIRED)

# Version and git commit, for --version and the files we write: at configure time, and again at
# every build (cmake/version.cmake).
set(MLPGR_VERSION_SOURCE "${CMAKE_CURRENT_SOURCE_DIR}")
set(MLPGR_VERSION_IN "${CMAKE_CURRENT_SOURCE_DIR}/cmake/version.hpp.in")
set(MLPGR_VERSION_OUT "${CMAKE_BINARY_DIR}/generated/mlpgr/version.hpp")
include(cmake/version.cmake)
add_custom_target(mlpgr_version ALL
                  COMMAND ${CMAKE_COMMAND} -DMLPGR_VERSION_SOURCE=${MLPGR_VERSION_SOURCE} -DMLPGR_VERSION_IN=${MLPGR_VERSION_IN}
                          -DMLPGR_VERSION_OUT=${MLPGR_VERSION_OUT} -DPROJECT_VERSION=${PROJECT_VERSION}
                          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/version.cmake
                  BYPRODUCTS "${MLPGR_VERSION_OUT}"
                  VERBATIM)

add_subdirectory(engine)
add_dependencies(mlpgr_engine mlpgr_version)
add_subdirectory(runner)
add_subdirectory(postproc)

if(MLPGR_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED CONFIG)
  add_subdirectory(tests)
endif()
if(MLPGR_BUILD_BENCH)
  find_package(benchmark REQUIRED CONFIG)
  add_subdirectory(bench)
endif()
