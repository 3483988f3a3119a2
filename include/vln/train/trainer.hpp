// The recipe-driven Seq2Seq trainer (reference digest section 4; paper Section 3 for the causal
// term) and greedy evaluation of a trained run.
//
// Run directory layout (written by train_run):
//   .lock                  flock held by the running trainer (its pid): one trainer per run
//   recipe.json            the fully resolved recipe (every key)
//   run.json               seed, git revision, build info (compiler, build type, torch
//                          version, threads, device), command line, tokenizer and dataset ids
//   tokenizer.txt|.model   the tokenizer used (word vocab / sentencepiece model)
//   log.jsonl              one line per iteration ({"type":"train", loss_total, loss_il,
//                          loss_causal, lr, ...}) and per validation ({"type":"val", split, sr,
//                          spl, ne, osr, tl, ndtw, ...})
//   checkpoints/last.pt    model + optimiser + batching state + iteration + tensor checksums
//                          (every val interval, at the end, and where --stop-after or a signal
//                          stopped the run); checkpoints/best_val_unseen.pt (selected)
//   curves.png             training loss and validation SR/SPL over iterations, redrawn from
//                          log.jsonl at every validation
//   results_<split>[_last].json  written by evaluate_run / vln_eval --run (official results
//                          format), named by checkpoint (eval::run_results_path)
#pragma once

#include <torch/torch.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/data/tokenizer.hpp"
#include "vln/eval/metrics.hpp"
#include "vln/models/seq2seq.hpp"
#include "vln/train/checkpoint.hpp"
#include "vln/train/env.hpp"
#include "vln/train/recipe.hpp"

namespace vln::train {

/// Loss terms of one training rollout. total = il + alpha * causal is what is optimised.
struct RolloutLosses {
  torch::Tensor total, il, causal;  ///< 0-dim; il = sum over steps of the batch-mean CE
  std::int64_t causal_transitions = 0;
  int steps = 0;  ///< decoder steps taken (<= max_episode_len)
};

/// The Seq2Seq agent: model + the reference rollout (teacher / sample / argmax feedback).
class Seq2SeqAgent {
 public:
  /// Builds the model from the recipe sizes (torch::manual_seed(recipe.seed) first, so the
  /// initialisation is deterministic) on `device`.
  Seq2SeqAgent(const Recipe& recipe, const data::Tokenizer& tokenizer, int feature_dim,
               torch::Device device);

  models::Seq2SeqModel& model() { return model_; }
  torch::Device device() const { return device_; }

  /// Training rollout (model must be in train mode for dropout): CE against the teacher at
  /// every visited state, next input by `feedback` ("teacher" | "sample"), plus the causal
  /// loss when the module is on. Trajectories are not recorded.
  RolloutLosses train_rollout(EnvBatch& env, const std::vector<const data::Episode*>& episodes,
                              const std::string& feedback);
  /// Greedy decoding (eval mode, no grad) -> one results entry per episode: the start state,
  /// then the state after every step until <end> (not appended) or max_episode_len.
  std::vector<eval::AgentResult> decode_greedy(EnvBatch& env,
                                               const std::vector<const data::Episode*>& episodes);

  /// The encoder input of one instruction (Seq2Seq convention; ablations applied).
  std::vector<std::int64_t> encode(const std::string& instruction) const;

 private:
  RolloutLosses rollout(EnvBatch& env, const std::vector<const data::Episode*>& episodes,
                        const std::string& feedback, bool train,
                        std::vector<eval::AgentResult>* results);
  torch::Tensor features(const EnvBatch& env) const;

  const Recipe& recipe_;
  const data::Tokenizer& tokenizer_;
  int feature_dim_;
  torch::Device device_;
  models::Seq2SeqModel model_{nullptr};
};

/// Everything a recipe needs from disk: dataset, graphs, features, tokenizer, episodes.
struct Workspace {
  /// Loads the dataset named by the recipe. The tokenizer: `tokenizer_file` if non-empty
  /// (a run's saved tokenizer), else built (word) or trained (sentencepiece) from the train
  /// split. Nothing is written: train_run keeps the tokenizer in the run dir, and the dataset
  /// stays read-only.
  Workspace(const Recipe& recipe, const std::string& tokenizer_file = "");

