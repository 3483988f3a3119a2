#include "vln/agents/speaker_follower/shared.hpp"

#include "vln/agents/recipe.hpp"

namespace vln::agents {

void refuse_unsupported_sf_options(const Recipe& recipe, const std::string& kind) {
  if (recipe.causal && recipe.causal_attach != "attended_view")
    throw recipe_error(recipe, "causal.attach",
                       "the " + kind + " attaches the module to attended_view (agent.kind \"" +
                           kind + "\"), got \"" + recipe.causal_attach + "\"");
  if (recipe.visual_projection != 0)
    throw recipe_error(recipe, "model.visual_projection",
                       "the " + kind + " has no visual projection (set 0 for agent.kind \"" +
                           kind + "\")");
}

models::FollowerConfig sf_network_config(const Workspace& workspace, int embedding_dim,
                                         int attention_dim) {
  models::FollowerConfig config;
  config.vocab_size = workspace.tokenizer->vocab_size();
  config.word_embedding = workspace.recipe.word_embedding;
  config.hidden = workspace.recipe.hidden;
  config.embedding_dim = embedding_dim;
  config.attention_dim = attention_dim;
  config.dropout = workspace.recipe.dropout;
  return config;
}

models::CausalModule sf_attended_view_module(const Recipe& recipe, int embedding_dim,
                                             torch::Device device) {
  if (!recipe.causal) return models::CausalModule(nullptr);
  models::CausalModuleConfig c;
  c.visual_dim = c.action_dim = c.target_dim = embedding_dim;
  c.alpha = recipe.causal_alpha;
  c.detach_target = recipe.causal_target == "detached";
  c.statistics = models::TargetStatistics::kRunning;  // f~ is learned
  models::CausalModule module(c);
  module->to(device);
  return module;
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
  s["causal"] = {{"enabled", recipe.causal},
                 {"attach", recipe.causal ? recipe.causal_attach : std::string()}};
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
