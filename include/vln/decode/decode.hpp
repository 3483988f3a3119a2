// Decoding with a trained run's checkpoint, and scoring it: what `vln_eval --run` does.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/core/progress.hpp"
#include "vln/data/episode.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::decode {

struct RunEvaluation {
  eval::EvalReport report;
  std::string results_path;
  std::string checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
};

struct DecodedRun {
  std::vector<eval::AgentResult> results;  ///< one per episode, in episode order
  std::string checkpoint_path;
  std::int64_t checkpoint_iteration = 0;
  int batch_size = 0;
  /// The graphs the episodes were decoded on, for scoring them without reading the
  /// connectivity again.
  std::shared_ptr<const graph::NavGraphSet> graphs;
};

/// Decode `episodes` with a trained run's checkpoint: "best" (or "") =
/// checkpoints/best_val_unseen.pt, "last", or a path. data_dir/connectivity override the run's
/// recipe when non-empty (the features and graphs are loaded from there). The run's saved
/// tokenizer is used; a checkpoint that does not match the recipe/dataset -> DataError.
/// `ablate` = "vision" (features zeroed) or "language" (empty instruction) decodes the trained
/// model with that input removed at test time only (a diagnostic: how much the trained policy
/// leans on it); "" = as trained. Anything else -> DataError naming --ablate. `decoding`:
/// greedy (default), beam or state_factored with its beam size (an agent without that search,
/// or "pragmatic" until the speaker's rescoring is here -> DataError naming --decode).
DecodedRun decode_run(const std::string& run_dir, const std::vector<data::Episode>& episodes,
                      const std::string& checkpoint = "best", const std::string& data_dir = "",
                      const std::string& connectivity = "", bool progress = true,
                      const std::string& ablate = "", const agents::DecodeOptions& decoding = {});

/// Decode `split` with a trained run's checkpoint ("best", "last" or a path) as `decoding` says
/// and score it with vln::eval. data_dir/connectivity override the run's recipe when non-empty.
/// Writes eval::run_results_path(run, split, checkpoint, ablate, eval::decoding_tag(decoding)),
/// named by checkpoint and decoding (greedy: results_<split>.json); a checkpoint
/// from outside the run -> DataError. A checkpoint that does not match the
/// recipe/dataset -> DataError.
RunEvaluation evaluate_run(const std::string& run_dir, const std::string& split,
                           const std::string& checkpoint = "best", const std::string& data_dir = "",
                           const std::string& connectivity = "", bool progress = true,
                           const std::string& ablate = "",
                           const agents::DecodeOptions& decoding = {});

}  // namespace vln::decode
