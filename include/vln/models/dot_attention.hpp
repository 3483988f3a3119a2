// One query per batch row attending over its rows: scores = rows . query (masked positions
// -inf), weights = softmax(scores), weighted = sum of weights x rows. As one autograd node: on
// the CPU four passes over the rows in all (two forward, two backward) where the broadcast
// multiply-and-sum form makes and reads several [B, L, D] temporaries in each direction; ATen
// ops elsewhere. Values and gradients equal the plain form to float rounding.
#pragma once

#include <torch/torch.h>

#include <utility>

namespace vln::models {

/// query [B, D], rows [B, L, D], pad_mask [B, L] bool (true: masked) -> {weighted [B, D],
/// weights [B, L]}.
std::pair<torch::Tensor, torch::Tensor> dot_attention(const torch::Tensor& query,
                                                      const torch::Tensor& rows,
                                                      const torch::Tensor& pad_mask);

/// The plain form (broadcast multiply + sum, ATen's softmax): what other devices run, and what
/// the tests compare dot_attention with.
std::pair<torch::Tensor, torch::Tensor> dot_attention_plain(const torch::Tensor& query,
                                                            const torch::Tensor& rows,
                                                            const torch::Tensor& pad_mask);

}  // namespace vln::models
