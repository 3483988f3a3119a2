#include "vln/models/dropout_in_place.hpp"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <vector>

namespace vln::models {
namespace {

// Visits x's elements in logical (row-major) order; the last dimension is a strided run.
template <typename Visit>
void for_each_run(torch::Tensor& x, Visit visit) {
  const auto dims = x.dim();
  const auto sizes = x.sizes();
  const auto strides = x.strides();
  const std::int64_t inner = dims == 0 ? 1 : sizes[dims - 1];
  const std::int64_t inner_stride = dims == 0 ? 1 : strides[dims - 1];
  std::int64_t outer = 1;
  for (std::int64_t d = 0; d + 1 < dims; ++d) outer *= sizes[d];
  std::vector<std::int64_t> index(static_cast<std::size_t>(std::max<std::int64_t>(dims - 1, 0)));
  float* base = x.data_ptr<float>();
  for (std::int64_t run = 0; run < outer; ++run) {
    std::int64_t offset = 0;
    for (std::int64_t d = 0; d + 1 < dims; ++d) offset += index[d] * strides[d];
    visit(base + offset, inner, inner_stride);
    for (std::int64_t d = dims - 2; d >= 0; --d) {  // the next index, last dimension fastest
      if (++index[d] < sizes[d]) break;
      index[d] = 0;
    }
  }
}

// MT19937's output tempering.
inline std::uint32_t temper(std::uint32_t y) {
  y ^= y >> 11;
  y ^= (y << 7) & 0x9d2c5680u;
  y ^= (y << 15) & 0xefc60000u;
  return y ^ (y >> 18);
}

// The engine's next n outputs, exactly as n calls of engine() return them: the values its state
// already holds are tempered in one vectorisable loop; a call that must regenerate the state is
// left to the engine itself.
void draw(at::mt19937& engine, std::uint32_t* out, std::int64_t n) {
  while (n > 0) {
    auto state = engine.data();
    const std::int64_t ready = std::min<std::int64_t>(n, state.left_ - 1);
    if (ready <= 0) {
      *out++ = engine();
      --n;
      continue;
    }
    const std::uint32_t* held = state.state_.data() + state.next_;
    for (std::int64_t i = 0; i < ready; ++i) out[i] = temper(held[i]);
    state.left_ -= static_cast<int>(ready);
    state.next_ += static_cast<std::uint32_t>(ready);
    engine.set_data(state);
    out += ready;
    n -= ready;
  }
}

// Applies LibTorch's dropout noise for p to x's elements (logical order) by `apply(element,
// noise)`, the noise drawn from the default CPU generator as its kernel draws it: per element
// random64() (two engine draws, the first the high word), u = (bits & (2^53 - 1)) * 2^-53, keep
// = u < 1 - p, noise = keep / (1 - p) in float (the double scalar rounded to float). u < q is
// m < q 2^53 for the 53-bit integer m, and since m is an integer, m < ceil(q 2^53): one integer
// comparison. The engine is copied so that its draws inline, and put back: the generator ends
// where per-element calls leave it.
template <typename Apply>
void apply_noise(torch::Tensor& x, double p, Apply apply) {
  auto* generator = at::check_generator<at::CPUGeneratorImpl>(at::detail::getDefaultCPUGenerator());
  std::lock_guard<std::mutex> lock(generator->mutex_);
  at::mt19937 engine = generator->engine();
  const double keep_probability = 1 - p;
  const auto threshold = static_cast<std::uint64_t>(std::ceil(std::ldexp(keep_probability, 53)));
  const float scale = 1.0f / static_cast<float>(keep_probability);
  std::vector<std::uint32_t> bits;
  for_each_run(x, [&](float* run, std::int64_t n, std::int64_t stride) {
    bits.resize(static_cast<std::size_t>(2 * n));
    draw(engine, bits.data(), 2 * n);
    for (std::int64_t i = 0; i < n; ++i) {
      const std::uint64_t m =
          (static_cast<std::uint64_t>(bits[2 * i] & 0x1fffffu) << 32) | bits[2 * i + 1];
      apply(run[i * stride], m < threshold ? scale : 0.0f);
    }
  });
  generator->set_engine(engine);
}

bool takes_fused_path(const torch::Tensor& x, double p) {
  return x.is_cpu() && x.scalar_type() == torch::kFloat && p > 0 && p < 1 && x.numel() > 0;
}

}  // namespace

void dropout_in_place(torch::Tensor x, double p) {
  if (!takes_fused_path(x, p)) {
    torch::dropout_(x, p, /*train=*/true);
    return;
  }
  apply_noise(x, p, [](float& element, float noise) { element *= noise; });
}

torch::Tensor fused_dropout(const torch::Tensor& x, double p, bool training) {
  if (!training || !takes_fused_path(x, p)) return torch::dropout(x, p, training);
  // LibTorch's CPU dropout is input * noise with a contiguous noise tensor: the same product,
  // so the same autograd graph (MulBackward: grad * noise), with the noise drawn fast.
  auto noise = torch::empty(x.sizes(), x.options().requires_grad(false));
  apply_noise(noise, p, [](float& element, float value) { element = value; });
  return x * noise;
}

torch::Tensor dropout_leading_columns(const torch::Tensor& rows, std::int64_t columns,
                                      torch::nn::Dropout& module, bool reuse_rows) {
  if (columns == 0 || !module->is_training()) return rows;
  const auto last = rows.dim() - 1;
  if (rows.requires_grad())  // the copying form: autograd sees the product
    return torch::cat({dropout(module, rows.narrow(last, 0, columns)),
                       rows.narrow(last, columns, rows.size(last) - columns)},
                      last);
  auto out = reuse_rows ? rows : rows.clone(at::MemoryFormat::Contiguous);
  dropout_in_place(out.narrow(last, 0, columns), module->options.p());
  return out;
}

torch::Tensor dropout(torch::nn::Dropout& module, const torch::Tensor& x) {
  return fused_dropout(x, module->options.p(), module->is_training());
}

}  // namespace vln::models
