// The positions of a padded [B, L] batch that count (each row's real words), for running a
// position-wise layer on those rows only: gather [B, L, D] -> [N, D], the layer, then scatter
// [N, E] -> [B, L, E] with zeros at the other positions. Autograd flows through both.
#pragma once

#include <torch/torch.h>

namespace vln::models {

class RunningRows {
 public:
  /// running [B, L] bool; undefined: every position (gather and scatter are then reshapes).
  explicit RunningRows(const torch::Tensor& running);
  bool all() const { return !index_.defined(); }
  torch::Tensor gather(const torch::Tensor& x) const;  ///< [B, L, D] -> [N, D]
  torch::Tensor scatter(const torch::Tensor& rows, std::int64_t batch,
                        std::int64_t steps) const;  ///< [N, E] -> [B, L, E]

 private:
  torch::Tensor index_;  ///< flat positions b L + t, or undefined (all)
};

}  // namespace vln::models
