#include "vln/models/causal_module.hpp"

#include <cmath>
#include <limits>

#include "vln/core/error.hpp"

namespace vln::models {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

torch::Tensor float_mask(const torch::Tensor& valid, const torch::Tensor& like) {
  return valid.to(like.device(), like.scalar_type()).unsqueeze(1);  // [B, 1]
}

void check_rows(const torch::Tensor& t, std::int64_t rows, std::int64_t cols, const char* what) {
  VLN_CHECK(t.dim() == 2 && t.size(0) == rows && t.size(1) == cols,
            what << " " << t.sizes() << " vs [" << rows << ", " << cols << "]");
}

double value(const torch::Tensor& accumulator) {
  return accumulator.defined() ? accumulator.item<double>() : 0.0;
}
}  // namespace

void CausalModuleConfig::validate() const {
  if (visual_dim <= 0)
    throw DataError("recipe", "", "causal.enabled",
                    "the causal module needs visual features (visual_dim > 0); the recipe runs "
                    "in no-vision mode (data.features empty) - disable causal or give features");
  if (action_dim <= 0)
    throw DataError("recipe", "", "model.action_embedding",
                    "expected > 0, got " + std::to_string(action_dim));
  if (!(alpha >= 0.0))
    throw DataError("recipe", "", "causal.alpha", "expected >= 0, got " + std::to_string(alpha));
  VLN_CHECK(target_dim >= 0, "target_dim " << target_dim);
  VLN_CHECK(running_momentum > 0.0 && running_momentum <= 1.0,
            "running_momentum " << running_momentum);
}

// ---- Module -------------------------------------------------------------------------------
CausalModuleImpl::CausalModuleImpl(const CausalModuleConfig& config) : config_(config) {
  config_.validate();
  const auto target_dim = config_.resolved_target_dim();
  predictor_ = register_module(
      "predictor", torch::nn::Linear(config_.visual_dim + config_.action_dim, target_dim));
  // Buffers consume no RNG: the predictor's initialisation is the same as version 1's.
  target_mean_ = register_buffer("target_mean", torch::zeros({target_dim}));
  target_std_ = register_buffer("target_std", torch::ones({target_dim}));
}

torch::Tensor CausalModuleImpl::forward(const torch::Tensor& visual, const torch::Tensor& action) {
  VLN_CHECK(visual.dim() == 2 && visual.size(1) == config_.visual_dim,
            "visual " << visual.sizes() << " vs visual_dim " << config_.visual_dim);
  VLN_CHECK(action.dim() == 2 && action.size(1) == config_.action_dim,
            "action " << action.sizes() << " vs action_dim " << config_.action_dim);
  return predictor_->forward(torch::cat({visual, action}, 1));
}

torch::Tensor CausalModuleImpl::standardise(const torch::Tensor& target) const {
  VLN_CHECK(target.dim() == 2 && target.size(1) == config_.resolved_target_dim(),
            "target " << target.sizes() << " vs target_dim " << config_.resolved_target_dim());
  // Clones: update_running_statistics() writes the buffers in place, which would otherwise
  // invalidate the tensors a live target's backward saved.
  return (target - target_mean_.detach().clone()) / target_std_.detach().clone();
}

void CausalModuleImpl::set_target_statistics(const torch::Tensor& mean, const torch::Tensor& std) {
  const auto dim = config_.resolved_target_dim();
  VLN_CHECK(mean.dim() == 1 && mean.size(0) == dim && std.dim() == 1 && std.size(0) == dim,
            "statistics " << mean.sizes() << " / " << std.sizes() << " vs target_dim " << dim);
  torch::NoGradGuard no_grad;
  target_mean_.copy_(mean);
  target_std_.copy_(std.clamp_min(kMinTargetStd));
}

