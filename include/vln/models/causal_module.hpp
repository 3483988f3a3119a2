// Causal Understanding Module, version 2 (paper Section 3, Eq. 5-6; digest section 7).
//
// A linear layer that predicts the (standardised) next state representation from the current
// one and the embedding of the action taken: y^_{t+1} = W [h_{v,t} ; h_{a,t}] + b, trained with
// alpha * L_causal added to the agent's loss. It is agent-agnostic: the agent chooses h_v (the
// raw view feature, a learned projection the decoder consumes, the attended context, ...) and
// the target (h_{v,t+1} itself, or e.g. the next raw view feature; see `target_dim`).
//
// Scale: the target is standardised per dimension (y = (target - mean) / std) by statistics the
// module holds as buffers "target_mean" and "target_std" (checkpointed with the parameters), so
// the per-dimension MSE reads as roughly 1 - R^2. The loss is summed over the steps of a rollout
// of per-step batch means, like the imitation loss (sum over steps of per-step batch-mean CE),
// so alpha = 1 gives the two terms comparable weight.
//
// Transitions are masked: the caller passes `valid` = false for transitions whose action is
// STOP/<end> or that start after the episode ended; such rows get an exactly zero gradient.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace vln::models {

/// Where the target standardisation statistics come from.
enum class TargetStatistics {
  kFixed,    ///< set once by the caller (train-split statistics) with set_target_statistics()
  kRunning,  ///< learned targets: updated from each add() in train mode, like BatchNorm's stats
};

struct CausalModuleConfig {
  int visual_dim = 0;  ///< size of h_{v,t} (e.g. 2048 raw view feature, 256 attended context)
  int action_dim = 0;  ///< size of h_{a,t} (e.g. 32 for Seq2Seq's action embedding)
  int target_dim = 0;  ///< size of the predicted target; 0 = visual_dim
  double alpha = 1.0;  ///< weight of the causal loss in the total loss (paper: 1)
  /// Detach the target; needed when it is a learned quantity, so the module cannot collapse
  /// the representation to make it predictable. Irrelevant for fixed features.
  bool detach_target = true;
  TargetStatistics statistics = TargetStatistics::kFixed;
  double running_momentum = 0.05;  ///< kRunning: weight of each batch (BatchNorm's 0.1 -> 0.05)

  int resolved_target_dim() const { return target_dim > 0 ? target_dim : visual_dim; }
  void validate() const;  ///< throws vln::DataError("recipe", ..., "causal.*") on bad values
};

class CausalModuleImpl : public torch::nn::Module {
 public:
  /// Floor applied to every target std (fixed and running), so constant dimensions stay finite.
  static constexpr double kMinTargetStd = 1e-3;
  /// Running mode also floors each std at this fraction of the root-mean-square std over the
  /// target's dimensions (a learned target's dimension may almost stop varying).
  static constexpr double kRelativeStdFloor = 0.1;
  /// std [target_dim] floored at kRelativeStdFloor x its root-mean-square.
  static torch::Tensor floor_learned_std(const torch::Tensor& std);

  explicit CausalModuleImpl(const CausalModuleConfig& config);

  /// visual [B, visual_dim], action [B, action_dim] -> predicted standardised target
  /// [B, target_dim].
  torch::Tensor forward(const torch::Tensor& visual, const torch::Tensor& action);

  /// (target - mean) / std per dimension; target [B, target_dim]. The statistics enter as
  /// constants (no gradient, and later in-place updates do not disturb a pending backward).
  torch::Tensor standardise(const torch::Tensor& target) const;

  /// Fixed mode: the train-split statistics, mean [target_dim], std [target_dim] (floored at
  /// kMinTargetStd). In running mode this sets the starting point of the running estimate.
  void set_target_statistics(const torch::Tensor& mean, const torch::Tensor& std);

  /// Running mode, train mode only (otherwise a no-op): folds the rows of `targets`
  /// [B, target_dim] where `valid` [B] is true into the running mean/std with the configured
  /// momentum (mean <- (1-m) mean + m batch_mean; var <- (1-m) var + m batch_var, unbiased;
  /// std floored by kMinTargetStd and floor_learned_std).
  /// Batches with fewer than 2 valid rows leave the statistics unchanged. Never records grad.
  void update_running_statistics(const torch::Tensor& targets, const torch::Tensor& valid);

