#include "vln/agents/speaker_decoding.hpp"

namespace vln::agents {

SpeakerDecodingRule speaker_decoding_rule(const recipe::Recipe& recipe,
                                          const data::Tokenizer& tokenizer,
                                          SpeakerCodeBase code_base) {
  SpeakerDecodingRule rule;
  if (recipe.speaker_rule == recipe::SpeakerRule::kStrict) {
    rule.forbidden = {tokenizer.unk_id(), tokenizer.pad_id()};
    const auto bos = tokenizer.bos_id();
    // A start token that is also a word (Speaker-Follower's id 3) stays a word.
    if (bos >= 0 && tokenizer.decode({bos}).empty()) rule.forbidden.push_back(bos);
    return rule;
  }
  if (code_base == SpeakerCodeBase::kEnvDrop) {
    rule.forbidden = {tokenizer.unk_id()};
    rule.empty_without_eos = true;
    rule.dropped_first = tokenizer.bos_id();
  }
  return rule;
}

std::vector<std::int64_t> finish_instruction(const std::vector<std::int64_t>& emitted, bool ended,
                                             const SpeakerDecodingRule& rule) {
  if (!ended && rule.empty_without_eos) return {};
  const bool drop =
      !emitted.empty() && rule.dropped_first >= 0 && emitted.front() == rule.dropped_first;
  return {emitted.begin() + (drop ? 1 : 0), emitted.end()};
}

void require_start_token(const recipe::Recipe& recipe, const data::Tokenizer& tokenizer,
                         const std::string& kind) {
  if (tokenizer.has_start_token()) return;
  throw recipe::recipe_error(recipe, "tokenizer.convention",
                             "agent.kind " + kind + " feeds a start token, and a \"" +
                                 data::to_string(recipe.tokenizer_convention) +
                                 "\" vocabulary has none (MatterSim's serves Seq2Seq only)");
}

}  // namespace vln::agents
