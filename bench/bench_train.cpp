// Training throughput: Seq2Seq iterations/s (rollout + backward + Adam step) at the shipped
// recipe's sizes (recipes/seq2seq_causal.json: batch 32, hidden 256) on the synthetic tiny
// world, for LibTorch intra-op threads x OpenBLAS threads side by side. The trainer uses
// torch = recipe threads and OpenBLAS = 1 (configure_runtime); this shows why.
#include <benchmark/benchmark.h>
#include <dlfcn.h>
#include <unistd.h>

#include <filesystem>

#include "vln/agents/seq2seq/seq2seq_agent.hpp"
#include "vln/core/log.hpp"
#include "vln/train/batcher.hpp"
#include "vln/train/trainer.hpp"
#include "vln/world/builder.hpp"

namespace {

const std::string& tiny_world() {
  static const std::string dir = [] {
    auto path =
        (std::filesystem::temp_directory_path() / ("vln_bench_train_" + std::to_string(::getpid())))
            .string();
    auto config = vln::world::preset_config("tiny", 1);
    config.progress = false;
    config.preview_panoramas = 0;
    vln::log::set_level(vln::log::Level::Warn);
    vln::world::build_world(config, path);
    return path;
  }();
  return dir;
}

void set_openblas_threads(int n) {
  using SetThreads = void (*)(int);
  if (auto fn = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    fn(n);
}

void BM_TrainIteration(benchmark::State& state) {
  const int torch_threads = static_cast<int>(state.range(0));
  const int blas_threads = static_cast<int>(state.range(1));
  const bool causal = state.range(2) != 0;
  auto recipe =
      vln::recipe::load_recipe(std::string(VLN_SOURCE_DIR) + "/recipes/seq2seq_causal.json",
                               {"data.dir=\"" + tiny_world() + "\"", "tokenizer.min_count=1",
                                std::string("causal.enabled=") + (causal ? "true" : "false")});
  vln::agents::Workspace ws(recipe);
  vln::train::configure_runtime(torch_threads);  // as the trainer: allocator settings too
  set_openblas_threads(blas_threads);
  vln::agents::Seq2SeqAgent agent(ws, torch::kCPU);
  auto& optimizer = agent.optimizer();
  const auto batch_size = static_cast<std::size_t>(recipe.batch_size);
  vln::sim::LowLevelEnv env(ws.nav_cache, ws.features.get(), batch_size);
  vln::train::EpisodeBatcher batcher(ws.train_episodes.size(), 1);
  agent.model()->train();
  auto iteration = [&] {
    std::vector<const vln::data::Episode*> batch;
    for (auto i : batcher.next(batch_size)) batch.push_back(&ws.train_episodes[i]);
    auto losses = agent.train_rollout(env, batch, recipe.feedback);
    optimizer.zero_grad();
    losses.total.backward();
    optimizer.step();
    benchmark::DoNotOptimize(losses.total.item<double>());
  };
  // Warm-up outside the timing: first visits build the scans' navigable tables and shortest
  // paths, and the allocator's pools.
  for (int i = 0; i < 3; ++i) iteration();
  for (auto _ : state) iteration();
  state.counters["it/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["episodes/s"] = benchmark::Counter(
      static_cast<double>(state.iterations() * recipe.batch_size), benchmark::Counter::kIsRate);
  state.SetLabel("torch " + std::to_string(torch_threads) + " openblas " +
                 std::to_string(blas_threads) + (causal ? " causal" : ""));
  set_openblas_threads(1);
  torch::set_num_threads(1);
}

}  // namespace

// args: torch threads, OpenBLAS threads, causal module on/off
BENCHMARK(BM_TrainIteration)
    ->Args({1, 1, 1})
    ->Args({2, 1, 1})
    ->Args({1, 2, 1})
    ->Args({2, 2, 1})
    ->Args({1, 1, 0})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->UseRealTime();
