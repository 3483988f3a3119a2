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
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/envdrop.hpp"
#include "vln/sim/panoramic_env.hpp"

namespace vln::agents {

/// How a rollout picks its actions.
enum class EnvDropFeedback {
  kTeacher,  ///< the candidate teacher's (CE accumulated)
  kSample,   ///< sampled from the policy (A2C accumulated)
  kArgmax,   ///< the policy's best (decoding; nothing accumulated)
};

/// One rollout's losses and counts.
struct EnvDropRollout {
  torch::Tensor ml_loss;  ///< kTeacher: CE summed over batch and steps (not yet / B)
  torch::Tensor rl_loss;  ///< kSample: the A2C loss, already normalised by the total mask
  nlohmann::json rl_stats = nlohmann::json::object();  ///< kSample: rl_* numbers for the log
  int steps = 0;                                       ///< decoder steps taken (<= max_episode_len)
  std::int64_t decisions = 0;                          ///< agent-steps of agents that had not ended
  torch::Tensor representation;  ///< with the module: rows of f~_t it saw (detached)
};

class EnvDropAgent : public Agent {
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
  /// Greedy only; another mode -> DataError naming --decode.
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  std::vector<std::vector<torch::Tensor>> gradient_clip_groups() override;
  nlohmann::json signature() const override;

  models::EnvDropListener& model() { return model_; }

  /// A rollout of at most max_episode_len steps on `env` (capacity >= episodes). `causal`, if
  /// given, receives the module's transitions. With `results`, one entry per episode with the
  /// environment's trajectory.
  EnvDropRollout rollout(sim::PanoramicEnv& env, const std::vector<const data::Episode*>& episodes,
                         EnvDropFeedback feedback, models::CausalLoss* causal = nullptr,
                         std::vector<eval::AgentResult>* results = nullptr);

  /// EnvDrop's encoding of an instruction: <BOS> words <EOS>, at most tokenizer.max_length
  /// tokens with the last forced to <EOS> when cut (ablation.empty_instruction applied).
  std::vector<std::int64_t> encode(const std::string& instruction) const;

 private:
  struct StepInputs;
  struct RlRecord;
  struct CausalTracker;
  struct StepChoices;
  static StepChoices before_step(const sim::PanoramicEnv& env, const std::vector<int>& teacher,
                                 std::vector<int> chosen);

  StepInputs step_inputs(const sim::PanoramicEnv& env) const;
  models::EncoderOutput encode_batch(const std::vector<const data::Episode*>& episodes);
  /// The chosen candidate per agent (-1 for ended agents), by `feedback`.
  std::vector<int> choose(const torch::Tensor& logits, const std::vector<int>& teacher,
                          EnvDropFeedback feedback) const;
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
  /// Adds the causal term, its stats and (when `diagnose`) its diagnostics to `out`.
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
};

}  // namespace vln::agents
