// Dropout of a tensor in place, drawing exactly the mask LibTorch's dropout draws from the same
// generator state, in one pass. LibTorch's in-place dropout makes a contiguous noise tensor
// (bernoulli_ through a serial TensorIterator loop, one call into the generator per element),
// divides it by 1 - p and multiplies: three passes. Feature dropout over every view of a
// panorama (EnvDrop: 64 x 36 x 2048 values a step at the reference size) spent most of its
// step there. Values equal torch::dropout_'s bit for bit, and so does the generator's state
// afterwards (tests/models/test_fast_paths.cpp).
#pragma once

#include <torch/torch.h>

namespace vln::models {

/// x (any strides) *= bernoulli(1 - p) / (1 - p), in place, with the default CPU generator, in
/// x's logical element order (that of the contiguous noise tensor LibTorch fills). Float CPU
/// tensors with 0 < p < 1 take the fused loop; anything else goes to torch::dropout_.
void dropout_in_place(torch::Tensor x, double p);

/// torch::dropout(x, p, training) with the same mask, value and autograd graph (x * noise), the
/// noise drawn by the fused loop: what the models' dropout layers call.
torch::Tensor fused_dropout(const torch::Tensor& x, double p, bool training);

/// A torch::nn::Dropout layer's forward (its p and training mode) through fused_dropout().
torch::Tensor dropout(torch::nn::Dropout& module, const torch::Tensor& x);

/// rows [..., C] with the layer's dropout on their first `columns` entries of the last dimension
/// (the visual columns; the angle columns after them are kept), the same mask and values in
/// every form: rows that need a gradient are copied through dropout() and a cat; rows that need
/// none are dropped in place, in `rows` itself when `reuse_rows` (a per-step tensor its caller
/// hands over), else in a copy. Evaluation mode or no columns: rows as they are.
torch::Tensor dropout_leading_columns(const torch::Tensor& rows, std::int64_t columns,
                                      torch::nn::Dropout& module, bool reuse_rows);

}  // namespace vln::models
