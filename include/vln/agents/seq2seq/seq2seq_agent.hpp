// The Seq2Seq agent (Anderson et al. 2018; reference digest section 4; paper Section 3 for the
// causal term): the networks of vln::models::Seq2SeqModel, the low-level environment batch, the
// reference rollout (teacher / sample / argmax feedback) and its losses.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/agents/agent.hpp"
#include "vln/models/seq2seq.hpp"
#include "vln/sim/low_level_env.hpp"

namespace vln::agents {

/// Loss terms of one Seq2Seq rollout. total = il + alpha * causal is what is optimised.
struct RolloutLosses {
  torch::Tensor total, il, causal;  ///< 0-dim; each a sum over steps of per-step batch means
  /// What every agent logs of its module (add_causal_stats): transitions, R^2 against the
  /// standardised target and the copy baseline, MSE per dimension, the smallest target sd.
  nlohmann::json causal_stats = nlohmann::json::object();
  /// Rows of the learned h_v the module saw (detached; visual_projection / attended_context
  /// only, and only when asked for), for the collapse check.
  torch::Tensor representation;
  int steps = 0;  ///< decoder steps taken (<= max_episode_len)
};

class Seq2SeqAgent : public Agent, public ReferenceWeights {
 public:
  /// Builds the model from the recipe sizes (torch::manual_seed(recipe.seed) first, so the
  /// initialisation is deterministic) on `device`, its optimiser, and an environment batch of
  /// recipe.batch_size agents. `workspace` must outlive the agent.
  Seq2SeqAgent(const Workspace& workspace, torch::Device device);

  std::string kind() const override { return "seq2seq"; }
  StepLosses train_step(const std::vector<const data::Episode*>& episodes, bool diagnose) override;
  /// Greedy only (the reference's Seq2Seq has no beam search).
  std::vector<eval::AgentResult> decode(const std::vector<const data::Episode*>& episodes,
                                        const DecodeOptions& options) override;
  std::vector<NamedModule> modules() override;
  std::vector<NamedOptimizer> optimizers() override;
  nlohmann::json signature() const override;
  ReferenceWeights* reference_weights() override { return this; }
  /// MatterSim's encoder and decoder state dicts (seq2seq_reference.cpp).
  ReferenceLayout reference_layout() const override;
  torch::nn::Module& reference_module() override;
  /// {"tokens", "lengths"} or {"instruction"}, "prev_action" [B], "feature" [B, F]: the first
  /// decoder step's logits [B, 6].
  nlohmann::json probe(const nlohmann::json& inputs) override;

  models::Seq2SeqModel& model() { return model_; }
  torch::optim::Optimizer& optimizer() { return *optimizer_; }
  torch::Device device() const { return device_; }

  /// Training rollout on a caller's environment (model must be in train mode for dropout): CE
  /// against the teacher at every visited state, next input by `feedback` ("teacher" |
  /// "sample"), plus the causal loss when the module is on (with its learned h_v rows kept).
  /// Trajectories are not recorded.
  RolloutLosses train_rollout(sim::LowLevelEnv& env,
                              const std::vector<const data::Episode*>& episodes,
                              recipe::Feedback feedback);
  /// Greedy decoding (eval mode, no grad) on a caller's environment -> one results entry per
  /// episode: the start state, then the state after every step until <end> (not appended) or
  /// max_episode_len.
  std::vector<eval::AgentResult> decode_greedy(sim::LowLevelEnv& env,
                                               const std::vector<const data::Episode*>& episodes);

  /// The encoder input of one instruction (Seq2Seq convention; ablations applied).
  std::vector<std::int64_t> encode(const std::string& instruction) const;

 private:
  /// One step's tensors a causal attachment picks from.
  struct Transition {
    torch::Tensor feature, visual, context;   ///< f_t, decoder input (g_t or f_t), h~_t
    torch::Tensor next_feature, next_visual;  ///< f_{t+1}, g_{t+1} (or f_{t+1})
    torch::Tensor action;                     ///< E_a(a_t)
    torch::Tensor valid;                      ///< [B] bool
  };

  RolloutLosses rollout(sim::LowLevelEnv& env, const std::vector<const data::Episode*>& episodes,
                        recipe::Feedback feedback, bool train,
                        std::vector<eval::AgentResult>* results, bool keep_representation);
  /// Adds the transition to the causal loss per causal.attach; returns the learned h_v_t it
  /// used (undefined for input_feature).
  torch::Tensor add_transition(models::CausalLoss& causal, const Transition& t) const;
  torch::Tensor features(const sim::LowLevelEnv& env) const;

  const Workspace& workspace_;
  const Recipe& recipe_;
  int feature_dim_;
  torch::Device device_;
  models::Seq2SeqModel model_{nullptr};
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  sim::LowLevelEnv env_;
};

}  // namespace vln::agents
