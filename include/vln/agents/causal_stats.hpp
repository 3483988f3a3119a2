// What every agent logs about its Causal Understanding Module (log.jsonl train records).
#pragma once

#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/models/causal_module.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::agents {

/// Per-dimension variance below which a dimension of a learned h_v counts as collapsed.
inline constexpr double kCollapseVariance = 1e-4;

/// The module the recipe asks for (causal.enabled, alpha, target) on a learned representation
/// h_v of `visual_dim` (also the target's size) and an action of `action_dim`: running target
/// statistics, on `device`. A null module when causal.enabled is false.
models::CausalModule learned_target_module(const recipe::Recipe& recipe, int visual_dim,
                                           int action_dim, torch::Device device);

/// causal_transitions, causal_r2, causal_r2_vs_copy, causal_mse_per_dim of a rollout's loss.
void add_causal_stats(const models::CausalLoss& causal, nlohmann::json& stats);

/// The causal term's pull on the policy: ||grad weighted_causal|| / ||grad il|| on the
/// parameters both reach (causal_grad_ratio, causal_shared_parameters), and, when
/// `representation` (rows of the learned h_v the module saw) is given, how many of its
/// dimensions lost their variance (collapsed_dims of representation_dims; a warning naming
/// `attach` when more than half did). Costs backward passes: call it every few iterations.
void add_causal_diagnostics(const torch::Tensor& weighted_causal, const torch::Tensor& il,
                            const std::vector<torch::Tensor>& parameters,
                            const torch::Tensor& representation, const std::string& attach,
                            nlohmann::json& stats);

}  // namespace vln::agents
