// Simulator benchmarks on the real Matterport3D graphs (../shared/data/connectivity).
//   BM_SimStep/<batch>: makeAction + full SimState update, counter agent_steps/s.
//   BM_PanoramaSweep: EnvDrop candidate construction (uncached sweep over 36 views).
//   BM_PanoramaCached: cached candidates re-expressed for the agent's view.
//   BM_NavigableTables: building the per-view navigable tables of all 90 scans.
#include <benchmark/benchmark.h>

#include <memory>
#include <string>
#include <vector>

#include "vln/core/io.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/simulator.hpp"

namespace {

const std::string kConnectivity = std::string(VLN_SHARED_DATA) + "/connectivity";

struct World {
  std::unique_ptr<vln::graph::NavGraphSet> graphs;
  std::shared_ptr<vln::sim::NavigableCache> cache;
  std::vector<std::pair<std::string, std::uint32_t>> starts;  // every included viewpoint
};

// Loaded once per process: the benchmarks measure stepping, not loading.
World* world() {
  static World* w = [] {
    auto* out = new World;
    if (!vln::io::exists(kConnectivity + "/scans.txt")) return out;
    out->graphs = std::make_unique<vln::graph::NavGraphSet>(kConnectivity);
    out->cache = std::make_shared<vln::sim::NavigableCache>(*out->graphs, vln::sim::SimConfig{});
    for (const auto& scan : out->graphs->scans()) {
      const auto& g = out->graphs->scan(scan);
      out->cache->scan(scan);
      for (std::size_t ix = 0; ix < g.size(); ++ix)
        if (g.included(ix)) out->starts.emplace_back(scan, static_cast<std::uint32_t>(ix));
    }
    return out;
  }();
  return w;
}

void BM_SimStep(benchmark::State& state) {
  World* w = world();
  if (!w->graphs) {
    state.SkipWithError("real data not found at ../shared/data/connectivity");
    return;
  }
  const auto batch = static_cast<std::size_t>(state.range(0));
  vln::sim::Simulator sim(w->cache, batch);
  std::vector<std::string> scans, vps;
  std::vector<double> headings, elevations;
  for (std::size_t i = 0; i < batch; ++i) {
    const auto& s = w->starts[(i * 9973) % w->starts.size()];
    scans.push_back(s.first);
    vps.push_back(w->graphs->scan(s.first).id(s.second));
    headings.push_back(0.5 * static_cast<double>(i));
    elevations.push_back(0.0);
  }
  sim.newEpisode(scans, vps, headings, elevations);
  std::vector<int> index(batch);
  std::vector<double> dh(batch), de(batch);
  std::uint64_t t = 0;
  for (auto _ : state) {
    // A cheap deterministic policy: move forward when possible, otherwise turn right; look
    // up/down now and then.
    for (std::size_t i = 0; i < batch; ++i) {
      const bool can_move = sim.navigable(i).size() > 1;
      const bool move = can_move && ((t + i) % 3 != 0);
      index[i] = move ? 1 : 0;
      dh[i] = move ? 0.0 : 1.0;
      de[i] = ((t + i) % 7 == 0) ? 1.0 : (((t + i) % 7 == 3) ? -1.0 : 0.0);
    }
    sim.makeAction(index, dh, de);
    benchmark::DoNotOptimize(sim.getState().data());
    ++t;
  }
  state.counters["agent_steps/s"] = benchmark::Counter(
      static_cast<double>(state.iterations()) * static_cast<double>(batch),
      benchmark::Counter::kIsRate);
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * batch));
}
BENCHMARK(BM_SimStep)->Arg(1)->Arg(64)->Arg(1024);

void BM_PanoramaSweep(benchmark::State& state) {
  World* w = world();
  if (!w->graphs) {
    state.SkipWithError("real data not found at ../shared/data/connectivity");
    return;
  }
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& s = w->starts[k++ % w->starts.size()];
    auto c = vln::sim::sweep_panorama(w->cache->scan(s.first), s.second);
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["viewpoints/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_PanoramaSweep);

void BM_PanoramaCached(benchmark::State& state) {
  World* w = world();
  if (!w->graphs) {
    state.SkipWithError("real data not found at ../shared/data/connectivity");
    return;
  }
  vln::sim::PanoramaCache pano(w->cache);
  for (const auto& s : w->starts) pano.absolute(s.first, s.second);  // warm the cache
  std::vector<vln::sim::PanoramaCandidate> out;
  std::size_t k = 0;
  for (auto _ : state) {
    const auto& s = w->starts[k % w->starts.size()];
    pano.candidates(s.first, s.second, static_cast<int>(k % 36), out);
    benchmark::DoNotOptimize(out.data());
    ++k;
  }
  state.counters["viewpoints/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_PanoramaCached);

void BM_NavigableTables(benchmark::State& state) {
  World* w = world();
  if (!w->graphs) {
    state.SkipWithError("real data not found at ../shared/data/connectivity");
    return;
  }
  std::size_t scans = 0;
  for (auto _ : state) {
    for (const auto& scan : w->graphs->scans()) {
      vln::sim::NavigableTable table(w->graphs->scan(scan), vln::sim::SimConfig{});
      benchmark::DoNotOptimize(&table);
      ++scans;
    }
  }
  state.counters["scans/s"] =
      benchmark::Counter(static_cast<double>(scans), benchmark::Counter::kIsRate);
  state.SetItemsProcessed(static_cast<std::int64_t>(scans));
}
BENCHMARK(BM_NavigableTables)->Unit(benchmark::kMillisecond);

}  // namespace
