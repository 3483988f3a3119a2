// Training-step time per agent and size (issue 28): one full training iteration as vln_train
// runs it (the agent's train_step, backward, gradient clipping, every optimiser's step) for the
// shipped recipes on data/synthetic_r2r (the synthetic sizes) and for the *_r2r_reference
// recipes (hidden 512, batch 64-100 as each recipe says, features 2048 + angles) on the same world
// with random 2048-d features for the train scans. Counters: median_s and median_cpu_s (median wall
// and process CPU seconds per iteration over the timed iterations; CPU time is what a loaded
// machine does not inflate), params, peak_rss_mb. bench/train_step.sh runs each one in its own
// process beside bench/python's PyTorch eager re-implementation of the same network and step. The
// world: VLN_BENCH_DATA, else <source>/data/synthetic_r2r (vln_world build --preset r2r).
#include <benchmark/benchmark.h>
#include <dlfcn.h>
#include <sys/resource.h>
#include <torch/csrc/autograd/profiler_legacy.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <functional>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <sstream>

#include "vln/agents/registry.hpp"
#include "vln/core/log.hpp"
#include "vln/train/batcher.hpp"
#include "vln/train/runtime.hpp"

namespace {

constexpr int kReferenceFeatureDim = 2048;
constexpr int kWarmupIterations = 3;

std::string bench_world() {
  if (const char* dir = std::getenv("VLN_BENCH_DATA")) return dir;
  return std::string(VLN_SOURCE_DIR) + "/data/synthetic_r2r";
}

void set_openblas_threads(int n) {
  using SetThreads = void (*)(int);
  if (auto fn = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    fn(n);
}

// Random U[0, 1) features of the reference dimension for every included viewpoint of the train
// episodes' scans (what one training step can visit). The values do not change an op's cost,
// but their scale shapes the random initial policy and so how long a sampled rollout runs:
// bench/python draws the same distribution (non-negative, as a ResNet's pooled features are).
std::unique_ptr<vln::data::FeatureStore> reference_features(const vln::agents::Workspace& ws) {
  std::set<std::string> scans;
  for (const auto& ep : ws.train_episodes) scans.insert(ep.scan);
  auto store = std::make_unique<vln::data::FeatureStore>(kReferenceFeatureDim);
  std::mt19937 gen(1);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  std::vector<float> views(static_cast<std::size_t>(vln::data::FeatureStore::kViews) *
                           kReferenceFeatureDim);
  std::size_t rows = 0;  // reserved, so the peak RSS is the store's size, not a growth copy
  for (const auto& scan : scans)
    for (std::size_t ix = 0; ix < ws.graphs->scan(scan).panoramas().size(); ++ix)
      rows += ws.graphs->scan(scan).included(ix);
  store->reserve(rows);
  for (const auto& scan : scans) {
    const auto& graph = ws.graphs->scan(scan);
    for (std::size_t ix = 0; ix < graph.panoramas().size(); ++ix) {
      if (!graph.included(ix)) continue;
      std::generate(views.begin(), views.end(), [&] { return uniform(gen); });
      store->add(scan, graph.id(ix), views.data());
    }
  }
  return store;
}

double peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

// CPU seconds of every thread of the process: what a loaded machine does not inflate.
double process_cpu_seconds() {
  timespec now{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &now);
  return static_cast<double>(now.tv_sec) + 1e-9 * static_cast<double>(now.tv_nsec);
}

double median(std::vector<double> values) {
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

std::int64_t parameter_count(vln::agents::Agent& agent) {
  std::int64_t n = 0;
  for (const auto& p : agent.parameters()) n += p.numel();
  return n;
}

// The FLOPs of one iteration's matrix products (mm, addmm, bmm; forward and backward) from
// their operand shapes, recorded by LibTorch's profiler over one extra iteration. Composite ops
// (linear, matmul) reach one of these, so each product counts once.
// With verbose, the ten shapes with the most FLOPs go to stderr.
double gemm_flops(const std::function<void()>& iteration, bool verbose) {
  namespace profiler = torch::autograd::profiler;
  using torch::profiler::impl::ProfilerConfig;
  using torch::profiler::impl::ProfilerState;
  profiler::enableProfilerLegacy(ProfilerConfig(ProfilerState::CPU, /*report_input_shapes=*/true));
  iteration();
  double flops = 0;
  std::map<std::string, std::pair<double, int>> by_shape;
  auto count = [&](const std::string& name, double m, double k, double n, double batch = 1) {
    const double f = 2.0 * batch * m * k * n;
    flops += f;
    std::ostringstream key;
    key << name << " " << batch << "x[" << m << "x" << k << "]x[" << k << "x" << n << "]";
    by_shape[key.str()].first += f;
    by_shape[key.str()].second += 1;
  };
  for (const auto& events : profiler::disableProfilerLegacy())
    for (const auto& event : events) {
      if (event.kind() != profiler::EventKind::PushRange) continue;
      const std::string name = event.name();
      const auto shapes = event.shapes();
      auto matrix = [&](std::size_t i, std::size_t dims) {
        return shapes.size() > i && shapes[i].size() == dims;
      };
      if (name == "aten::mm" && matrix(0, 2) && matrix(1, 2))
        count(name, shapes[0][0], shapes[0][1], shapes[1][1]);
      else if ((name == "aten::addmm" || name == "aten::addmm_") && matrix(1, 2) && matrix(2, 2))
        count(name, shapes[1][0], shapes[1][1], shapes[2][1]);
      else if (name == "aten::bmm" && matrix(0, 3) && matrix(1, 3))
        count(name, shapes[0][1], shapes[0][2], shapes[1][2], shapes[0][0]);
    }
  if (verbose) {
    std::vector<std::pair<double, std::string>> top;
    for (const auto& [key, value] : by_shape)
      top.emplace_back(value.first, key + " (" + std::to_string(value.second) + " calls)");
    std::sort(top.rbegin(), top.rend());
    for (std::size_t i = 0; i < std::min<std::size_t>(10, top.size()); ++i)
      std::fprintf(stderr, "  %6.3f GFLOP  %s\n", top[i].first / 1e9, top[i].second.c_str());
  }
  return flops;
}

// Decoder steps of one training iteration, from the stats an agent reports (EnvDrop: "steps"
// of the imitation rollout, "rl_steps" of the sampled one); 0 when it reports none.
double decoder_steps(const nlohmann::json& stats) {
  double steps = 0;
  for (const char* key : {"steps", "rl_steps"})
    if (stats.contains(key) && stats[key].is_number()) steps += stats[key].get<double>();
  return steps;
}

void train_step(benchmark::State& state, const std::string& recipe_name, bool reference_size,
                int threads) {
  const std::string world = bench_world();
  if (!std::filesystem::exists(world + "/R2R_train.json")) {
    state.SkipWithError(("no world at " + world +
                         ": vln_world build --preset r2r --seed 1 --out data/synthetic_r2r")
                            .c_str());
    return;
  }
  vln::log::set_level(vln::log::Level::Warn);
  std::vector<std::string> sets = {"data.dir=\"" + world + "\"", "data.features=synthetic",
                                   "train.threads=" + std::to_string(threads)};
  auto recipe = vln::recipe::load_recipe(
      std::string(VLN_SOURCE_DIR) + "/recipes/" + recipe_name + ".json", sets);
  vln::agents::Workspace ws(recipe);
  if (reference_size) {
    ws.features.reset();  // the world's own features go first: the peak RSS is one store's
    ws.features = reference_features(ws);
  }
  vln::train::configure_runtime(threads);
  set_openblas_threads(1);
  auto agent = vln::agents::make_agent(ws, torch::kCPU);
  agent->set_training(true);
  const auto batch_episodes =
      static_cast<std::size_t>(recipe.batch_size) * agent->batches_per_step();
  vln::train::EpisodeBatcher batcher(ws.train_episodes.size(), recipe.seed);
  std::int64_t iter = 0;
  double last_steps = 0;  // decoder steps of the last iteration (stats "steps" + "rl_steps")
  auto iteration = [&] {
    torch::manual_seed(recipe.seed + iter++);
    std::vector<const vln::data::Episode*> batch;
    for (auto i : batcher.next(batch_episodes)) batch.push_back(&ws.train_episodes[i]);
    auto losses = agent->train_step(batch, false);
    last_steps = decoder_steps(losses.stats);
    for (const auto& named : agent->optimizers()) named.optimizer->zero_grad();
    losses.total.backward();
    if (recipe.grad_clip > 0)
      for (const auto& group : agent->gradient_clip_groups())
        torch::nn::utils::clip_grad_norm_(group, recipe.grad_clip);
    for (const auto& named : agent->optimizers()) named.optimizer->step();
    benchmark::DoNotOptimize(losses.total.item<double>());
  };
  for (int i = 0; i < kWarmupIterations; ++i) iteration();  // caches, allocator pools
  // VLN_BENCH_PROFILE=<file>: LibTorch's profiler over the timed iterations (a Chrome trace;
  // bench/op_profile.py sums it per operator).
  std::unique_ptr<torch::autograd::profiler::RecordProfile> profile;
  if (const char* path = std::getenv("VLN_BENCH_PROFILE"))
    profile = std::make_unique<torch::autograd::profiler::RecordProfile>(std::string(path));
  std::vector<double> wall, cpu, steps;
  for (auto _ : state) {
    const auto start = std::chrono::steady_clock::now();
    const double cpu_start = process_cpu_seconds();
    iteration();
    cpu.push_back(process_cpu_seconds() - cpu_start);
    steps.push_back(last_steps);
    wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  profile.reset();
  if (const char* flops = std::getenv("VLN_BENCH_FLOPS"))
    state.counters["gemm_gflop"] = gemm_flops(iteration, std::string(flops) == "verbose") / 1e9;
  state.counters["median_s"] = median(wall);
  state.counters["median_cpu_s"] = median(cpu);
  // Sampled rollouts end where each side's random policy stops them: per decoder step, the
  // time does not depend on how long they ran.
  const double all_steps = std::accumulate(steps.begin(), steps.end(), 0.0);
  if (all_steps > 0) {
    state.counters["steps"] = all_steps / static_cast<double>(steps.size());
    state.counters["cpu_ms_per_step"] =
        1e3 * std::accumulate(cpu.begin(), cpu.end(), 0.0) / all_steps;
  }
  state.counters["params"] = static_cast<double>(parameter_count(*agent));
  state.counters["peak_rss_mb"] = peak_rss_mb();
  state.SetLabel(recipe_name + " threads " + std::to_string(threads));
  torch::set_num_threads(1);
}

// The machine's single-thread GEMM rate (float, n x n x n products, LibTorch's BLAS), the bound
// a step's GEMM FLOPs are set against: counter gflop_per_s.
void BM_GemmRate(benchmark::State& state) {
  const auto n = state.range(0);
  torch::set_num_threads(1);
  set_openblas_threads(1);
  auto a = torch::randn({n, n}), b = torch::randn({n, n}), c = torch::empty({n, n});
  for (auto _ : state) torch::mm_out(c, a, b);
  state.counters["gflop_per_s"] = benchmark::Counter(
      2.0 * static_cast<double>(n * n * n) * static_cast<double>(state.iterations()) / 1e9,
      benchmark::Counter::kIsRate);
}
// CPU time, not wall: what the machine's load inflates least (as BM_TrainStep's median_cpu_s).
BENCHMARK(BM_GemmRate)->Arg(256)->Arg(1024)->Unit(benchmark::kMillisecond);

// 20, or VLN_BENCH_ITERATIONS (e.g. more for a perf profile, so set-up is a small share of it).
std::int64_t timed_iterations() {
  const char* text = std::getenv("VLN_BENCH_ITERATIONS");
  const long n = text ? std::strtol(text, nullptr, 10) : 20;
  return n > 0 ? n : 20;
}

// BM_TrainStep/<recipe>/threads:<n>, timed_iterations() each.
const bool registered = [] {
  const std::vector<std::pair<std::string, bool>> recipes = {
      {"seq2seq", false},
      {"follower", false},
      {"speaker", false},
      {"envdrop_il_rl", false},
      {"envdrop_speaker", false},
      {"seq2seq_r2r_reference", true},
      {"follower_r2r_reference", true},
      {"speaker_r2r_reference", true},
      {"envdrop_r2r_reference", true},
      {"envdrop_speaker_r2r_reference", true}};
  for (const auto& [name, reference] : recipes)
    for (int threads : {1, 2})
      benchmark::RegisterBenchmark(
          ("BM_TrainStep/" + name + "/threads:" + std::to_string(threads)).c_str(),
          [name = name, reference = reference, threads](benchmark::State& state) {
            train_step(state, name, reference, threads);
          })
          ->Iterations(timed_iterations())
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
  return true;
}();

}  // namespace
