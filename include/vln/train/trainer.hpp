// The generic trainer: any agent of vln::agents (recipe key agent.kind) trained from a recipe
// into a run directory, checkpointed, validated and resumable.
//
// Run directory layout (written by train_run):
//   .lock                  flock held by the running trainer (its pid): one trainer per run
//   recipe.json            the fully resolved recipe (every key)
//   run.json               seed, git revision, build info (compiler, build type, torch
//                          version, threads, device), command line, tokenizer and dataset ids
//   tokenizer.txt|.model   the tokenizer used (word vocab / sentencepiece model)
//   log.jsonl              one line per iteration ({"type":"train", "terms": [names],
//                          loss_total, loss_<name> for each term, lr, the agent's stats}) and
//                          per validation ({"type":"val", split, sr, spl, ne, osr, tl, ndtw, ...})
//   checkpoints/last.pt    the agent's modules + optimisers + RNG state + batching and
//                          selection state + iteration + tensor checksums (every val interval,
//                          at the end, and where --stop-after or a signal stopped the run);
//                          checkpoints/best_val_unseen.pt (selected)
//   curves.png             each loss term and validation SR/SPL over iterations, redrawn from
//                          log.jsonl at every validation
//   results_<split>[_last].json  written by evaluate_run / vln_eval --run (official results
//                          format), named by checkpoint (eval::run_results_path)
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/recipe/recipe.hpp"
#include "vln/train/curves.hpp"
#include "vln/train/distributed.hpp"
#include "vln/train/runtime.hpp"

namespace vln::train {

struct TrainOptions {
  std::string run_dir;  ///< created if needed
  bool resume = false;  ///< continue from run_dir/checkpoints/last.pt
  /// Recipe keys --resume may change ("train.iters"); any other difference from the run's
  /// recipe.json is refused. Accepted changes update recipe.json and are recorded in run.json
  /// ("resume_changes": key, old, new, iteration) and log.jsonl ({"type":"recipe_change"}).
  std::vector<std::string> allow_change;
  bool progress = true;  ///< show a progress bar
  /// Stop (after checkpointing) once this many iterations are done, as if interrupted; -1 =
  /// run to recipe.iters. Used to test that resuming gives the uninterrupted result.
  std::int64_t stop_after = -1;
  std::string command_line;  ///< recorded in run.json
  /// Set (to the signal number) by a signal handler: training stops before the next iteration
  /// and checkpoints the last one finished, as --stop-after does. Null = not watched.
  const std::atomic<int>* stop_signal = nullptr;
  /// Data-parallel training (distributed_from_environment): every rank trains on its shard of
  /// each batch (train.batch_size / world_size episodes) and all-reduces the gradients; rank 0
  /// alone holds the run dir's lock, writes its files, validates and checkpoints. On --resume
  /// every rank reads checkpoints/last.pt (a shared or copied run dir). Unset = one process.
  std::optional<DistributedConfig> distributed;
};

struct TrainSummary {
  std::int64_t iterations = 0;  ///< completed at exit
  double last_loss_total = 0, first_loss_total = 0;
  double best_sr = -1;    ///< best validation SR on the selection split (route agents)
  double best_bleu = -1;  ///< speakers: the selected validation BLEU x100
  double best_nll = -1;   ///< speakers: the lowest validation NLL per token (best_*_loss.pt)
  std::int64_t best_nll_iteration = 0;
  std::int64_t best_iteration = 0;
  double last_validated_sr = -1;    ///< the last validation's SR on the selection split
  double last_validated_bleu = -1;  ///< speakers: the last validation's BLEU x100
  std::int64_t last_validated_iteration = 0;
  double seconds = 0;
  int stopped_by_signal = 0;  ///< the signal that stopped the run, 0 = none
};

/// Train per the recipe into options.run_dir, holding its lock. Errors are vln::DataError (bad
/// data/recipe, a run dir in use, a changed key on --resume, an empty split, divergence).
TrainSummary train_run(const recipe::Recipe& recipe, const TrainOptions& options);

}  // namespace vln::train
