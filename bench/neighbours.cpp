// Cost of the neighbour search (engine/src/neighbours.cpp) per particle, on a jittered square lattice of
// spacing dx in the unit square with the MLS support radius 2.5 dx (../shared/method/method-notes.md,
// "r_s ~ 2.5 dx"), about 19.6 neighbours per particle. The cell list is O(N), so the time per particle
// should be about the same at N = 1e4 and 1e6.
// BM_FindNeighbours*: CellList::build + find_neighbours into reused storage (the per-step cost);
// BM_FindNeighboursFresh*: one allocating find_neighbours call; BM_CellListBuild: the binning alone.
//
// Counters: ns_per_particle (wall time / N / iterations), neighbours_per_particle; items_per_second
// counts particles. Threads: whatever OMP_NUM_THREADS gives (reported as the "threads" counter).
#include <benchmark/benchmark.h>
#include <omp.h>

#include <cmath>
#include <random>
#include <vector>

#include "mlpgr/neighbours.hpp"

namespace {

struct Lattice {
  std::vector<mlpgr::Vec2> points;
  double dx = 0.0;
};

// Row-major lattice of side round(sqrt(n)) with each point moved uniformly by up to 0.2 dx per axis, so
// distances are generic (no ties) but the density stays uniform.
Lattice jittered_lattice(std::int64_t n) {
  const auto side = static_cast<std::int64_t>(std::llround(std::sqrt(static_cast<double>(n))));
  Lattice l;
  l.dx = 1.0 / static_cast<double>(side);
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> jitter(-0.2, 0.2);
  l.points.reserve(static_cast<std::size_t>(side * side));
  for (std::int64_t j = 0; j < side; ++j) {
    for (std::int64_t i = 0; i < side; ++i) {
      l.points.emplace_back((static_cast<double>(i) + 0.5 + jitter(rng)) * l.dx,
                            (static_cast<double>(j) + 0.5 + jitter(rng)) * l.dx);
    }
  }
  return l;
}

mlpgr::Domain unit_square(bool periodic_x) {
  mlpgr::Domain d;
  d.min = mlpgr::Vec2(0.0, 0.0);
  d.max = mlpgr::Vec2(1.0, 1.0);
  d.periodic_x = periodic_x;
  return d;
}

void set_per_particle_counters(benchmark::State& state, std::size_t n) {
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(n));
  // Rate of particles, inverted: seconds per particle, printed in ns.
  state.counters["ns_per_particle"] =
      benchmark::Counter(static_cast<double>(n) * 1e-9,
                         benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["threads"] = omp_get_max_threads();
}

// Build + query as one find_neighbours call that allocates its cell list and its result (the
// first step of a run). At 1e6 particles the ~90 MB of fresh lists are above glibc's mmap threshold,
// so this also pays one page fault per 4 kB page on every call.
void fresh_bench(benchmark::State& state, bool periodic_x) {
  const Lattice l = jittered_lattice(state.range(0));
  const mlpgr::Domain d = unit_square(periodic_x);
  const double radius = 2.5 * l.dx;
  std::size_t pairs = 0;
  for (auto _ : state) {
    const mlpgr::NeighbourList nl = mlpgr::find_neighbours(l.points, d, radius);
    pairs = nl.indices.size();
    benchmark::DoNotOptimize(nl.indices.data());
  }
  set_per_particle_counters(state, l.points.size());
  state.counters["neighbours_per_particle"] =
      static_cast<double>(pairs) / static_cast<double>(l.points.size());
}

// Build + query every iteration into a cell list and lists kept from the previous iteration, as the
// time stepper does every step.
void reused_bench(benchmark::State& state, bool periodic_x) {
  const Lattice l = jittered_lattice(state.range(0));
  const mlpgr::Domain d = unit_square(periodic_x);
  const double radius = 2.5 * l.dx;
  mlpgr::CellList cells(d, radius);
  mlpgr::NeighbourList nl;
  cells.build(l.points);  // warm-up: the storage exists before timing starts
  mlpgr::find_neighbours(cells, l.points, radius, nl);
  for (auto _ : state) {
    cells.build(l.points);
    mlpgr::find_neighbours(cells, l.points, radius, nl);
    benchmark::DoNotOptimize(nl.indices.data());
  }
  set_per_particle_counters(state, l.points.size());
  state.counters["neighbours_per_particle"] =
      static_cast<double>(nl.indices.size()) / static_cast<double>(l.points.size());
}

void BM_FindNeighbours(benchmark::State& state) { reused_bench(state, false); }
void BM_FindNeighboursPeriodicX(benchmark::State& state) { reused_bench(state, true); }
void BM_FindNeighboursFresh(benchmark::State& state) { fresh_bench(state, false); }
void BM_FindNeighboursFreshPeriodicX(benchmark::State& state) { fresh_bench(state, true); }

// The binning alone (CellList::build), the serial part of find_neighbours.
void BM_CellListBuild(benchmark::State& state) {
  const Lattice l = jittered_lattice(state.range(0));
  mlpgr::CellList cells(unit_square(false), 2.5 * l.dx);
  for (auto _ : state) {
    cells.build(l.points);
    benchmark::ClobberMemory();
  }
  set_per_particle_counters(state, l.points.size());
}

void sizes(benchmark::internal::Benchmark* b) {
  b->Arg(10'000)->Arg(100'000)->Arg(1'000'000)->Unit(benchmark::kMillisecond)->UseRealTime();
}
BENCHMARK(BM_FindNeighbours)->Apply(sizes);
BENCHMARK(BM_FindNeighboursPeriodicX)->Apply(sizes);
BENCHMARK(BM_FindNeighboursFresh)->Apply(sizes);
BENCHMARK(BM_FindNeighboursFreshPeriodicX)->Apply(sizes);
BENCHMARK(BM_CellListBuild)->Apply(sizes);

}  // namespace

BENCHMARK_MAIN();
