// The registration table: the only file outside an agent's own folder that names its class.
#include "vln/agents/registry.hpp"

#include <algorithm>
#include <sstream>

#include "vln/agents/envdrop/envdrop_agent.hpp"
#include "vln/agents/envdrop/envdrop_speaker_agent.hpp"
#include "vln/agents/seq2seq/seq2seq_agent.hpp"
#include "vln/agents/speaker_follower/follower_agent.hpp"
#include "vln/agents/speaker_follower/speaker_agent.hpp"
#include "vln/core/error.hpp"

namespace vln::agents {
namespace {

using recipe::CausalAttachment;
using recipe::Feedback;

template <class A>
std::function<std::unique_ptr<Agent>(const Workspace&, torch::Device)> factory() {
  return [](const Workspace& ws, torch::Device device) { return std::make_unique<A>(ws, device); };
}

std::vector<AgentKind> built_in() {
  const std::vector<Feedback> all = {Feedback::kTeacher, Feedback::kSample, Feedback::kArgmax};
  std::vector<AgentKind> out;
  out.push_back({"seq2seq",
                 "Anderson et al. 2018: low-level actions, attention over the instruction",
                 factory<Seq2SeqAgent>(),
                 {CausalAttachment::kInputFeature, CausalAttachment::kAttendedContext},
                 {CausalAttachment::kInputFeature, CausalAttachment::kVisualProjection,
                  CausalAttachment::kAttendedContext},
                 true,
                 all,
                 false,
                 Produces::kRoutes});
  out.push_back({"follower",
                 "Speaker-Follower's panoramic follower (Fried et al. 2018)",
                 factory<FollowerAgent>(),
                 {CausalAttachment::kAttendedView, CausalAttachment::kCandidate},
                 {CausalAttachment::kVisualProjection},
                 true,
                 all,
                 false,
                 Produces::kRoutes});
  out.push_back({"speaker",
                 "Speaker-Follower's speaker: writes an instruction for a route (BLEU)",
                 factory<SpeakerAgent>(),
                 {CausalAttachment::kAttendedView},
                 {},
                 false,
                 {},
                 false,
                 Produces::kInstructions});
  out.push_back({"envdrop",
                 "EnvDrop's listener (Tan et al. 2019): IL or IL + A2C",
                 factory<EnvDropAgent>(),
                 {CausalAttachment::kAttendedView, CausalAttachment::kCandidate},
                 {CausalAttachment::kVisualProjection},
                 true,
                 {Feedback::kTeacher, Feedback::kSample},
                 true,
                 Produces::kRoutes});
  out.push_back({"envdrop_speaker",
                 "EnvDrop's speaker: two bidirectional LSTMs over the route (BLEU)",
                 factory<EnvDropSpeakerAgent>(),
                 {CausalAttachment::kAttendedView},
                 {},
                 false,
                 {},
                 false,
                 Produces::kInstructions});
  return out;
}

std::vector<AgentKind>& table() {
  static std::vector<AgentKind> kinds = built_in();
  return kinds;
}

template <class T>
std::string quoted_list(const std::vector<T>& values) {
  std::string out;
  for (const auto& v : values) out += (out.empty() ? "\"" : ", \"") + recipe::to_string(v) + "\"";
  return out.empty() ? "none" : out;
}

std::string names() {
  std::string out;
  for (const auto& k : table()) out += (out.empty() ? "" : ", ") + k.name;
  return out;
}

}  // namespace

const std::vector<AgentKind>& agent_kinds() {
  return table();
}

void register_agent(AgentKind kind) {
  for (const auto& k : table())
    VLN_CHECK(k.name != kind.name, "agent.kind " << kind.name << " twice");
  table().push_back(std::move(kind));
}

const AgentKind& agent_kind(const Recipe& recipe) {
  for (const auto& k : table())
    if (k.name == recipe.agent_kind) return k;
  throw recipe_error(recipe, "agent.kind",
                     "unknown agent \"" + recipe.agent_kind + "\" (registered: " + names() + ")");
}

void check_recipe(const Recipe& recipe) {
  check_recipe(recipe, agent_kind(recipe).name);
}

void check_recipe(const Recipe& recipe, const std::string& name) {
  const auto found = std::find_if(table().begin(), table().end(),
                                  [&](const AgentKind& k) { return k.name == name; });
  VLN_CHECK(found != table().end(), "agent.kind " << name << " is not registered");
  const AgentKind& kind = *found;
  const bool projected = recipe.visual_projection > 0;
  if (projected && !kind.visual_projection)
    throw recipe_error(recipe, "model.visual_projection",
                       "agent.kind " + kind.name + " has no visual projection (set 0)");
  const auto& accepted = projected ? kind.projected_attachments : kind.attachments;
  if (recipe.causal &&
      std::find(accepted.begin(), accepted.end(), recipe.causal_attach) == accepted.end())
    throw recipe_error(recipe, "causal.attach",
                       "agent.kind " + kind.name + " attaches the module to " +
                           quoted_list(accepted) +
                           (projected ? " with model.visual_projection > 0" : "") + ", got \"" +
                           recipe::to_string(recipe.causal_attach) + "\"");
  if (!kind.feedback.empty() &&
      std::find(kind.feedback.begin(), kind.feedback.end(), recipe.feedback) == kind.feedback.end())
    throw recipe_error(recipe, "train.feedback",
                       "agent.kind " + kind.name + " trains with " + quoted_list(kind.feedback) +
                           ", got \"" + recipe::to_string(recipe.feedback) + "\"");
  if (recipe.back_translation.enabled() && !kind.back_translation)
    throw recipe_error(recipe, "back_translation.speaker_run",
                       "agent.kind " + kind.name +
                           " takes no part in back-translation as the "
                           "listener");
}

std::string agent_kinds_markdown() {
  std::ostringstream out;
  out << "| agent.kind | what | causal.attach | with model.visual_projection |\n"
         "|---|---|---|---|\n";
  for (const auto& k : table())
    out << "| `" << k.name << "` | " << k.description << " | " << quoted_list(k.attachments)
        << " | " << (k.visual_projection ? quoted_list(k.projected_attachments) : "refused")
        << " |\n";
  return out.str();
}

std::unique_ptr<Agent> make_agent(const Workspace& workspace, torch::Device device) {
  check_recipe(workspace.recipe);
  return agent_kind(workspace.recipe).make(workspace, device);
}

}  // namespace vln::agents
