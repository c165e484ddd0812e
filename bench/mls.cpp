// Cost of mls_shape (method-notes §3.3, quadratic centred basis, support 2.5 dx) evaluated at every particle
// of a jittered lattice, with and without the derivatives (d/dx, d/dy, Laplacian). One thread; the neighbour
// lists are built once outside the timed loop, the gather of the offsets x_j - x_i (the particle itself
// first, offset 0, then its neighbours) is timed with the evaluation.
//
// Counters: eval_time = CPU time per evaluation (one particle), stencil = mean number of nodes passed,
// fallbacks = evaluations that did not use the quadratic basis (edge particles with a thin stencil).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include "mlpgr/mls.hpp"

namespace {

using mlpgr::Vec2;

constexpr double kDx = 1.0;
constexpr double kSupport = 2.5 * kDx;
constexpr double kJitter = 0.15;  // +-15 % of dx per axis, as in the validation set-up

/// A side x side jittered lattice and its neighbour lists (CSR, self excluded, |x_j - x_i| < h).
struct Lattice {
  std::vector<Vec2> position;
  std::vector<std::int64_t> start{0};
  std::vector<std::int32_t> neighbour;
};

/// Neighbours from the lattice indices: a node moves at most kJitter dx per axis, so any node within h of
/// node (a, b) has lattice indices within ceil(h / dx + 2 kJitter) steps. No brute force, no cell list
/// needed.
std::unique_ptr<Lattice> make_lattice(int side) {
  auto lat = std::make_unique<Lattice>();
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> jitter(-kJitter * kDx, kJitter * kDx);
  const std::size_t n = static_cast<std::size_t>(side) * side;
  lat->position.reserve(n);
  for (int b = 0; b < side; ++b) {
    for (int a = 0; a < side; ++a) {
      const double jx = jitter(rng);
      const double jy = jitter(rng);
      lat->position.emplace_back(a * kDx + jx, b * kDx + jy);
    }
  }
  const int reach = static_cast<int>(std::ceil(kSupport / kDx + 2.0 * kJitter));
  lat->start.reserve(n + 1);
  lat->neighbour.reserve(n * 24);
  for (int b = 0; b < side; ++b) {
    for (int a = 0; a < side; ++a) {
      const std::size_t i = static_cast<std::size_t>(b) * side + a;
      for (int bb = std::max(0, b - reach); bb <= std::min(side - 1, b + reach); ++bb) {
        for (int aa = std::max(0, a - reach); aa <= std::min(side - 1, a + reach); ++aa) {
          const std::size_t j = static_cast<std::size_t>(bb) * side + aa;
          if (j != i && (lat->position[j] - lat->position[i]).norm() < kSupport) {
            lat->neighbour.push_back(static_cast<std::int32_t>(j));
          }
        }
      }
      lat->start.push_back(static_cast<std::int64_t>(lat->neighbour.size()));
    }
  }
  return lat;
}

const Lattice& lattice(int side) {
  static std::map<int, std::unique_ptr<Lattice>> cache;
  auto& slot = cache[side];
  if (!slot) slot = make_lattice(side);
  return *slot;
}

void run(benchmark::State& state, bool derivatives) {
  const int side = static_cast<int>(state.range(0));
  const Lattice& lat = lattice(side);
  const std::size_t n = lat.position.size();
  std::vector<Vec2> offsets;
  std::vector<double> phi, dx, dy, lap;
  offsets.reserve(64);
  for (auto* v : {&phi, &dx, &dy, &lap}) v->resize(64);
  const mlpgr::MlsOptions options;
  std::int64_t fallbacks = 0;
  for (auto _ : state) {
    fallbacks = 0;
    double checksum = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      offsets.clear();
      offsets.push_back(Vec2::Zero());  // the node at the evaluation point is part of its own MLS support
      for (std::int64_t k = lat.start[i]; k < lat.start[i + 1]; ++k) {
        offsets.push_back(lat.position[lat.neighbour[k]] - lat.position[i]);
      }
      const std::size_t m = offsets.size();
      const std::span<double> p(phi.data(), m);
      const mlpgr::MlsReport r =
          derivatives ? mlpgr::mls_shape(offsets, kSupport, options, p, std::span<double>(dx.data(), m),
                                         std::span<double>(dy.data(), m), std::span<double>(lap.data(), m))
                      : mlpgr::mls_shape(offsets, kSupport, options, p);
      if (r.basis != mlpgr::MlsBasis::quadratic) ++fallbacks;
      checksum += p[0] + (derivatives ? lap[0] : 0.0);
    }
    benchmark::DoNotOptimize(checksum);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * static_cast<std::int64_t>(n));
  state.counters["particles"] = static_cast<double>(n);
  state.counters["stencil"] = 1.0 + static_cast<double>(lat.neighbour.size()) / static_cast<double>(n);
  state.counters["fallbacks"] = static_cast<double>(fallbacks);
  state.counters["eval_time"] = benchmark::Counter(
      static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

void BM_MlsShape(benchmark::State& state) { run(state, false); }
void BM_MlsShapeWithDerivatives(benchmark::State& state) { run(state, true); }

// side = 100, 316, 1000: N = 1e4, ~1e5, 1e6 particles.
BENCHMARK(BM_MlsShape)->Arg(100)->Arg(316)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MlsShapeWithDerivatives)->Arg(100)->Arg(316)->Arg(1000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
