// Full val_unseen evaluation from files on disk to metrics, per iteration: load the R2R split,
// the connectivity graphs of its scans and a results file (shortest agent, written in setup),
// validate and score every episode. Target: < 0.07 s on one core.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "vln/core/io.hpp"
#include "vln/data/dataset.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/eval/reference_agents.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"

namespace {

const std::string kData = VLN_SHARED_DATA;

// One full evaluation from disk. Not inlined so that instruction counts of exactly this work can
// be taken with `valgrind --tool=callgrind --toggle-collect='*evaluate_val_unseen_from_disk*'`
// (the benchmark's setup, which writes the results file, is then left out).
__attribute__((noinline)) vln::eval::EvalReport evaluate_val_unseen_from_disk(
    const std::string& results_file) {
  vln::data::Dataset ds(kData + "/r2r", kData + "/connectivity");
  vln::graph::NavGraphSet graphs(ds.connectivity_dir());
  vln::eval::Evaluator evaluator(graphs, ds.load_episodes("val_unseen"), "val_unseen");
  return evaluator.evaluate(vln::eval::read_results(results_file), results_file);
}

void BM_EvalValUnseenFromDisk(benchmark::State& state) {
  if (!std::filesystem::exists(kData + "/r2r/R2R_val_unseen.json")) {
    state.SkipWithError("real R2R data not found under ../shared/data");
    return;
  }
  const std::string results_file =
      (std::filesystem::temp_directory_path() / "vln_bench_eval_shortest_val_unseen.json").string();
  {
    vln::data::Dataset ds(kData + "/r2r", kData + "/connectivity");
    vln::graph::NavGraphSet graphs(ds.connectivity_dir());
    auto episodes = ds.load_episodes("val_unseen");
    vln::io::write_file_atomic(results_file,
                               vln::eval::write_results(vln::eval::shortest_agent(episodes, graphs)));
  }
  double success = 0;
  std::size_t episodes_scored = 0;
  for (auto _ : state) {
    auto report = evaluate_val_unseen_from_disk(results_file);
    success = report.summary.success_rate;
    episodes_scored = report.episodes.size();
    benchmark::DoNotOptimize(report);
  }
  state.counters["success_rate"] = success;
  state.counters["episodes"] = static_cast<double>(episodes_scored);
  state.counters["episodes_per_s"] = benchmark::Counter(
      static_cast<double>(episodes_scored) * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate);
  std::filesystem::remove(results_file);
}
BENCHMARK(BM_EvalValUnseenFromDisk)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
