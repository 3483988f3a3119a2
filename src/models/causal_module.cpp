#include "vln/models/causal_module.hpp"

#include "vln/core/error.hpp"

namespace vln::models {

void CausalModuleConfig::validate() const {
  if (visual_dim <= 0)
    throw DataError("recipe", "", "causal.enabled",
                    "the causal module needs visual features (visual_dim > 0); the recipe runs "
                    "in no-vision mode (data.features empty) - disable causal or give features");
  if (action_dim <= 0)
    throw DataError("recipe", "", "model.action_embedding",
                    "expected > 0, got " + std::to_string(action_dim));
  if (!(alpha >= 0.0))
    throw DataError("recipe", "", "causal.alpha", "expected >= 0, got " + std::to_string(alpha));
}

CausalModuleImpl::CausalModuleImpl(const CausalModuleConfig& config) : config_(config) {
  config_.validate();
  predictor_ = register_module(
      "predictor", torch::nn::Linear(config_.visual_dim + config_.action_dim, config_.visual_dim));
}

torch::Tensor CausalModuleImpl::forward(const torch::Tensor& visual, const torch::Tensor& action) {
  VLN_CHECK(visual.dim() == 2 && visual.size(1) == config_.visual_dim,
            "visual " << visual.sizes() << " vs visual_dim " << config_.visual_dim);
  VLN_CHECK(action.dim() == 2 && action.size(1) == config_.action_dim,
            "action " << action.sizes() << " vs action_dim " << config_.action_dim);
  return predictor_->forward(torch::cat({visual, action}, 1));
}

void CausalLoss::add(const torch::Tensor& visual, const torch::Tensor& action,
                     const torch::Tensor& next_visual, const torch::Tensor& valid) {
  VLN_CHECK(valid.dim() == 1 && valid.size(0) == visual.size(0),
            "valid " << valid.sizes() << " vs batch " << visual.size(0));
  auto target = module_->config().detach_target ? next_visual.detach() : next_visual;
  auto predicted = module_->forward(visual, action);
  auto mask = valid.to(predicted.options().dtype(torch::kFloat)).unsqueeze(1);
  // Multiply by the mask rather than index: keeps shapes static and the graph identical for
  // any mask; masked rows get an exactly zero gradient.
  auto squared = (predicted - target).pow(2) * mask;
  auto step_sum = squared.sum();
  sum_ = sum_.defined() ? sum_ + step_sum : step_sum;
  count_ += valid.sum().item<std::int64_t>();
}

torch::Tensor CausalLoss::mean() const {
  if (!sum_.defined()) return torch::zeros({});
  if (count_ == 0) return sum_ * 0.0;
  return sum_ / static_cast<double>(count_ * module_->config().visual_dim);
}

}  // namespace vln::models
