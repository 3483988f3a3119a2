// Speaker-Follower's pragmatic inference (reference digest 5.5): the follower proposes candidate
// routes (beam or state-factored search), the speaker scores how likely each route makes the
// instruction, and the route with the best lambda * s_S / sigma_S + (1 - lambda) * s_F / sigma_F
// is taken. s_F = sum log P_F(actions | instruction), s_S = sum log P_S(words | route); sigma_*
// are their standard deviations over every candidate of the split decoded.
//
// Lambda is chosen on a split named by the caller (by SR, ties by NE) and then applied to the
// reported split; choosing it on the reported split itself is refused unless asked for (the
// reference picks between lambda 0 and 0.95 on the split it reports), and the choice is recorded
// beside the results either way.
#pragma once

#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/data/episode.hpp"
#include "vln/eval/results.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::decode {

struct PragmaticOptions {
  /// The follower's candidate search: "beam" or "state_factored" with beam_size K (the
  /// reference's pragmatic runs: state-factored, K = 40).
  agents::DecodeOptions search{"state_factored", 40};
  std::string speaker_run;                  ///< a speaker run directory (required)
  std::string speaker_checkpoint = "best";  ///< "best" | "last" | a path
  std::optional<double> lambda;             ///< fixed lambda in [0, 1]; else chosen on lambda_split
  std::string lambda_split = "val_seen";    ///< where lambda is chosen
  bool select_on_reported_split = false;    ///< allow lambda_split == the reported split
  std::vector<double> lambda_grid;          ///< empty = 0, 0.05, ..., 1 (and 0.95, the paper's)
  /// The results trajectory is every state the search visited, in order (the leaderboard's
  /// rule; TL becomes the search's whole walk), instead of the chosen route.
  bool physical_traversal = false;
};

struct PragmaticDecode {
  std::vector<eval::AgentResult> results;  ///< one per episode, in episode order
  std::shared_ptr<const graph::NavGraphSet> graphs;
  std::string checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
  double lambda = 0;
  /// What was chosen and from what: the runs and checkpoints, the search, lambda and where it
  /// came from (the sweep's SR/NE/SPL per lambda on lambda_split), sigma_S and sigma_F.
  nlohmann::json choice;
};

/// Pragmatic decoding of `episodes` (the split `split`) with the follower run `run_dir`
/// (checkpoint "best", "last" or a path) and options.speaker_run. DataError: a run that is not a
/// follower / not a speaker, a lambda outside [0, 1], lambda_split == split without
/// select_on_reported_split, a search mode other than beam / state_factored.
PragmaticDecode decode_pragmatic(const std::string& run_dir, const std::string& checkpoint,
                                 const std::string& split,
                                 const std::vector<data::Episode>& episodes,
                                 const PragmaticOptions& options, const std::string& data_dir = "",
                                 const std::string& connectivity = "", bool progress = true);

/// The rescoring rule on one episode's candidates: the index maximising
/// lambda * s_S / sigma_S + (1 - lambda) * s_F / sigma_F (first on ties). Exposed for tests.
std::size_t pragmatic_choice(const std::vector<double>& speaker_scores,
                             const std::vector<double>& follower_scores, double lambda,
                             double sigma_speaker, double sigma_follower);

}  // namespace vln::decode
