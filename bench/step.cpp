// Per-step wall time of Simulation::step (the projection method of seed Eqs. 3-6 with the MLPG_R
// pressure equation) on a realistic single-phase case, for issue 3's "Performance" section:
// N ~ 1e3, 1e4, 1e5 fluid particles on 1 and 2 OpenMP threads, with the pressure solver as the
// third argument (benchmark arguments {N, threads, solver}; solver 0 = the iterative solver, the
// default: GMRES(100) with a smoothed-aggregation AMG preconditioner since the performance work of
// issue 3 (BiCGSTAB + ILUT before), here without its UMFPACK fallback so that its own cost and
// failures show; 1 = UMFPACK).
//
// Case: the unit box [0,1]^2 with no-slip walls on all four sides, one fluid (rho = 1, mu = 1e-3)
// under gravity g = (0, -9.81), started with the divergence-free vortex
//   u = sin(pi x) cos(pi y), v = -cos(pi x) sin(pi y)
// (Taylor & Green 1937 with wavelength 2), which has zero normal velocity on every side of the box,
// so the pressure solve has a real dynamic part on top of the hydrostatic one. The spacing is
// dx = 1 / (side + 1) with side = round(sqrt(N)): the walled lattice then holds side^2 fluid
// particles (1024, 10 000, 99 856). Time step from the default limits (CFL 0.25 with |u|max = 1
// dominates at all three N).
//
// Method options are the engine's defaults (nodal centre term since 3cb9aad, support 2.5 dx,
// R_I = 0.5 dx, 8 quadrature points).
//
// Each size is built once and advanced kWarmupSteps steps with the default solver (with its UMFPACK
// fallback), which leaves a converged previous pressure as the warm start, then one more step with
// the solver under test. Each benchmark run copies that state, sets the thread count and times
// `iterations` further steps; the timed steps are the same for both thread counts (the stepper is
// deterministic). A NumericalError (e.g. BiCGSTAB not converging) skips the benchmark
// with the engine's message instead of aborting the run.
//
// Counters (means per step, ms): neighbours, viscous, assembly (the MLPG_R rows with their MLS,
// and building the sparse matrix), mls (the MLS part of assembly: StepTimings::mls), solve,
// correction, rest = total - the parts (the interface identification with two fluids); also iterations (Krylov iterations per step, 0 for UMFPACK), particles (fluid),
// unknowns, threads.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <cstdint>
#include <exception>
#include <map>
#include <memory>
#include <string>
#include <utility>

#include "mlpgr/simulation.hpp"
#include "vortex_box.hpp"

