#include "vln/train/selection.hpp"

#include <cmath>

namespace vln::train {

const char* const kSelectionRule =
    "higher val SR by more than one binomial standard error of the selected SR replaces the "
    "selected checkpoint; within one standard error the lower NE wins";

const char* const kSpeakerSelectionRule =
    "higher val BLEU replaces the selected checkpoint";

const char* selection_rule(const ValidationScore& score) {
  return score.bleu >= 0 ? kSpeakerSelectionRule : kSelectionRule;
}

nlohmann::json ValidationScore::to_json() const {
  if (bleu >= 0) return {{"iteration", iteration}, {"bleu", bleu}, {"episodes", episodes}};
  return {
      {"iteration", iteration}, {"sr", success_rate}, {"ne", nav_error}, {"episodes", episodes}};
}

ValidationScore ValidationScore::from_json(const nlohmann::json& j) {
  ValidationScore s;
  s.iteration = j.at("iteration").get<std::int64_t>();
  s.episodes = j.at("episodes").get<std::int64_t>();
  if (j.contains("bleu")) {
    s.bleu = j.at("bleu").get<double>();
    return s;
  }
  s.success_rate = j.at("sr").get<double>();
  s.nav_error = j.at("ne").get<double>();
  return s;
}

double success_rate_standard_error(double success_rate, std::int64_t episodes) {
  if (episodes <= 0) return 0;
  return std::sqrt(success_rate * (1 - success_rate) / static_cast<double>(episodes));
}

bool replaces_selected(const ValidationScore& candidate,
                       const std::optional<ValidationScore>& selected) {
  if (!selected) return true;
  if (candidate.bleu >= 0) return candidate.bleu > selected->bleu;
  const double margin = success_rate_standard_error(selected->success_rate, selected->episodes);
  const double gain = candidate.success_rate - selected->success_rate;
  if (gain > margin) return true;
  if (gain < -margin) return false;
  return candidate.nav_error < selected->nav_error;
}

}  // namespace vln::train
