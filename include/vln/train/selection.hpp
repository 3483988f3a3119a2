// Which validation checkpoint a run keeps as its selected one (checkpoints/best_val_unseen.pt).
//
// The rule, stated once: a new validation on the selection split replaces the selected
// checkpoint when its success rate is higher by more than one binomial standard error of the
// selected SR (sqrt(p (1 - p) / n), n = episodes scored); within one standard error either way
// the two cannot be ranked by SR, and the lower navigation error (a continuous, less noisy
// measure) wins; otherwise the selected checkpoint stays. A speaker's validation is its corpus
// BLEU (bleu >= 0): a higher BLEU replaces the selected checkpoint (the reference keeps the best
// val BLEU).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

namespace vln::train {

/// One validation of the selection split.
struct ValidationScore {
  std::int64_t iteration = 0;
  double success_rate = 0;  ///< in [0, 1]
  double nav_error = 0;     ///< metres
  std::int64_t episodes = 0;
  double bleu = -1;  ///< speakers: corpus BLEU x100 (then SR and NE are unused); -1 otherwise

  nlohmann::json to_json() const;
  static ValidationScore from_json(const nlohmann::json& j);
};

/// The rule's text, recorded in log.jsonl and printed at the end of training.
extern const char* const kSelectionRule;
extern const char* const kSpeakerSelectionRule;
/// The rule that applies to `score` (a speaker's or a follower's).
const char* selection_rule(const ValidationScore& score);

/// One binomial standard error of a success rate measured on n episodes (0 when n == 0).
double success_rate_standard_error(double success_rate, std::int64_t episodes);

/// True when `candidate` replaces `selected` (always when nothing is selected yet).
bool replaces_selected(const ValidationScore& candidate,
                       const std::optional<ValidationScore>& selected);

}  // namespace vln::train