// A learned target's dimension can all but stop varying while training (the attention settling
// on one elevation makes the attended view's elevation sines constant); standardised by its own
// near-zero std, the rare row that differs would then weigh (deviation / 1e-3)^2 and swamp the
// agent's loss. Measured on EnvDrop: per-dimension MSE ~3e4 at R^2 0.1 with the absolute floor
// alone. Flooring each std at a fraction of the typical std bounds that weight.
torch::Tensor CausalModuleImpl::floor_learned_std(const torch::Tensor& std) {
  auto typical = std.pow(2).mean().sqrt();
  return torch::maximum(std, typical * kRelativeStdFloor);
}

void CausalModuleImpl::update_running_statistics(const torch::Tensor& targets,
                                                 const torch::Tensor& valid) {
  if (config_.statistics != TargetStatistics::kRunning || !is_training()) return;
  check_rows(targets, valid.size(0), config_.resolved_target_dim(), "targets");
  torch::NoGradGuard no_grad;
  // Computed on device without reading the count back, so add() never synchronises.
  auto rows = targets.detach().to(target_mean_.scalar_type());
  auto mask = float_mask(valid, rows);
  auto count = mask.sum();
  auto batch_mean = (rows * mask).sum(0) / count.clamp_min(1.0);
  auto batch_var = ((rows - batch_mean).pow(2) * mask).sum(0) / (count - 1.0).clamp_min(1.0);
  const double m = config_.running_momentum;
  auto enough = count.ge(2.0);
  auto new_mean = torch::where(enough, (1.0 - m) * target_mean_ + m * batch_mean, target_mean_);
  auto new_std =
      torch::where(enough, ((1.0 - m) * target_std_.pow(2) + m * batch_var).sqrt(), target_std_);
  target_mean_.copy_(new_mean);
  target_std_.copy_(floor_learned_std(new_std.clamp_min(kMinTargetStd)));
}

// ---- Loss ---------------------------------------------------------------------------------
void CausalLoss::add(const torch::Tensor& visual_t, const torch::Tensor& action_t,
                     const torch::Tensor& next_target, const torch::Tensor& copy_source,
                     const torch::Tensor& valid) {
  const auto batch = visual_t.size(0);
  const auto target_dim = module_->config().resolved_target_dim();
  VLN_CHECK(valid.dim() == 1 && valid.size(0) == batch,
            "valid " << valid.sizes() << " vs batch " << batch);
  check_rows(next_target, batch, target_dim, "next_target");
  VLN_CHECK(steps_ == 0 || copy_source.defined() == has_copy_,
            "copy_source given in some add() calls and not in others");
  has_copy_ = copy_source.defined();

  auto predicted = module_->forward(visual_t, action_t);
  auto live = module_->config().detach_target ? next_target.detach() : next_target;
  auto y = module_->standardise(live);
  auto mask = float_mask(valid, predicted);
  // Multiply by the mask rather than index: shapes stay static and masked rows get an exactly
  // zero gradient.
  auto squared = (predicted - y).pow(2) * mask;
  auto count = mask.sum();
  auto step = squared.sum() / (count.clamp_min(1.0) * static_cast<double>(target_dim));
  loss_ = loss_.defined() ? loss_ + step : step;

  {
    torch::NoGradGuard no_grad;
    auto acc = [](torch::Tensor& sum, const torch::Tensor& term) {
      auto d = term.detach().to(torch::kDouble);
      sum = sum.defined() ? sum + d : d;
    };
    acc(count_, count);
    acc(sse_, squared.sum());
    acc(ss_target_, (y.pow(2) * mask).sum());
    if (has_copy_) {
      check_rows(copy_source, batch, target_dim, "copy_source");
      acc(ss_copy_, ((module_->standardise(copy_source) - y).pow(2) * mask).sum());
    }
  }
  module_->update_running_statistics(next_target, valid);
  ++steps_;
}

torch::Tensor CausalLoss::loss() const {
  // No transition yet: a zero on the module's device (a bare zeros({}) would be on the CPU).
  return loss_.defined() ? loss_ : torch::zeros({}, module_->target_mean().options());
}

