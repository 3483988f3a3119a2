// Graph benchmarks on the real Matterport3D graphs (../shared/data/connectivity).
//   BM_LoadConnectivity: read + parse + build all 90 scans (scans/s).
//   BM_AllPairsShortestPaths: Boost Dijkstra from every viewpoint of all 90 scans (scans/s).
#include <benchmark/benchmark.h>

#include <memory>
#include <string>
#include <vector>

#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

const std::string kConnectivity = std::string(VLN_SHARED_DATA) + "/connectivity";

bool have_data(benchmark::State& state) {
  if (vln::io::exists(kConnectivity + "/scans.txt")) return true;
  state.SkipWithError("real data not found at ../shared/data/connectivity");
  return false;
}

void BM_LoadConnectivity(benchmark::State& state) {
  if (!have_data(state)) return;
  std::size_t scans = 0;
  for (auto _ : state) {
    vln::graph::NavGraphSet set(kConnectivity);
    for (const auto& scan : set.scans()) benchmark::DoNotOptimize(set.scan(scan).size());
    scans += set.scans().size();
  }
  state.counters["scans/s"] =
      benchmark::Counter(static_cast<double>(scans), benchmark::Counter::kIsRate);
  state.SetItemsProcessed(static_cast<std::int64_t>(scans));
}
BENCHMARK(BM_LoadConnectivity)->Unit(benchmark::kMillisecond);

void BM_AllPairsShortestPaths(benchmark::State& state) {
  if (!have_data(state)) return;
  std::size_t scans = 0;
  for (auto _ : state) {
    state.PauseTiming();  // fresh graphs: APSP is computed once per graph
    auto set = std::make_unique<vln::graph::NavGraphSet>(kConnectivity);
    for (const auto& scan : set->scans()) set->scan(scan);
    state.ResumeTiming();
    for (const auto& scan : set->scans()) set->scan(scan).ensure_shortest_paths();
    scans += set->scans().size();
    state.PauseTiming();
    set.reset();
    state.ResumeTiming();
  }
  state.counters["scans/s"] =
      benchmark::Counter(static_cast<double>(scans), benchmark::Counter::kIsRate);
  state.SetItemsProcessed(static_cast<std::int64_t>(scans));
}
BENCHMARK(BM_AllPairsShortestPaths)->Unit(benchmark::kMillisecond);

}  // namespace
