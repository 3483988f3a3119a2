// What Speaker-Follower's follower and speaker agents build the same way: the network sizes
// from the recipe, the refusal of options neither has, and the Causal Understanding Module on
// the attended panorama feature (digest 7: f~_t, u_t -> f~_{t+1}, running statistics).
#pragma once

#include <torch/torch.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/agents/workspace.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/speaker_follower.hpp"

namespace vln::agents {

/// The recipe's sizes for SF networks over rows of `embedding_dim` values.
models::FollowerConfig sf_network_config(const Workspace& workspace, int embedding_dim,
                                         int attention_dim);

/// The module on f~_t (config.attended_dim()) and u_t (config.embedding_dim) when
/// causal.enabled (else a null module), on `device`.
models::CausalModule sf_attended_view_module(const Recipe& recipe,
                                             const models::FollowerConfig& config,
                                             torch::Device device);

/// A checkpoint's signature: the dataset's, the agent kind, the network sizes, the module.
nlohmann::json sf_signature(const Workspace& workspace, const std::string& kind,
                            const models::FollowerConfig& config);

/// The parameters of `model` followed by those of `causal` (if not null).
std::vector<torch::Tensor> parameters_with(torch::nn::Module& model,
                                           const models::CausalModule& causal);

}  // namespace vln::agents
