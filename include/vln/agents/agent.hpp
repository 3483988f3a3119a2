// The agent interface the generic trainer (vln::train) hosts: one implementation per folder
// (agents/seq2seq, ...), picked by the recipe key `agent.kind` (make_agent).
//
// An agent owns its networks, its optimisers (from the recipe: train.optimizer) and its
// environment batches. The trainer only asks it for a training step (named loss terms it sums,
// logs and draws), for decoding, for what a checkpoint holds, and for a signature a checkpoint
// must match.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "vln/agents/capabilities.hpp"
#include "vln/agents/reference_weights.hpp"
#include "vln/agents/workspace.hpp"
#include "vln/data/episode.hpp"
#include "vln/eval/results.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::agents {

/// One training step's loss. `total` is what the trainer differentiates; `terms` are the
/// named parts (0-dim, logged as loss_<name> in log.jsonl and drawn in curves.png, in this
/// order); `stats` are numbers logged beside them (steps, transitions, R^2, ...).
struct StepLosses {
  torch::Tensor total;
  std::vector<std::pair<std::string, torch::Tensor>> terms;
  nlohmann::json stats = nlohmann::json::object();
};

/// How to decode. Greedy is every agent's; an agent without a search refuses "beam" and
/// "state_factored" with a DataError naming --decode.
struct DecodeOptions {
  /// "greedy" (argmax rollout) | "beam" (beam search of width beam_size) | "state_factored"
  /// (best-first search, one hypothesis per world state, until beam_size routes completed;
  /// digest 5.5). The follower implements all three (FollowerAgent::candidates).
  std::string mode = "greedy";
  int beam_size = 1;  ///< K of "beam" and "state_factored"; ignored by "greedy"
};

struct NamedModule {
  std::string name;
  torch::nn::Module* module = nullptr;
};
struct NamedOptimizer {
  std::string name;
  torch::optim::Optimizer* optimizer = nullptr;
};

/// What an agent's decoding produces, and so how the trainer validates it: routes (scored
/// with SR/SPL/NE; follower agents) or instructions (scored with BLEU; speakers).
enum class Produces { kRoutes, kInstructions };

/// A speaker's teacher-forced negative log-likelihood of instructions: summed over the target
/// tokens (words and EOS), and how many there were.
struct InstructionNll {
  double sum = 0;
  std::int64_t tokens = 0;
};

class Agent {
 public:
  virtual ~Agent() = default;
  virtual std::string kind() const = 0;
  virtual Produces produces() const { return Produces::kRoutes; }

  /// One training step on `episodes` (at most recipe.batch_size x batches_per_step()), with the
  /// modules in train mode; gradients are the trainer's business (it calls total.backward()).
  /// `diagnose` asks for the costlier diagnostics (gradient ratios) this iteration.
  virtual StepLosses train_step(const std::vector<const data::Episode*>& episodes,
                                bool diagnose) = 0;
  /// How many consecutive batches of recipe.batch_size one train_step consumes: EnvDrop's
  /// `sample` feedback rolls out teacher-forced on one batch and sampled on the next (digest
  /// 6.3), so it asks for 2. The trainer draws that many batches' episodes at once.
  virtual int batches_per_step() const { return 1; }
  /// The parameter groups whose gradient norms the trainer clips (each separately) to
  /// recipe.grad_clip when it is > 0. Default: every parameter as one group.
  virtual std::vector<std::vector<torch::Tensor>> gradient_clip_groups() { return {parameters()}; }

  /// Decode `episodes` (at most recipe.batch_size) in eval mode without gradients: one results
  /// entry per episode, in order.
  virtual std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                                const DecodeOptions& options) = 0;
  /// Agents that produce instructions: one instruction (words, reading order) per episode's
  /// route. Route agents refuse (DataError).
  virtual std::vector<std::vector<std::string>> describe(
      const std::vector<const data::Episode*>& episodes, const DecodeOptions& options);
  /// Speakers: the NLL of the episodes' own instructions given their routes (at most
  /// recipe.batch_size), in eval mode without gradients: the trainer's validation loss, by
  /// which it keeps a best-by-loss checkpoint beside the best-by-BLEU one. Others: nullopt.
  virtual std::optional<InstructionNll> instruction_nll(
      const std::vector<const data::Episode*>& /*episodes*/) {
    return std::nullopt;
  }

  /// Weights a reference code base trained can be imported into this agent (vln_import): its
  /// layout and probe, or null when it has no reference counterpart.
  virtual ReferenceWeights* reference_weights() { return nullptr; }
  /// The optional capabilities of capabilities.hpp, or null where the agent has none.
  virtual RouteProposer* route_proposer() { return nullptr; }
  virtual RouteScorer* route_scorer() { return nullptr; }
  virtual BackTranslationSpeaker* back_translation_speaker() { return nullptr; }
  virtual BackTranslationListener* back_translation_listener() { return nullptr; }

  /// Everything a checkpoint saves and loads, by stable names.
  virtual std::vector<NamedModule> modules() = 0;
  virtual std::vector<NamedOptimizer> optimizers() = 0;
  /// What must match between a checkpoint and the agent that loads it (architecture sizes,
  /// attachments, tokenizer and dataset ids).
  virtual nlohmann::json signature() const = 0;

  /// Every parameter of every module (for finiteness checks and counts).
  std::vector<torch::Tensor> parameters();
  /// Put every module in train (true) or eval (false) mode.
  void set_training(bool on);
};

/// recipe.word_vectors for the workspace's word vocabulary as {vectors [vocab, dim] float,
/// found [vocab] bool} on the CPU, or nullopt when the recipe names none. DataError naming
/// model.word_embedding when the file's dimension differs from it.
std::optional<std::pair<torch::Tensor, torch::Tensor>> recipe_word_vectors(const Workspace& ws);

/// The optimiser named by recipe.optimizer ("adam" | "rmsprop" | "sgd") over `parameters`, with
/// recipe.lr, recipe.weight_decay and (rmsprop, sgd) recipe.momentum. An unknown name ->
/// DataError naming train.optimizer.
std::unique_ptr<torch::optim::Optimizer> make_optimizer(const Recipe& recipe,
                                                        std::vector<torch::Tensor> parameters);

}  // namespace vln::agents