torch::Tensor CausalLoss::weighted() const {
  return loss() * module_->config().alpha;
}

std::int64_t CausalLoss::valid_transitions() const {
  return static_cast<std::int64_t>(std::llround(value(count_)));
}

double CausalLoss::r2() const {
  const double sse = value(sse_), ss = value(ss_target_);
  if (valid_transitions() == 0 || ss == 0.0) return kNaN;
  return 1.0 - sse / ss;
}

double CausalLoss::r2_vs_copy() const {
  if (!has_copy_ || valid_transitions() == 0) return kNaN;
  const double sse = value(sse_), ss = value(ss_copy_);
  if (ss == 0.0) return kNaN;
  return 1.0 - sse / ss;
}

double CausalLoss::mse_per_dim() const {
  const auto n = valid_transitions();
  if (n == 0) return kNaN;
  return value(sse_) / (static_cast<double>(n) * module_->config().resolved_target_dim());
}

// ---- Diagnostics --------------------------------------------------------------------------
std::int64_t collapsed_dimensions(const torch::Tensor& representation, double variance_threshold) {
  VLN_CHECK(representation.dim() == 2 && representation.size(0) >= 2,
            "representation " << representation.sizes() << " (need [N >= 2, D])");
  torch::NoGradGuard no_grad;
  auto variance = representation.detach().to(torch::kDouble).var(0, /*unbiased=*/true);
  return variance.lt(variance_threshold).sum().item<std::int64_t>();
}

namespace {
/// Per-parameter gradients of `loss` (undefined where unreached), without touching .grad.
std::vector<torch::Tensor> gradients(const torch::Tensor& loss,
                                     const std::vector<torch::Tensor>& parameters) {
  std::vector<torch::Tensor> result(parameters.size());
  if (!loss.defined() || !loss.requires_grad()) return result;
  std::vector<torch::Tensor> inputs;
  std::vector<std::size_t> where;
  for (std::size_t i = 0; i < parameters.size(); ++i) {
    if (!parameters[i].requires_grad()) continue;
    inputs.push_back(parameters[i]);
    where.push_back(i);
  }
  if (inputs.empty()) return result;
  auto grads = torch::autograd::grad({loss}, inputs, /*grad_outputs=*/{}, /*retain_graph=*/true,
                                     /*create_graph=*/false, /*allow_unused=*/true);
  for (std::size_t k = 0; k < grads.size(); ++k) result[where[k]] = grads[k];
  return result;
}
}  // namespace

double gradient_norm(const torch::Tensor& loss, const std::vector<torch::Tensor>& parameters) {
  double squared = 0.0;
  for (const auto& g : gradients(loss, parameters))
    if (g.defined()) squared += g.detach().to(torch::kDouble).pow(2).sum().item<double>();
  return std::sqrt(squared);
}

double gradient_norm_ratio(const torch::Tensor& numerator_loss,
                           const torch::Tensor& denominator_loss,
                           const std::vector<torch::Tensor>& shared_parameters) {
  const double numerator = gradient_norm(numerator_loss, shared_parameters);
  const double denominator = gradient_norm(denominator_loss, shared_parameters);
  if (denominator == 0.0) return numerator == 0.0 ? kNaN : std::numeric_limits<double>::infinity();
  return numerator / denominator;
}

std::vector<torch::Tensor> parameters_reached_by_both(
    const torch::Tensor& loss_a, const torch::Tensor& loss_b,
    const std::vector<torch::Tensor>& parameters) {
  auto a = gradients(loss_a, parameters), b = gradients(loss_b, parameters);
  std::vector<torch::Tensor> both;
  for (std::size_t i = 0; i < parameters.size(); ++i)
    if (a[i].defined() && b[i].defined()) both.push_back(parameters[i]);
  return both;
}

}  // namespace vln::models
