// EnvDrop's listener (Tan, Yu, Bansal 2019; reference digest 6.1-6.3, 6.6), agent.kind
// "envdrop": the networks of vln::models::EnvDropListener over EnvDrop's panoramic environment
// (sim::PanoramicEnv: angle features, candidate teacher, make_equiv_action executor).
//  - train.feedback "teacher": a teacher-forced rollout, loss = CE summed over batch and steps
//    / B (EnvDrop's teacherWeight 1).
//  - train.feedback "sample": the trainer hands two consecutive batches (batches_per_step 2);
//    the first is rolled out teacher-forced (train.ml_weight x CE / B), the second sampled from
//    the policy with the A2C loss of a2c.hpp normalised by the total mask; one backward pass.
//  - with causal.enabled the Causal Understanding Module on `attended_view` (f~_t, a~_t ->
//    f~_{t+1}) or `candidate` (f~_t, g_{t,a_t} -> f~_{t+1}) in every training rollout, as its
//    own term (per-step mean over valid transitions summed over steps, averaged over the
//    rollouts of the step) weighted by causal.alpha.
// Decoding is greedy (argmax rollout); the optimisers are one per network (encoder, decoder,
// critic, and the module's), and the encoder and decoder are the two gradient-clip groups.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/agents/envdrop/env_dropout.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/envdrop.hpp"
#include "vln/sim/panoramic_env.hpp"

namespace vln::agents {

/// One rollout's losses and counts.
struct EnvDropRollout {
  torch::Tensor ml_loss;  ///< kTeacher: CE summed over batch and steps (not yet / B)
  torch::Tensor rl_loss;  ///< kSample: the A2C loss, already normalised by the total mask
  nlohmann::json rl_stats = nlohmann::json::object();  ///< kSample: rl_* numbers for the log
  int steps = 0;                                       ///< decoder steps taken (<= max_episode_len)
  std::int64_t decisions = 0;                          ///< agent-steps of agents that had not ended
  torch::Tensor representation;  ///< with the module: rows of f~_t it saw (detached)
  /// With environmental dropout: the [B, feature_dim] mask applied at each step (to the view
  /// and the candidate rows alike).
  std::vector<torch::Tensor> environment_masks;
};

class EnvDropAgent : public Agent,
                     public ReferenceWeights,
                     public RouteProposer,
                     public BackTranslationListener {
 public:
  /// Builds the listener (torch::manual_seed(recipe.seed) first) on `device`, its optimisers
  /// and an environment; with causal.enabled the module on causal.attach `attended_view` or
  /// `candidate`. Another attachment, train.feedback "argmax" or model.visual_projection ->
  /// DataError naming the key.
  EnvDropAgent(const Workspace& workspace, torch::Device device);

  std::string kind() const override { return "envdrop"; }
  /// 2 with `sample` feedback (IL batch, then the RL batch), else 1.
  int batches_per_step() const override;
  StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool diagnose) override;
  /// greedy, beam (beam search of options.beam_size, envdrop_beam.hpp) or beam_submit (the
  /// same, never revisiting a viewpoint); another mode -> DataError naming --decode.
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  std::vector<std::vector<torch::Tensor>> gradient_clip_groups() override;
  nlohmann::json signature() const override;
  ReferenceWeights* reference_weights() override { return this; }
  /// EnvDrop's listener checkpoint {encoder, decoder, critic} (envdrop_reference.cpp).
  ReferenceLayout reference_layout() const override;
  torch::nn::Module& reference_module() override;
  /// {"tokens", "lengths"} or {"instruction"}, "angle_input" [B,128], "views" [B,36,R],
  /// "candidates" [B,K,R]: the first decoder step's logits [B,K].
  nlohmann::json probe(const nlohmann::json& inputs) override;

  models::EnvDropListener& model() { return model_; }

  RouteProposer* route_proposer() override { return this; }
  /// The completed routes of its beam search (search.mode "beam"; envdrop_beam.hpp) as
  /// candidates: s_F = the summed log pi; the physical trajectory is the route itself (this
  /// search walks no tree).
  std::vector<std::vector<RouteCandidate>> propose_routes(
      const std::vector<const data::Episode*>& episodes, const DecodeOptions& search) override;

  BackTranslationListener* back_translation_listener() override { return this; }
  /// Turns on back-translation: every train_step adds, after the real batch (IL weighted by
  /// real_ml_weight instead of train.ml_weight), the same rollouts on as many augmentation
  /// paths drawn at random, each rollout with its own environmental-dropout mask under which
  /// the speaker writes the instruction and the listener reads every view and candidate row
  /// (feature dropout off), IL weighted by augmented_ml_weight. Needs features.
  void set_back_translation(BackTranslation back_translation) override;
  /// Rollouts read their rows through `dropout` (null = ordinary feature dropout).
  void set_environment_dropout(EnvironmentDropout* dropout) { environment_dropout_ = dropout; }

