// The process set-up every training or decoding run shares: threads and allocator, the device
// named by the recipe, and the per-iteration seed that makes a resumed run draw what the
// uninterrupted one drew.
#pragma once

#include <torch/torch.h>

#include <cstdint>

#include "vln/recipe/recipe.hpp"

namespace vln::train {

/// Set LibTorch intra-op threads to `threads`, OpenBLAS (if loaded) to 1 thread, and keep
/// freed tensor memory in the heap (glibc) so training steps do not page-fault it back in.
void configure_runtime(int threads);

/// recipe.device as a torch::Device; one this LibTorch cannot use -> DataError naming
/// train.device.
torch::Device parse_device(const recipe::Recipe& recipe);

/// Seed of iteration `iter`'s torch RNG (dropout, sampling): a function of (seed, iter) only.
std::uint64_t iteration_seed(std::uint64_t seed, std::int64_t iter);

}  // namespace vln::train
