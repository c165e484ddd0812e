#pragma once
/// The benchmarks' main: BENCHMARK_MAIN, with the allocator set first as mlpgr-runner sets it
/// (mlpgr/memory.hpp), so that the step times include the same page-fault cost as a run. Included
/// once, at the end of a benchmark source, instead of BENCHMARK_MAIN().
#include <benchmark/benchmark.h>

#include "mlpgr/memory.hpp"

int main(int argc, char** argv) {
  mlpgr::keep_freed_memory();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
