#include "vln/models/running_rows.hpp"

#include "vln/core/error.hpp"

namespace vln::models {

RunningRows::RunningRows(const torch::Tensor& running) {
  if (!running.defined() || running.all().item<bool>()) return;
  VLN_CHECK(running.dim() == 2, "running " << running.sizes());
  index_ = running.reshape({-1}).nonzero().squeeze(1);
}

torch::Tensor RunningRows::gather(const torch::Tensor& x) const {
  auto flat = x.reshape({-1, x.size(-1)});
  return all() ? flat : flat.index_select(0, index_);
}

torch::Tensor RunningRows::scatter(const torch::Tensor& rows, std::int64_t batch,
                                   std::int64_t steps) const {
  if (all()) return rows.view({batch, steps, rows.size(1)});
  return torch::zeros({batch * steps, rows.size(1)}, rows.options())
      .index_copy(0, index_, rows)
      .view({batch, steps, rows.size(1)});
}

}  // namespace vln::models
