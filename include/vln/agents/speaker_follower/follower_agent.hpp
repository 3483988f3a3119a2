// The Speaker-Follower follower (Fried et al. 2018; reference digest 5.1, 5.2, 5.6), agent.kind
// "follower": the networks of vln::models::FollowerModel over SF's panoramic environment
// (sim::SpeakerFollowerEnv), the rollout with teacher / sample / argmax feedback and the
// cross-entropy summed over time. No speaker, augmentation or pragmatic inference yet.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/models/causal_module.hpp"
#include "vln/models/speaker_follower.hpp"
#include "vln/sim/speaker_follower_env.hpp"

namespace vln::agents {

/// One follower rollout.
struct FollowerRollout {
  torch::Tensor loss;  ///< 0-dim: sum over steps of the batch-mean CE (ended agents ignored)
  int steps = 0;       ///< panoramic decisions taken (<= max_episode_len)
  std::int64_t decisions = 0;  ///< agent-steps that counted in the loss
  /// With the module (training rollouts): f~_t, u_t -> f~_{t+1} over the moves whose next
  /// step was decoded; its rows of f~_t (detached) for the collapse check.
  std::unique_ptr<models::CausalLoss> causal;
  torch::Tensor representation;
};

class FollowerAgent : public Agent {
 public:
  /// The dot dimension of the visual attention and the candidate scoring (SF 256).
  static constexpr int kAttentionDim = 256;

  /// Builds the model (torch::manual_seed(recipe.seed) first) on `device`, its optimiser and
  /// an environment of recipe.batch_size agents; with causal.enabled the Causal Understanding
  /// Module on `causal.attach attended_view` (digest 7: h_v = f~_t, h_a = u_t, target f~_{t+1},
  /// running statistics). Another attachment or model.visual_projection -> DataError naming
  /// the key.
  FollowerAgent(const Workspace& workspace, torch::Device device);

  std::string kind() const override { return "follower"; }
  StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool diagnose) override;
  /// Greedy only (beam search comes with pragmatic inference).
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  nlohmann::json signature() const override;

  models::FollowerModel& model() { return model_; }
  torch::optim::Optimizer& optimizer() { return *optimizer_; }

  /// A rollout of at most max_episode_len panoramic steps on a caller's environment. The
  /// action taken is the teacher's, sampled from the softmax or its argmax (`feedback`
  /// "teacher" | "sample" | "argmax"); the CE against the teacher is accumulated when `train`.
  /// With `results`, one entry per episode with the environment's whole trajectory (start +
  /// the state after every low-level action).
  FollowerRollout rollout(sim::SpeakerFollowerEnv& env,
                          const std::vector<const data::Episode*>& episodes,
                          const std::string& feedback, bool train,
                          std::vector<eval::AgentResult>* results = nullptr);
  /// Greedy decoding (eval mode, no grad) on a caller's environment.
  std::vector<eval::AgentResult> decode_greedy(sim::SpeakerFollowerEnv& env,
                                               const std::vector<const data::Episode*>& episodes);

  /// The encoder input of one instruction (reversed + EOS; ablations applied).
  std::vector<std::int64_t> encode(const std::string& instruction) const;

 private:
  /// One step's decoder inputs from the environment, on the device.
  struct StepInputs {
    torch::Tensor panorama;  ///< [B, 36, E]
    torch::Tensor actions;   ///< [B, K, E], K = the batch's largest action count
    torch::Tensor padding;   ///< [B, K] bool, true past an agent's action count
  };
  StepInputs step_inputs(const sim::SpeakerFollowerEnv& env) const;
  std::vector<torch::Tensor> all_parameters();
  /// The chosen action per agent (-1 for ended ones), by `feedback`.
  std::vector<int> choose(const torch::Tensor& logits, const std::vector<int>& teacher,
                          const std::string& feedback) const;

  const Workspace& workspace_;
  const Recipe& recipe_;
  torch::Device device_;
  models::FollowerModel model_{nullptr};
  models::CausalModule causal_{nullptr};  ///< null unless causal.enabled
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  sim::SpeakerFollowerEnv env_;
};

}  // namespace vln::agents
