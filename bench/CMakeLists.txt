file(GLOB _sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
foreach(src IN LISTS _sources)
  get_filename_component(name "${src}" NAME_WE)
  add_executable(bench_${name} "${src}")
  target_link_libraries(bench_${name} PRIVATE mlpgr_engine benchmark::benchmark)
  set_target_properties(bench_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/bench")
endforeach()
# bench_solve captures the pressure system of a step by wrapping the engine's solve_linear
# (mangled name: mlpgr::solve_linear(SparseMatrix&, VectorXd&, VectorXd&, const SolverOptions&)).
target_link_options(bench_solve PRIVATE
  "LINKER:--wrap=_ZN5mlpgr12solve_linearERN5Eigen12SparseMatrixIdLi1EiEERNS0_6MatrixIdLin1ELi1ELi0ELin1ELi1EEES6_RKNS_13SolverOptionsE")
