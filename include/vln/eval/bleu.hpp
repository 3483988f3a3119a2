// BLEU of generated instructions, as Speaker-Follower's eval_speaker.py scores a speaker
// (reference digest 5.3): corpus BLEU-4 with multi-bleu.perl's rules.
//  - n-gram precisions p_1..p_4 over the corpus: each hypothesis n-gram counts at most as often
//    as it occurs in any one of its references (clipping by the maximum over references);
//    denominators are the hypotheses' n-gram counts (max(0, length - n + 1) per sentence).
//  - r = sum over sentences of the reference length closest to the hypothesis length, ties to
//    the shorter reference; c = total hypothesis length; brevity penalty exp(1 - r / c) when
//    c < r, else 1 (0 when c = 0).
//  - BLEU = BP * exp(mean log p_n); no smoothing: a zero precision gives 0.
// NLTK's corpus_bleu (default weights, no smoothing) agrees except that it counts at least one
// n-gram per sentence in a denominator, so the two differ when a hypothesis is shorter than 4.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/generated_instructions.hpp"

namespace vln::eval {

using Sentence = std::vector<std::string>;

/// Values are fractions in [0, 1] (reports multiply BLEU and precisions by 100).
struct BleuScore {
  double bleu = 0;
  double unpenalized_bleu = 0;  ///< BLEU without the brevity penalty
  double brevity_penalty = 0;
  std::array<double, 4> precisions{};     ///< p_1..p_4 (0 where there are no n-grams)
  std::array<std::int64_t, 4> matches{};  ///< clipped n-gram matches, n = 1..4
  std::array<std::int64_t, 4> ngrams{};   ///< hypothesis n-grams, n = 1..4
  std::int64_t hypothesis_length = 0;     ///< c
  std::int64_t reference_length = 0;      ///< r
};

/// Corpus BLEU-4 of hypotheses[i] against references[i] (at least one reference each; tokens
/// compared as strings). Sizes must match (else vln::InternalError).
BleuScore corpus_bleu(const std::vector<std::vector<Sentence>>& references,
                      const std::vector<Sentence>& hypotheses);

/// A speaker's BLEU on a split.
struct InstructionScore {
  BleuScore bleu;
  std::size_t paths_scored = 0;
  std::size_t paths_skipped = 0;  ///< fewer than references_per_path instructions
  int references_per_path = 3;
  std::vector<std::int64_t> skipped_path_ids;
};

/// eval_speaker.py's procedure: one hypothesis per path of `split` (data::hypotheses_per_path:
/// every path needs one, unknown instr_ids are errors naming `source`), references = the path's
/// first `references_per_path` instructions split with data::split_sentence (lower-cased), a
/// path with fewer instructions skipped; the hypothesis words as given. `split_name` names the
/// split in errors (e.g. its file).
InstructionScore score_instructions(const std::vector<data::Episode>& split,
                                    const data::GeneratedInstructions& generated,
                                    const std::string& source, const std::string& split_name,
                                    int references_per_path = 3);

/// "bleu 23.45  unpenalized_bleu 24.10" style table: BLEU, unpenalized BLEU and precisions
/// x100, BP, lengths, paths scored and skipped.
std::string format_instruction_table(const InstructionScore& score);
/// JSON (indent 2): {"bleu", "unpenalized_bleu", "precisions": [4], (x100) "brevity_penalty"
/// (fraction), "hypothesis_length", "reference_length", "paths_scored", "paths_skipped",
/// "skipped_path_ids"}.
std::string format_instruction_json(const InstructionScore& score);

}  // namespace vln::eval
