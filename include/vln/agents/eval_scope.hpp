// Evaluation mode without gradients for a scope, for agents' decoding and scoring.
#pragma once

#include <torch/torch.h>

namespace vln::agents {

/// Evaluation mode without gradients for the guard's lifetime; the previous mode comes back.
class EvalScope {
 public:
  explicit EvalScope(torch::nn::Module& module) : module_(module), was_(module.is_training()) {
    module_.eval();
  }
  ~EvalScope() { module_.train(was_); }
  EvalScope(const EvalScope&) = delete;
  EvalScope& operator=(const EvalScope&) = delete;

 private:
  torch::NoGradGuard no_grad_;
  torch::nn::Module& module_;
  bool was_;
};

}  // namespace vln::agents
