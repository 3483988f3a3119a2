// How a speaker chooses and ends its words (recipe decode.speaker_rule), shared by both
// speakers: by default as the speaker's own code base decodes (reference digest 9), so that an
// imported reference speaker writes the instructions the reference writes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "vln/data/tokenizer.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::agents {

/// Whose speaker: the rules differ (digest 9).
enum class SpeakerCodeBase { kSpeakerFollower, kEnvDrop };

struct SpeakerDecodingRule {
  std::vector<std::int64_t> forbidden;  ///< ids whose logits are -inf at every step
  bool empty_without_eos = false;       ///< EnvDrop's shrink: no <EOS> within the limit -> empty
  std::int64_t dropped_first = -1;      ///< EnvDrop's shrink: a leading <BOS> is dropped
};

/// `reference`: EnvDrop forbids only <UNK> and shrinks (a leading <BOS> dropped, no <EOS> ->
/// empty); Speaker-Follower forbids nothing and keeps the words. `strict` (either): <UNK>,
/// <PAD> and a dedicated <BOS> start token forbidden, the words kept.
SpeakerDecodingRule speaker_decoding_rule(const recipe::Recipe& recipe,
                                          const data::Tokenizer& tokenizer,
                                          SpeakerCodeBase code_base);

/// The instruction of one decoded row under `rule`: `emitted` holds the ids chosen before the
/// first <EOS> (or every id chosen, when `ended` is false: no <EOS> within the limit).
std::vector<std::int64_t> finish_instruction(const std::vector<std::int64_t>& emitted, bool ended,
                                             const SpeakerDecodingRule& rule);

/// DataError naming tokenizer.convention when the vocabulary has no start token (MatterSim's)
/// and agent `kind` feeds one.
void require_start_token(const recipe::Recipe& recipe, const data::Tokenizer& tokenizer,
                         const std::string& kind);

}  // namespace vln::agents
