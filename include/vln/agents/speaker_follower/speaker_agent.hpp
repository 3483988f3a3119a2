// The Speaker-Follower speaker (Fried et al. 2018; reference digest 5.3), agent.kind "speaker":
// vln::models::SpeakerModel reading a route through SF's panoramic environment
// (sim::SpeakerFollowerEnv: the panorama at each viewpoint of the route and the embedding of the
// action that moves to the next one, STOP at the end), trained with teacher forcing (NLL summed
// over words, PAD ignored), decoding instructions greedily or with beam search, and scoring an
// instruction given a route (the speaker score s_S of pragmatic inference).
//
// The decoder starts from the tokenizer's start token: vln's own <BOS>, or with
// tokenizer.convention speaker_follower (an imported SF speaker) id 3, which in SF's vocabulary
// is the word "the", as SF feeds it. Decoding masks nothing and keeps an instruction without
// <EOS>, as SF does (decode.speaker_rule strict forbids <UNK>, <PAD> and a <BOS> start token).
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/agents/speaker_decoding.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/speaker.hpp"
#include "vln/sim/speaker_follower_env.hpp"

namespace vln::agents {

class SpeakerAgent : public Agent, public ReferenceWeights, public RouteScorer {
 public:
  static constexpr int kAttentionDim = 256;  ///< SF 256

  /// Builds the model (torch::manual_seed(recipe.seed) first), its optimiser and an environment
  /// of recipe.batch_size agents; with causal.enabled the Causal Understanding Module on the
  /// encoder (causal.attach attended_view: f~_t, u_t -> f~_{t+1} along the route, running
  /// statistics). Another attachment or model.visual_projection -> DataError naming the key.
  SpeakerAgent(const Workspace& workspace, torch::Device device);

  std::string kind() const override { return "speaker"; }
  Produces produces() const override { return Produces::kInstructions; }
  /// Teacher forcing on the episodes' routes (path) and instructions.
  StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool diagnose) override;
  /// A speaker writes instructions, not routes: refuses (DataError naming --run).
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  /// One instruction per episode's route (the vocabulary entry of each id, as SF's
  /// decode_sentence writes them): greedy, or beam search with options.beam_size (the highest
  /// total log-probability among finished hypotheses).
  std::vector<std::vector<std::string>> describe(const std::vector<const data::Episode*>& episodes,
                                                 const DecodeOptions& options) override;
  std::optional<InstructionNll> instruction_nll(
      const std::vector<const data::Episode*>& episodes) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  nlohmann::json signature() const override;
  ReferenceWeights* reference_weights() override { return this; }
  /// Speaker-Follower's speaker encoder and decoder state dicts (speaker_reference.cpp).
  ReferenceLayout reference_layout() const override;
  torch::nn::Module& reference_module() override;
  /// The route "panorama" [B,T,36,E], "actions" [B,T,E], "mask" [B,T]; then "words" [B,L]
  /// teacher-forced (logits [B,L,vocab]) or "decode": true (greedy tokens).
  nlohmann::json probe(const nlohmann::json& inputs) override;

  RouteScorer* route_scorer() override { return this; }
  std::vector<double> score_routes(const std::vector<const data::Episode*>& episodes) override {
    return score(episodes);
  }

  /// s_S per episode: sum over its instruction's words (+ EOS, truncated as in training) of
  /// log P_S(word | route = episode.path from episode.heading, previous words), eval mode,
  /// no gradient.
  std::vector<double> score(const std::vector<const data::Episode*>& episodes);

  /// The decoder targets of one instruction: words in reading order + EOS, truncated to
  /// tokenizer.max_length (SF: EOS is lost beyond that).
  std::vector<std::int64_t> targets(const std::string& instruction) const;

 private:
  /// The routes of `episodes` read through the environment (episode.path, start heading).
  /// DataError naming the episode when a hop of the path is not one of the panorama's
  /// candidates.
  models::RouteInputs read_routes(const std::vector<const data::Episode*>& episodes);
  torch::Tensor padded_targets(const std::vector<const data::Episode*>& episodes) const;
  std::vector<std::vector<std::int64_t>> greedy(const models::SpeakerEncoding& encoded,
                                                std::int64_t batch);
  std::vector<std::vector<std::int64_t>> beam(const models::SpeakerEncoding& encoded,
                                              std::int64_t batch, int beam_size);
  std::vector<torch::Tensor> all_parameters();

  const Workspace& workspace_;
  const Recipe& recipe_;
  torch::Device device_;
  models::SpeakerModel model_{nullptr};
  models::CausalModule causal_{nullptr};  ///< null unless causal.enabled
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  sim::SpeakerFollowerEnv env_;
  SpeakerDecodingRule decoding_;
  torch::Tensor forbidden_;  ///< decoding_.forbidden on the device
};

}  // namespace vln::agents
