#include "vln/agents/speaker_follower/shared.hpp"

#include "vln/agents/causal_stats.hpp"
#include "vln/agents/recipe.hpp"

namespace vln::agents {

void refuse_unsupported_sf_options(const Recipe& recipe, const std::string& kind) {
  const bool follower = kind == "follower";
  const bool projected = recipe.visual_projection > 0;
  if (!follower && projected)
    throw recipe_error(
        recipe, "model.visual_projection",
        "the " + kind + " has no visual projection (set 0 for agent.kind \"" + kind + "\")");
  if (!recipe.causal) return;
  const std::string& attach = recipe.causal_attach;
  if (!follower && attach != "attended_view")
    throw recipe_error(recipe, "causal.attach",
                       "the " + kind + " attaches the module to attended_view (agent.kind \"" +
                           kind + "\"), got \"" + attach + "\"");
  if (follower && attach != "attended_view" && attach != "candidate" &&
      attach != "visual_projection")
    throw recipe_error(recipe, "causal.attach",
                       "the follower attaches the module to attended_view, candidate or "
                       "visual_projection, got \"" +
                           attach + "\"");
  // One name per configuration: f~_t over projected rows is the visual_projection attachment.
  if (follower && projected && attach != "visual_projection")
    throw recipe_error(recipe, "causal.attach",
                       "with model.visual_projection > 0 the follower's f~_t is the projection: "
                       "use \"visual_projection\", got \"" +
                           attach + "\"");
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
