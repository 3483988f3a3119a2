#include "vln/train/runtime.hpp"

#include <dlfcn.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <algorithm>
#include <string>
#include <thread>

#include "vln/core/log.hpp"
#include "vln/core/rng.hpp"

namespace vln::train {

using recipe::Recipe;

torch::Device parse_device(const Recipe& recipe) {
  torch::Device device(torch::kCPU);
  try {
    device = torch::Device(recipe.device);
  } catch (const c10::Error&) {
    throw recipe_error(recipe, "train.device", "not a device: \"" + recipe.device + "\"");
  }
  if (device.is_cuda() && !torch::cuda::is_available())
    throw recipe_error(recipe, "train.device",
                       "\"" + recipe.device + "\" requested but this LibTorch has no usable CUDA");
  return device;
}

// Seeds are a function of `iter`'s torch RNG (dropout, sampling): a function of (seed, iter) only,
// so a resumed run draws exactly what the uninterrupted run drew.
std::uint64_t iteration_seed(std::uint64_t seed, std::int64_t iter) {
  return stable_hash("seed " + std::to_string(seed) + " iter " + std::to_string(iter)) >> 1;
}

void configure_runtime(int threads) {
#ifdef __GLIBC__
  // Rollouts allocate and free the same multi-MiB activations every step. With glibc's
  // defaults those go back to the kernel (mmap / heap trim) and every reuse page-faults again:
  // ~20 % of a training step here (perf). Keep them in the heap instead (measured side by
  // side: 25 iterations at batch 32 take 0.81x the time).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
#endif
  const unsigned cores = std::thread::hardware_concurrency();
  if (cores > 0 && static_cast<unsigned>(threads) > cores)
    VLN_WARN("train.threads " << threads << " is more than the " << cores
                              << " hardware threads: the extra ones only contend");
  torch::set_num_threads(std::max(1, threads));
  // OpenBLAS (used by LibTorch's CPU BLAS on Debian) keeps its own pool; two pools on two
  // cores oversubscribe (measured ~2x slower). Looked up dynamically: absent under MKL/CUDA.
  using SetThreads = void (*)(int);
  if (auto fn = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    fn(1);
}

}  // namespace vln::train
