#include "vln/agents/envdrop/env_dropout.hpp"

#include <ATen/CPUGeneratorImpl.h>

#include <algorithm>

#include "vln/core/error.hpp"
#include "vln/core/hash.hpp"

namespace vln::agents {

EnvironmentDropout::EnvironmentDropout(int feature_dim, double p, MaskScope scope,
                                       std::uint64_t rollout_seed)
    : feature_dim_(feature_dim), p_(p), scope_(scope), seed_(rollout_seed) {
  VLN_CHECK(feature_dim > 0 && p >= 0.0 && p < 1.0, "feature_dim " << feature_dim << " p " << p);
}

std::string EnvironmentDropout::key(const std::string& scan, const std::string& viewpoint) const {
  switch (scope_) {
    case MaskScope::kBatch: return "";
    case MaskScope::kScan: return scan;
    case MaskScope::kViewpoint: return scan + "/" + viewpoint;
  }
  return "";
}

const torch::Tensor& EnvironmentDropout::mask(const std::string& scan,
                                              const std::string& viewpoint) {
  const auto k = key(scan, viewpoint);
  auto found = cache_.find(k);
  if (found != cache_.end()) return found->second;
  // Its own generator seeded by (rollout seed, key): the mask of a key never depends on which
  // other keys were drawn before it, nor does drawing it disturb the trainer's generator.
  auto generator = at::detail::createCPUGenerator(seed_ ^ hash::content_hash(k));
  auto keep = torch::empty({feature_dim_}, torch::kFloat).bernoulli_(1.0 - p_, generator);
  return cache_.emplace(k, keep / (1.0 - p_)).first->second;
}

torch::Tensor EnvironmentDropout::masks(
    const std::vector<std::pair<std::string, std::string>>& places) {
  std::vector<torch::Tensor> rows;
  rows.reserve(places.size());
  for (const auto& [scan, viewpoint] : places) rows.push_back(mask(scan, viewpoint));
  return torch::stack(rows, 0);
}

torch::Tensor route_masks(EnvironmentDropout& dropout,
                          const std::vector<const data::Episode*>& episodes, std::int64_t steps) {
  for (const auto* ep : episodes)
    steps = std::max(steps, static_cast<std::int64_t>(ep->path.size()));
  std::vector<torch::Tensor> rows;
  rows.reserve(episodes.size());
  for (const auto* ep : episodes) {
    VLN_CHECK(!ep->path.empty(), "episode " << ep->instr_id << " has an empty path");
    std::vector<torch::Tensor> along;
    for (std::int64_t t = 0; t < steps; ++t) {
      const auto at = std::min(static_cast<std::size_t>(t), ep->path.size() - 1);
      along.push_back(dropout.mask(ep->scan, ep->path[at]));
    }
    rows.push_back(torch::stack(along, 0));
  }
  return torch::stack(rows, 0);
}

}  // namespace vln::agents
