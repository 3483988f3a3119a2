#include "vln/agents/speaker_follower/shared.hpp"

#include "vln/agents/causal_stats.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::agents {

models::FollowerConfig sf_network_config(const Workspace& workspace, int embedding_dim,
                                         int attention_dim) {
  models::FollowerConfig config;
  config.vocab_size = workspace.tokenizer->vocab_size();
  config.word_embedding = workspace.recipe.word_embedding;
  config.hidden = workspace.recipe.hidden;
  config.embedding_dim = embedding_dim;
  config.attention_dim = attention_dim;
  config.dropout = workspace.recipe.dropout;
  config.visual_projection = workspace.recipe.visual_projection;
  return config;
}

models::CausalModule sf_attended_view_module(const Recipe& recipe,
                                             const models::FollowerConfig& config,
                                             torch::Device device) {
  return learned_target_module(recipe, config.attended_dim(), config.embedding_dim, device);
}

nlohmann::json sf_signature(const Workspace& workspace, const std::string& kind,
                            const models::FollowerConfig& config) {
  const Recipe& recipe = workspace.recipe;
  nlohmann::json s = workspace.data_signature();
  s["agent"] = kind;
  s["model"] = {{"word_embedding", config.word_embedding},
                {"hidden", config.hidden},
                {"attention_dim", config.attention_dim},
                {"embedding_dim", config.embedding_dim}};
  // Only when on, so the signatures of runs made before the option still match.
  if (config.visual_projection > 0) s["model"]["visual_projection"] = config.visual_projection;
  s["causal"] = {{"enabled", recipe.causal},
                 {"attach", recipe.causal ? recipe::to_string(recipe.causal_attach) : ""}};
  return s;
}

std::vector<torch::Tensor> parameters_with(torch::nn::Module& model,
                                           const models::CausalModule& causal) {
  auto params = model.parameters();
  if (causal)
    for (const auto& p : causal->parameters()) params.push_back(p);
  return params;
}

}  // namespace vln::agents