  Recipe recipe;
  std::string data_dir, connectivity_dir, feature_file;  ///< feature_file "" = no-vision
  std::shared_ptr<const graph::NavGraphSet> graphs;      ///< shared so a decode can hand it on
  std::shared_ptr<const sim::NavigableCache> nav_cache;
  std::unique_ptr<data::FeatureStore> features;  ///< null in no-vision mode
  std::unique_ptr<data::Tokenizer> tokenizer;
  std::vector<data::Episode> train_episodes;
  std::string dataset_fingerprint;  ///< hash of the train split file + feature name/dim

  int feature_dim() const { return features ? features->dim() : 0; }
  ModelSignature signature() const;
  /// Episodes of a split, capped by recipe.max_val_episodes.
  std::vector<data::Episode> split_episodes(const std::string& split) const;
  /// Path of the split file (for error messages and the evaluator).
  std::string split_path(const std::string& split) const;
};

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
};

struct TrainSummary {
  std::int64_t iterations = 0;  ///< completed at exit
  double last_loss_total = 0, first_loss_total = 0;
  double best_sr = -1;  ///< best validation SR on the selection split
  std::int64_t best_iteration = 0;
  double last_validated_sr = -1;  ///< the last validation's SR on the selection split
  std::int64_t last_validated_iteration = 0;
  double seconds = 0;
  int stopped_by_signal = 0;  ///< the signal that stopped the run, 0 = none
};

/// Train per the recipe into options.run_dir, holding its lock. Errors are vln::DataError (bad
/// data/recipe, a run dir in use, a changed key on --resume, an empty split, divergence).
TrainSummary train_run(const Recipe& recipe, const TrainOptions& options);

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

/// Greedy-decode `episodes` with a trained run's checkpoint: "best" (or "") =
/// checkpoints/best_val_unseen.pt, "last", or a path. data_dir/connectivity override the run's
/// recipe when non-empty (the features and graphs are loaded from there). The run's saved
/// tokenizer is used; a checkpoint that does not match the recipe/dataset -> DataError.
/// `ablate` = "vision" (features zeroed) or "language" (empty instruction) decodes the trained
/// model with that input removed at test time only (a diagnostic: how much the trained policy
/// leans on it); "" = as trained. Anything else -> DataError naming --ablate.
DecodedRun decode_run(const std::string& run_dir, const std::vector<data::Episode>& episodes,
                      const std::string& checkpoint = "best", const std::string& data_dir = "",
                      const std::string& connectivity = "", bool progress = true,
                      const std::string& ablate = "");

/// Greedy-decode `split` with a trained run's checkpoint ("best", "last" or a path) and score
/// it with vln::eval. data_dir/connectivity override the run's recipe when non-empty. Writes
/// eval::run_results_path(run, split, checkpoint, ablate), named by checkpoint; a checkpoint
/// from outside the run -> DataError. A checkpoint that does not match the
/// recipe/dataset -> DataError.
RunEvaluation evaluate_run(const std::string& run_dir, const std::string& split,
                           const std::string& checkpoint = "best", const std::string& data_dir = "",
                           const std::string& connectivity = "", bool progress = true,
                           const std::string& ablate = "");

/// Draws a run's log.jsonl as a picture: the imitation loss per step (trailing mean), the
/// causal loss when the run has one, and greedy validation SR and SPL (%) per split. A line
/// that is not a log record -> DataError naming the log and the line.
void write_training_curves(const std::string& log_path, const std::string& png_path);

/// Set LibTorch intra-op threads to `threads`, OpenBLAS (if loaded) to 1 thread, and keep
/// freed tensor memory in the heap (glibc) so training steps do not page-fault it back in.
void configure_runtime(int threads);

}  // namespace vln::train
