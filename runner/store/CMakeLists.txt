# mlpgr_store: the HDF5 layout of snapshots and checkpoints (docs/formats.md), written by the runner and
# read by postproc. HDF5's C API only.
file(GLOB MLPGR_STORE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(mlpgr_store STATIC ${MLPGR_STORE_SOURCES})
target_include_directories(mlpgr_store PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}")
if(TARGET hdf5::hdf5)
  target_link_libraries(mlpgr_store PUBLIC mlpgr_engine hdf5::hdf5)
else()
  target_include_directories(mlpgr_store SYSTEM PUBLIC ${HDF5_C_INCLUDE_DIRS})
  target_compile_definitions(mlpgr_store PUBLIC ${HDF5_C_DEFINITIONS})
  target_link_libraries(mlpgr_store PUBLIC mlpgr_engine ${HDF5_C_LIBRARIES})
endif()
set(MLPGR_STORE_LIB mlpgr_store PARENT_SCOPE)

# tests/runner/store.cpp becomes test_runner_store (tests/CMakeLists.txt), defined after this directory;
# link it to the store here, at the end of the configure step, whatever MLPGR_TEST_LIBS_runner holds.
function(_mlpgr_store_test_link)
  if(TARGET test_runner_store)
    target_link_libraries(test_runner_store PRIVATE mlpgr_store)
  endif()
endfunction()
cmake_language(DEFER DIRECTORY "${PROJECT_SOURCE_DIR}" CALL _mlpgr_store_test_link)

# A stand-alone build of the same tests, for working on the store without the rest of tests/runner.
option(MLPGR_STORE_SELFTEST "Build store_selftest from tests/runner/store.cpp" OFF)
if(MLPGR_STORE_SELFTEST)
  find_package(GTest REQUIRED CONFIG)
  add_executable(store_selftest "${PROJECT_SOURCE_DIR}/tests/runner/store.cpp")
  target_link_libraries(store_selftest PRIVATE mlpgr_store GTest::gtest_main)
  target_compile_definitions(store_selftest PRIVATE
    MLPGR_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared" MLPGR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
