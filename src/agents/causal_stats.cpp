#include "vln/agents/causal_stats.hpp"

#include "vln/core/log.hpp"

namespace vln::agents {

models::CausalModule learned_target_module(const recipe::Recipe& recipe, int visual_dim,
                                           int action_dim, torch::Device device) {
  if (!recipe.causal) return models::CausalModule(nullptr);
  models::CausalModuleConfig c;
  c.visual_dim = c.target_dim = visual_dim;
  c.action_dim = action_dim;
  c.alpha = recipe.causal_alpha;
  c.detach_target = recipe.causal_target == recipe::CausalTarget::kDetached;
  c.statistics = models::TargetStatistics::kRunning;  // a learned target moves with training
  models::CausalModule module(c);
  module->to(device);
  return module;
}

void add_causal_stats(const models::CausalLoss& causal, nlohmann::json& stats) {
  stats["causal_transitions"] = causal.valid_transitions();
  stats["causal_r2"] = causal.r2();
  stats["causal_r2_vs_copy"] = causal.r2_vs_copy();
  stats["causal_mse_per_dim"] = causal.mse_per_dim();
  stats["causal_min_target_std"] = causal.min_target_std();
}

void add_causal_diagnostics(const torch::Tensor& weighted_causal, const torch::Tensor& il,
                            const std::vector<torch::Tensor>& parameters,
                            const torch::Tensor& representation, const std::string& attach,
                            nlohmann::json& stats) {
  const auto shared = models::parameters_reached_by_both(weighted_causal, il, parameters);
  std::int64_t shared_count = 0;
  for (const auto& p : shared) shared_count += p.numel();
  stats["causal_shared_parameters"] = shared_count;
  stats["causal_grad_ratio"] = models::gradient_norm_ratio(weighted_causal, il, shared);
  if (!representation.defined() || representation.size(0) < 2) return;
  const auto collapsed = models::collapsed_dimensions(representation, kCollapseVariance);
  const auto dims = representation.size(1);
  stats["collapsed_dims"] = collapsed;
  stats["representation_dims"] = dims;
  if (2 * collapsed > dims)
    VLN_WARN("causal.attach " << attach << ": " << collapsed << " of " << dims
                              << " dimensions of the learned representation have variance below "
                              << kCollapseVariance << " across the batch (collapsing)");
}

}  // namespace vln::agents