  /// A rollout of at most max_episode_len steps on `env` (capacity >= episodes). `causal`, if
  /// given, receives the module's transitions. With `results`, one entry per episode with the
  /// environment's trajectory.
  EnvDropRollout rollout(sim::PanoramicEnv& env, const std::vector<const data::Episode*>& episodes,
                         recipe::Feedback feedback, models::CausalLoss* causal = nullptr,
                         std::vector<eval::AgentResult>* results = nullptr);

  /// EnvDrop's encoding of an instruction: <BOS> words <EOS>, at most tokenizer.max_length
  /// tokens with the last forced to <EOS> when cut (ablation.empty_instruction applied).
  std::vector<std::int64_t> encode(const std::string& instruction) const;

  /// One decoder step's inputs for the agents of an environment, on the device.
  struct StepInputs {
    torch::Tensor angle;       ///< [B, 128] angle feature of each agent's heading and elevation
    torch::Tensor views;       ///< [B, 36, R]
    torch::Tensor candidates;  ///< [B, K, R] (STOP's zero row at each agent's candidate count)
    torch::Tensor padding;     ///< [B, K] bool
    torch::Tensor environment_mask;  ///< [B, feature_dim] with environmental dropout
  };
  /// The rows as the rollout reads them (ablation.zero_vision and environmental dropout
  /// applied); the beam search reads the same.
  StepInputs step_inputs(const sim::PanoramicEnv& env) const;

 private:
  struct RlRecord;
  struct CausalTracker;
  struct StepChoices;
  static StepChoices before_step(const sim::PanoramicEnv& env, const std::vector<int>& teacher,
                                 std::vector<int> chosen);

  models::EncoderOutput encode_batch(const std::vector<const data::Episode*>& episodes);
  /// The chosen candidate per agent (-1 for ended agents), by `feedback`.
  std::vector<int> choose(const torch::Tensor& logits, const std::vector<int>& teacher,
                          recipe::Feedback feedback) const;
  /// Records one sampled step: log pi(a_t), H(pi_t), V(h_t) and the rewards of the transitions.
  void record_rl_step(RlRecord& rl, const models::EnvDropStep& step, const torch::Tensor& padding,
                      const StepChoices& choices, const sim::PanoramicEnv& env);
  /// V(h_T) of the agents still running after the last step (0 for ended ones), detached.
  std::vector<double> bootstrap_values(const sim::PanoramicEnv& env, const torch::Tensor& h_tilde,
                                       const torch::Tensor& c,
                                       const models::EncoderOutput& encoded);
  /// The A2C loss of a sampled rollout (digest 6.3), normalised by the total mask.
  torch::Tensor a2c_loss(const RlRecord& rl, const std::vector<double>& bootstrap,
                         nlohmann::json& stats) const;
  std::vector<torch::Tensor> all_parameters();
  std::vector<eval::AgentResult> beam_decode(const std::vector<const data::Episode*>& episodes,
                                             const DecodeOptions& options);
  /// Adds the causal term, its stats and (when `diagnose`) its diagnostics to `out`.
  /// The back-translated rollouts of one step, added to `out` (terms bt_il, bt_rl).
  void add_back_translation(std::size_t count, models::CausalLoss* causal,
                            std::vector<torch::Tensor>& policy_terms,
                            std::vector<torch::Tensor>& representations, StepLosses& out);
  /// A rollout of speaker-written episodes on `paths` under a fresh environmental mask.
  EnvDropRollout back_translated_rollout(const std::vector<const data::Episode*>& paths,
                                         recipe::Feedback feedback, models::CausalLoss* causal);
  void add_causal_term(models::CausalLoss& causal, int rollouts, const torch::Tensor& policy_loss,
                       const std::vector<torch::Tensor>& representations, bool diagnose,
                       StepLosses& out);

  const Workspace& workspace_;
  const Recipe& recipe_;
  torch::Device device_;
  models::EnvDropListener model_{nullptr};
  models::CausalModule causal_{nullptr};  ///< null unless causal.enabled
  std::unique_ptr<torch::optim::Optimizer> encoder_optimizer_, decoder_optimizer_,
      critic_optimizer_, causal_optimizer_;
  sim::PanoramicEnv env_;
  std::optional<BackTranslation> back_translation_;
  EnvironmentDropout* environment_dropout_ = nullptr;
};

}  // namespace vln::agents
