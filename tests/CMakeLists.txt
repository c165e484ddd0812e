# Each .cpp in a test folder is one GoogleTest executable; the folder name is its ctest label
# (unit, verification, smoke, runner, postproc), so `ctest -L unit` runs one group.
include(GoogleTest)
# One OpenMP thread per test unless the test asks for more (the thread-count tests call
# omp_set_num_threads, the smoke runs pass --threads 2), and threads that sleep at a barrier
# instead of spinning. ctest -j runs several tests at once, and with every test on all cores the
# OpenMP barriers of the small systems waited for threads the scheduler had given to another test:
# the gravity-driven channel took 367 s in a ctest -j2 against 28 s alone (2 threads) and 32 s on
# one thread beside a busy core (2026-12-25).
foreach(label IN ITEMS unit verification smoke runner postproc)
  file(GLOB _sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${label}/*.cpp")
  foreach(src IN LISTS _sources)
    get_filename_component(name "${src}" NAME_WE)
    set(target "test_${label}_${name}")
    add_executable(${target} "${src}")
    target_link_libraries(${target} PRIVATE mlpgr_engine GTest::gtest_main ${MLPGR_TEST_LIBS_${label}})
    target_compile_definitions(${target} PRIVATE
      MLPGR_SHARED_DIR="${CMAKE_SOURCE_DIR}/../shared" MLPGR_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
    set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/tests")
    gtest_discover_tests(${target} PROPERTIES LABELS ${label} ENVIRONMENT OMP_NUM_THREADS=1
                         ENVIRONMENT_MODIFICATION OMP_WAIT_POLICY=set:passive DISCOVERY_TIMEOUT 60)
  endforeach()
endforeach()

# The Slurm test (issue 9): a real single-node Slurm, started and stopped by the script itself. It
# needs root (it installs slurm-wlm and munge if missing); elsewhere, or with MLPGR_SKIP_SLURM=1, it
# exits 77 and ctest reports it as skipped.
add_test(NAME slurm_requeue_bit_exact
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/slurm/run.sh" "${CMAKE_BINARY_DIR}" "${CMAKE_SOURCE_DIR}")
set_tests_properties(slurm_requeue_bit_exact PROPERTIES LABELS slurm SKIP_RETURN_CODE 77 TIMEOUT 300 RUN_SERIAL TRUE)

# scripts/series_extrema.py (the extremes of the Hysing series in validate_report.py, bench_case.py
# and quickstart.sh) against exact answers, with Debian's Python.
add_test(NAME series_extrema COMMAND /usr/bin/python3 "${CMAKE_CURRENT_SOURCE_DIR}/scripts/series_extrema.py")
set_tests_properties(series_extrema PROPERTIES LABELS unit)