  const torch::Tensor& target_mean() const { return target_mean_; }
  const torch::Tensor& target_std() const { return target_std_; }
  const CausalModuleConfig& config() const { return config_; }

 private:
  CausalModuleConfig config_;
  torch::nn::Linear predictor_{nullptr};
  torch::Tensor target_mean_, target_std_;  // buffers, initialised 0 and 1
};
TORCH_MODULE(CausalModule);

/// Accumulates the causal loss and its diagnostics over the steps of one rollout.
class CausalLoss {
 public:
  explicit CausalLoss(CausalModule module) : module_(std::move(module)) {}

  /// One step's transitions: visual_t [B,V], action_t [B,A], next_target [B,T], copy_source
  /// [B,T] or undefined (the "nothing changes" baseline's prediction, e.g. h_{v,t} when the
  /// target is h_{v,t+1}; standardised like the target), valid [B] bool. Runs the predictor;
  /// in running mode and train mode then updates the statistics from the detached valid
  /// targets (this step is standardised with the statistics held before the update).
  /// copy_source must be given in every add() or in none.
  void add(const torch::Tensor& visual_t, const torch::Tensor& action_t,
           const torch::Tensor& next_target, const torch::Tensor& copy_source,
           const torch::Tensor& valid);

  /// Sum over steps of each step's mean over valid rows of the mean over dims of
  /// (pred - y)^2; a step without valid rows adds an exact 0 still connected to the graph.
  /// 0-dim; a CPU zero before the first add().
  torch::Tensor loss() const;
  /// alpha * loss()
  torch::Tensor weighted() const;

  std::int64_t steps() const { return steps_; }
  std::int64_t valid_transitions() const;  ///< valid rows over all steps
  /// 1 - SSE / SS_target over all valid rows and dims (y is standardised, so SS_target is the
  /// error of predicting the mean). NaN without valid rows or when SS_target == 0.
  double r2() const;
  /// 1 - SSE / SS_copy: > 0 beats the copy baseline. NaN without copy_source, valid rows, or
  /// when SS_copy == 0.
  double r2_vs_copy() const;
  /// SSE / (valid_transitions * T) (reads as ~1 - R^2); NaN without valid rows.
  double mse_per_dim() const;
  /// The smallest std the target is standardised by (a floored dimension shows here).
  double min_target_std() const { return module_->target_std().min().item<double>(); }

 private:
  CausalModule module_;
  torch::Tensor loss_;                               // undefined until the first add()
  torch::Tensor count_, sse_, ss_target_, ss_copy_;  // no-grad float64 accumulators, on device
  std::int64_t steps_ = 0;
  bool has_copy_ = false;
};

/// How many dimensions of `representation` [N, D] (N >= 2) have an (unbiased) variance across
/// rows below `variance_threshold`: a collapse warning for learned representations.
std::int64_t collapsed_dimensions(const torch::Tensor& representation, double variance_threshold);

/// ||d loss / d params|| (L2 over all parameters) via torch::autograd::grad with retain_graph,
/// leaving every .grad untouched. Unreached parameters, parameters that do not require grad
/// and a loss that does not require grad count as zero gradient.
double gradient_norm(const torch::Tensor& loss, const std::vector<torch::Tensor>& parameters);

/// gradient_norm(numerator) / gradient_norm(denominator) on the same parameters (e.g. causal
/// over imitation on the parameters both reach). 0/0 gives NaN (neither loss reaches them),
/// x/0 with x > 0 gives +inf. Costs two extra backward passes; the graph stays usable.
double gradient_norm_ratio(const torch::Tensor& numerator_loss,
                           const torch::Tensor& denominator_loss,
                           const std::vector<torch::Tensor>& shared_parameters);

/// The parameters whose gradient both losses reach through the graph (structurally; a reached
/// parameter may still get a zero gradient), in the order given. .grad untouched.
std::vector<torch::Tensor> parameters_reached_by_both(const torch::Tensor& loss_a,
                                                      const torch::Tensor& loss_b,
                                                      const std::vector<torch::Tensor>& parameters);

}  // namespace vln::models
