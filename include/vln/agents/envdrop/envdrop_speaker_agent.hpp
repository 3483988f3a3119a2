// EnvDrop's speaker (Tan, Yu, Bansal 2019; reference digest 6.4), agent.kind "envdrop_speaker":
// vln::models::EnvDropSpeakerModel reading a route through EnvDrop's panoramic environment
// (sim::PanoramicEnv: at each viewpoint of episode.path the 36 view rows and the candidate row of
// the move to the next viewpoint; a zero row for the final STOP step), trained with teacher
// forcing (cross-entropy averaged over the non-PAD target tokens), decoding greedily at most
// kMaxDecode tokens, by default as EnvDrop does (only <UNK> forbidden; shrink: an instruction
// without <EOS> is empty; decode.speaker_rule). Validated and selected by BLEU
// (Produces::kInstructions).
//
// With causal.enabled the Causal Understanding Module on the encoder's attended view
// (`attended_view`: f~_t, the move's candidate row -> f~_{t+1} along the route, running
// statistics), as the Speaker-Follower speaker has it.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/agents/speaker_decoding.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/envdrop_speaker.hpp"
#include "vln/sim/panoramic_env.hpp"

namespace vln::agents {

/// One greedily decoded row: the ids chosen before the first <EOS>, and whether one came.
struct EmittedWords {
  std::vector<std::int64_t> ids;
  bool ended = false;
  bool operator==(const EmittedWords& other) const {
    return ids == other.ids && ended == other.ended;
  }
};

class EnvDropSpeakerAgent : public Agent,
                            public ReferenceWeights,
                            public RouteScorer,
                            public BackTranslationSpeaker {
 public:
  static constexpr int kMaxDecode = 120;  ///< EnvDrop maxDecode

  /// Builds the model (torch::manual_seed(recipe.seed) first), its optimiser (train.optimizer)
  /// and an environment of recipe.batch_size agents. model.visual_projection > 0 or a causal
  /// attachment other than attended_view -> DataError naming the key.
  EnvDropSpeakerAgent(const Workspace& workspace, torch::Device device);

  std::string kind() const override { return "envdrop_speaker"; }
  Produces produces() const override { return Produces::kInstructions; }
  /// Teacher forcing on the episodes' routes (path) and instructions: term "ce".
  StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool diagnose) override;
  /// A speaker writes instructions, not routes: refuses (DataError naming --run).
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  /// One greedy instruction per episode's route, its tokens as EnvDrop's evaluator reads them
  /// (decode.speaker_rule; the vocabulary entry of each id); another mode -> DataError.
  std::vector<std::vector<std::string>> describe(const std::vector<const data::Episode*>& episodes,
                                                 const DecodeOptions& options) override;
  std::optional<InstructionNll> instruction_nll(
      const std::vector<const data::Episode*>& episodes) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  nlohmann::json signature() const override;
  ReferenceWeights* reference_weights() override { return this; }
  /// EnvDrop's speaker checkpoint {encoder, decoder} (envdrop_speaker_reference.cpp).
  ReferenceLayout reference_layout() const override;
  torch::nn::Module& reference_module() override;
  /// The route "candidates" [B,T,R], "views" [B,T,36,R], "lengths" [B]; then "words" [B,L] from
  /// a zero state (logits [B,L,vocab]) or "decode": true (the greedy instructions' tokens).
  nlohmann::json probe(const nlohmann::json& inputs) override;

  /// Greedy rows per route (eval mode, no gradient): the ids before <EOS>, at most kMaxDecode,
  /// never the rule's forbidden ids. `visual_mask` as the encoder's (undefined = none: eval
  /// mode draws no feature dropout).
  std::vector<EmittedWords> generate(const std::vector<const data::Episode*>& episodes,
                                     const torch::Tensor& visual_mask = {});

  BackTranslationSpeaker* back_translation_speaker() override { return this; }
  /// generate() as the texts back-translation trains on (EnvDrop's rule: an unfinished row
  /// loses its last word to <EOS>, a row is read up to its first <PAD>), in chunks of
  /// recipe.batch_size; visual_mask [B, T >= each chunk's longest route, F] or undefined.
  std::vector<std::string> back_translate(const std::vector<const data::Episode*>& episodes,
                                          const torch::Tensor& visual_mask) override;
  RouteScorer* route_scorer() override { return this; }
  /// s_S = the sum of log P(words + EOS | route) under teacher forcing, in chunks of
  /// recipe.batch_size, eval mode.
  std::vector<double> score_routes(const std::vector<const data::Episode*>& episodes) override;

  /// The decoder targets of one instruction: words + EOS, cut to tokenizer.max_length.
  std::vector<std::int64_t> targets(const std::string& instruction) const;
  /// The routes of `episodes` read through the environment (CPU tensors moved to the device).
  /// DataError naming the episode when a hop of the path is not one of the candidates.
  models::SpeakerRoute read_routes(const std::vector<const data::Episode*>& episodes);
  models::EnvDropSpeakerModel& model() { return model_; }

 private:
  torch::Tensor padded_targets(const std::vector<const data::Episode*>& episodes) const;
  torch::Tensor teacher_forced_ce(
      const models::EnvDropSpeakerEncoding& encoded, const torch::Tensor& targets,
      torch::nn::functional::CrossEntropyFuncOptions::reduction_t reduction);
  /// Copies agent i's row of the move to `next` (or leaves the zero STOP row) into `out`;
  /// returns the environment choice (candidate index, or the STOP index).
  int route_step(std::size_t i, const data::Episode& episode, std::size_t t, float* out);
  void add_causal_term(const models::SpeakerRoute& route,
                       const models::EnvDropSpeakerEncoding& encoded, const torch::Tensor& ce,
                       bool diagnose, StepLosses& out);
  std::vector<torch::Tensor> all_parameters();
  std::string back_translated_text(const EmittedWords& row) const;
  std::vector<EmittedWords> greedy(const models::EnvDropSpeakerEncoding& encoded);
  std::vector<std::string> instruction_tokens(const EmittedWords& row) const;

  const Workspace& workspace_;
  const Recipe& recipe_;
  torch::Device device_;
  models::EnvDropSpeakerModel model_{nullptr};
  models::CausalModule causal_{nullptr};  ///< null unless causal.enabled
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  sim::PanoramicEnv env_;
  std::vector<float> candidate_rows_;  ///< scratch for one agent's candidate rows
  SpeakerDecodingRule decoding_;
};

}  // namespace vln::agents
