// Wall time of solve_linear alone (GMRES(100) + AMG, the default) on the pressure system of the
// bench/step.cpp case, on 1 and 2 OpenMP threads: benchmark arguments {N, threads}.
//
// The system is the one Simulation::step hands to solve_linear in the step after
// bench::kWarmupSteps default steps: this binary is linked with `--wrap` on solve_linear
// (bench/CMakeLists.txt), so the engine's call goes through capture_and_solve below, which keeps a
// copy of the matrix, the right side and the warm start before it solves. Each benchmark iteration
// solves a fresh copy of that system (the copy is not timed). Counters: iterations, residual
// (relative, of the equilibrated system), unknowns, threads.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>

#include "mlpgr/linear_solver.hpp"
#include "mlpgr/simulation.hpp"
#include "vortex_box.hpp"

namespace {

struct System {
  mlpgr::SparseMatrix a;
  Eigen::VectorXd b, x;
};

System* capture_into = nullptr;  ///< set while the step whose system is wanted runs

}  // namespace

// mlpgr::solve_linear(SparseMatrix&, VectorXd&, VectorXd&, const SolverOptions&), mangled: the
// linker sends the engine's (and this file's) calls to __wrap_..., and __real_... is the engine's.
#define MLPGR_SOLVE_LINEAR _ZN5mlpgr12solve_linearERN5Eigen12SparseMatrixIdLi1EiEERNS0_6MatrixIdLin1ELi1ELi0ELin1ELi1EEES6_RKNS_13SolverOptionsE
#define MLPGR_CAT2(a, b) a##b
#define MLPGR_CAT(a, b) MLPGR_CAT2(a, b)
extern "C" mlpgr::SolveReport MLPGR_CAT(__real_, MLPGR_SOLVE_LINEAR)(mlpgr::SparseMatrix&, Eigen::VectorXd&, Eigen::VectorXd&,
                                                                       const mlpgr::SolverOptions&);
extern "C" mlpgr::SolveReport MLPGR_CAT(__wrap_, MLPGR_SOLVE_LINEAR)(mlpgr::SparseMatrix& a, Eigen::VectorXd& b,
                                                                       Eigen::VectorXd& x, const mlpgr::SolverOptions& o) {
  if (capture_into) *capture_into = System{a, b, x};
  return MLPGR_CAT(__real_, MLPGR_SOLVE_LINEAR)(a, b, x, o);
}

namespace {

/// The system of size N, built once (on 2 threads; the steps do not depend on the thread count).
const System& system_of(std::int64_t n) {
  static std::map<std::int64_t, std::unique_ptr<System>> cache;
  auto& slot = cache[n];
  if (slot) return *slot;
  omp_set_num_threads(2);
  const mlpgr::CaseSpec spec = bench::vortex_box(n);
  mlpgr::Simulation sim(spec, mlpgr::Simulation::initial_state(spec));
  for (int s = 0; s < bench::kWarmupSteps; ++s) sim.step();
  slot = std::make_unique<System>();
  capture_into = slot.get();
  sim.step();
  capture_into = nullptr;
  return *slot;
}

void BM_Solve(benchmark::State& state) {
  const System& s = system_of(state.range(0));
  omp_set_num_threads(static_cast<int>(state.range(1)));
  const mlpgr::SolverOptions options = mlpgr::solver_options(mlpgr::LinearSolverKind::gmres_amg);
  mlpgr::SolveReport report;
  for (auto _ : state) {
    System copy = s;
    const auto t0 = std::chrono::steady_clock::now();
    report = mlpgr::solve_linear(copy.a, copy.b, copy.x, options);
    const auto t1 = std::chrono::steady_clock::now();
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
    if (!report.ok) {
      state.SkipWithError(report.message.c_str());
      break;
    }
  }
  state.counters["iterations"] = report.iterations;
  state.counters["residual"] = report.residual;
  state.counters["unknowns"] = static_cast<double>(s.b.size());
  state.counters["threads"] = static_cast<double>(state.range(1));
}

BENCHMARK(BM_Solve)->ArgNames({"N", "threads"})->Unit(benchmark::kMillisecond)->UseManualTime()
    ->ArgsProduct({{10'000}, {1, 2}})->Iterations(10);
BENCHMARK(BM_Solve)->ArgNames({"N", "threads"})->Unit(benchmark::kMillisecond)->UseManualTime()
    ->ArgsProduct({{100'000}, {1, 2}})->Iterations(3);

}  // namespace

#include "allocator_main.hpp"
