// The registered agents: one table - agent.kind -> its factory, its description and the recipe
// combinations it accepts - that make_agent, the recipe checks, `vln_train --schema` and the
// tools read. An agent defined elsewhere (a test's, a user's) joins it with register_agent; no
// trainer, decoder or tool names a concrete agent class.
#pragma once

#include <torch/torch.h>

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"

namespace vln::agents {

struct AgentKind {
  std::string name;         ///< agent.kind
  std::string description;  ///< one line for --schema
  std::function<std::unique_ptr<Agent>(const Workspace&, torch::Device)> make;
  /// The causal.attach values it accepts, without and with model.visual_projection > 0.
  std::vector<recipe::CausalAttachment> attachments, projected_attachments;
  bool visual_projection = false;          ///< accepts model.visual_projection > 0
  std::vector<recipe::Feedback> feedback;  ///< train.feedback it trains with; empty: not read
  bool back_translation = false;           ///< takes back_translation.* (as the listener)
  /// What its decoding produces (the built agent's produces() says the same; tested): how
  /// vln_eval scores a run of it without building one.
  Produces produces = Produces::kRoutes;
};

/// Every registered kind: the built-in ones (seq2seq, follower, speaker, envdrop,
/// envdrop_speaker), then those registered since, in order.
const std::vector<AgentKind>& agent_kinds();
/// Adds a kind; a name already taken -> InternalError.
void register_agent(AgentKind kind);
/// The kind recipe.agent_kind names; an unknown one -> DataError naming agent.kind and listing
/// the registered kinds.
const AgentKind& agent_kind(const Recipe& recipe);
/// The recipe's combinations against its kind's (causal.attach, model.visual_projection,
/// train.feedback, back_translation.*): DataError naming the first key it does not accept.
void check_recipe(const Recipe& recipe);
/// The same against the registered kind `kind` (an agent's constructor checks its own).
void check_recipe(const Recipe& recipe, const std::string& kind);
/// The table as Markdown (kind, description, causal.attach values), for docs/recipes.md.
std::string agent_kinds_markdown();

/// The agent named by recipe.agent_kind (check_recipe first), built on `workspace` (which must
/// outlive it) with its parameters initialised from recipe.seed on `device`.
std::unique_ptr<Agent> make_agent(const Workspace& workspace, torch::Device device);

}  // namespace vln::agents
