// Causal Understanding Module (CUM; paper Section 3, Eq. 5-6; digest section 7).
//
// A linear layer that predicts the next visual input from the current visual input and the
// embedding of the action taken: h^_{v,t+1} = W [h_{v,t} ; h_{a,t}] + b, trained with
// alpha * MSE(h^_{v,t+1}, h_{v,t+1}) added to the agent's loss. It is agent-agnostic: Seq2Seq
// feeds (raw view feature f_t, action embedding E_a(a_t)) -> f_{t+1}; Speaker-Follower and
// EnvDrop attach it to their attended features (with a detached target, see `detach_target`).
//
// Transitions are masked: the caller passes `valid` = false for transitions whose action is
// STOP/<end> or that start after the episode ended. The loss is the mean of the squared error
// over valid transitions and feature dimensions, accumulated over a whole rollout (so steps
// with few valid agents weigh by their count, not equally).
#pragma once

#include <torch/torch.h>

namespace vln::models {

struct CausalModuleConfig {
  int visual_dim = 0;   ///< size of h_v (e.g. 2048 for the raw ResNet view feature)
  int action_dim = 0;   ///< size of h_a (e.g. 32 for Seq2Seq's action embedding)
  double alpha = 1.0;   ///< weight of the causal loss in the total loss (paper: 1)
  /// Detach the target h_{v,t+1}; needed when it is a learned quantity (attended features), so
  /// the module cannot collapse the representation. Irrelevant for fixed features.
  bool detach_target = true;
  void validate() const;  ///< throws vln::DataError("recipe", ..., "causal.*") on bad values
};

class CausalModuleImpl : public torch::nn::Module {
 public:
  explicit CausalModuleImpl(const CausalModuleConfig& config);

  /// visual [B, visual_dim], action [B, action_dim] -> predicted next visual [B, visual_dim].
  torch::Tensor forward(const torch::Tensor& visual, const torch::Tensor& action);

  const CausalModuleConfig& config() const { return config_; }

 private:
  CausalModuleConfig config_;
  torch::nn::Linear predictor_{nullptr};
};
TORCH_MODULE(CausalModule);

/// Accumulates the causal loss over the steps of a rollout.
class CausalLoss {
 public:
  explicit CausalLoss(CausalModule module) : module_(std::move(module)) {}

  /// Add one step's transitions: visual [B,V], action [B,A], next_visual [B,V], valid [B] bool.
  /// Rows with valid = false contribute nothing (neither to the sum nor to the count).
  void add(const torch::Tensor& visual, const torch::Tensor& action,
           const torch::Tensor& next_visual, const torch::Tensor& valid);

  /// Mean squared error over all valid transitions and dims so far (a 0-dim tensor; exactly 0,
  /// still connected to the graph, when no transition was valid).
  torch::Tensor mean() const;
  /// alpha * mean()
  torch::Tensor weighted() const { return mean() * module_->config().alpha; }
  std::int64_t valid_transitions() const { return count_; }

 private:
  CausalModule module_;
  torch::Tensor sum_;  // undefined until the first add()
  std::int64_t count_ = 0;
};

}  // namespace vln::models