namespace {

using mlpgr::CaseSpec;
using mlpgr::Simulation;

using bench::kWarmupSteps;
using bench::vortex_box;

mlpgr::LinearSolverKind solver_of(std::int64_t arg) {
  return arg == 0 ? mlpgr::LinearSolverKind::gmres_amg : mlpgr::LinearSolverKind::umfpack;
}

struct Prepared {
  CaseSpec spec;  ///< with the solver under test, without the BiCGSTAB -> UMFPACK fallback
  mlpgr::State state;
  std::int64_t fluid_particles = 0;
  std::string error;  ///< set when the solver's first step failed
};

/// The case of size N after kWarmupSteps default steps and one step with `solver`, built once per
/// (N, solver), on 2 threads (the steps do not depend on the thread count).
const Prepared& prepared(std::int64_t n, std::int64_t solver) {
  static std::map<std::int64_t, std::unique_ptr<Simulation>> base;
  static std::map<std::pair<std::int64_t, std::int64_t>, std::unique_ptr<Prepared>> cache;
  auto& slot = cache[{n, solver}];
  if (slot) return *slot;
  omp_set_num_threads(2);
  auto& sim = base[n];
  if (!sim) {
    CaseSpec spec = vortex_box(n);
    sim = std::make_unique<Simulation>(spec, Simulation::initial_state(spec));
    for (int s = 0; s < kWarmupSteps; ++s) sim->step();
  }
  auto p = std::make_unique<Prepared>();
  p->spec = sim->spec();
  p->spec.method.solver = solver_of(solver);
  // With the fallback a failed iterative step would cost its 2000 iterations plus a UMFPACK solve
  // and still count as a success; without it the failure is reported (SkipWithError below).
  p->spec.method.solver_fallback = false;
  p->fluid_particles = sim->diagnostics().particles_per_fluid.at(0);
  Simulation first(p->spec, sim->state());
  try {
    first.step();
  } catch (const std::exception& e) {
    p->error = e.what();
  }
  p->state = first.state();
  slot = std::move(p);
  return *slot;
}

void BM_Step(benchmark::State& state) {
  const std::int64_t n = state.range(0);
  const int threads = static_cast<int>(state.range(1));
  const Prepared& p = prepared(n, state.range(2));
  if (!p.error.empty()) state.SkipWithError(p.error.c_str());  // the loop below is then not entered
  omp_set_num_threads(threads);
  Simulation sim(p.spec, p.state);

  double neighbours = 0, viscous = 0, assembly = 0, mls = 0, solve = 0, correction = 0, rest = 0, total = 0;
  double iterations = 0;
  std::int64_t unknowns = 0;
  for (auto _ : state) {
    const mlpgr::StepReport* r = nullptr;
    try {
      r = &sim.step();
    } catch (const std::exception& e) {
      state.SkipWithError(e.what());
      break;
    }
    const auto& t = r->timings;
    neighbours += t.neighbours;
    viscous += t.viscous;
    assembly += t.mls + t.assembly;
    mls += t.mls;
    solve += t.solve;
    correction += t.correction;
    rest += t.total - (t.neighbours + t.viscous + t.mls + t.assembly + t.solve + t.correction);
    total += t.total;
    iterations += r->solve.iterations;
    unknowns = r->unknowns;
  }
  if (state.error_occurred()) return;
  const auto avg_ms = [](double seconds) { return benchmark::Counter(1e3 * seconds, benchmark::Counter::kAvgIterations); };
  state.counters["neighbours_ms"] = avg_ms(neighbours);
  state.counters["viscous_ms"] = avg_ms(viscous);
  state.counters["assembly_ms"] = avg_ms(assembly);
  state.counters["mls_ms"] = avg_ms(mls);
  state.counters["solve_ms"] = avg_ms(solve);
  state.counters["correction_ms"] = avg_ms(correction);
  state.counters["rest_ms"] = avg_ms(rest);
  state.counters["total_ms"] = avg_ms(total);
  state.counters["iterations"] = benchmark::Counter(iterations, benchmark::Counter::kAvgIterations);
  state.counters["particles"] = static_cast<double>(p.fluid_particles);
  state.counters["unknowns"] = static_cast<double>(unknowns);
  state.counters["threads"] = threads;
}

// Fixed step counts keep the whole run to a few minutes (at N = 1e5 a UMFPACK step takes ~10 s on
// an idle machine with the reference BLAS, an iterative step ~2-4 s), and keep every
// timed step before the time (t ~ 0.25, step 38 at N = 1e3) at which the Lagrangian particles have
// left the corners of the stagnation-point flow so thin that a wall particle's Neumann stencil
// becomes singular (NumericalError). Steps from t = 0: kWarmupSteps + 1 + iterations.
void sizes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"N", "threads", "solver"})->Unit(benchmark::kMillisecond)->UseRealTime();
}
BENCHMARK(BM_Step)->Apply(sizes)->ArgsProduct({{1'000}, {1, 2}, {1, 0}})->Iterations(20);
BENCHMARK(BM_Step)->Apply(sizes)->ArgsProduct({{10'000}, {1, 2}, {1, 0}})->Iterations(8);
BENCHMARK(BM_Step)->Apply(sizes)->ArgsProduct({{100'000}, {1, 2}, {1}})->Iterations(2);
BENCHMARK(BM_Step)->Apply(sizes)->ArgsProduct({{100'000}, {1, 2}, {0}})->Iterations(3);

}  // namespace

#include "allocator_main.hpp"
