// Environmental dropout (EnvDrop back-translation, reference digest 6.5): one dropout mask over
// the visual feature channels, values 0 or 1 / (1 - p), shared by every view and candidate row
// a rollout reads at every step, so a back-translated episode happens in a consistently
// "different" environment. EnvDrop draws one mask for the whole batch; the scope is a choice:
// recipe::MaskScope (back_translation.mask_scope):
//  - kBatch: one mask for the rollout (the reference);
//  - kScan: one mask per scan of the batch;
//  - kViewpoint: one mask per (scan, viewpoint) (EnvDrop's unused viewpoint_drop_mask).
// Masks are functions of (rollout seed, key): the same key gives the same mask within a rollout
// (and on the speaker's side of it), another rollout seed gives another mask.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/recipe/recipe.hpp"

namespace vln::agents {

using recipe::MaskScope;

class EnvironmentDropout {
 public:
  /// feature_dim visual channels (> 0), drop probability p in [0, 1).
  EnvironmentDropout(int feature_dim, double p, MaskScope scope, std::uint64_t rollout_seed);

  /// The mask [feature_dim] float for a row read at (scan, viewpoint) under this scope.
  const torch::Tensor& mask(const std::string& scan, const std::string& viewpoint);
  /// One mask per (scan, viewpoint) pair: [N, feature_dim].
  torch::Tensor masks(const std::vector<std::pair<std::string, std::string>>& places);
  /// Distinct masks drawn so far (1 for kBatch).
  std::size_t drawn() const { return cache_.size(); }

 private:
  std::string key(const std::string& scan, const std::string& viewpoint) const;

  int feature_dim_;
  double p_;
  MaskScope scope_;
  std::uint64_t seed_;
  std::map<std::string, torch::Tensor> cache_;
};

/// The speaker's side of a rollout: the mask of every step of each episode's path, [B, T,
/// feature_dim] with T = max(steps, longest path); steps past a path's end repeat its last
/// viewpoint's mask (the encoder ignores them). EnvDropSpeakerAgent::generate takes it.
torch::Tensor route_masks(EnvironmentDropout& dropout,
                          const std::vector<const data::Episode*>& episodes,
                          std::int64_t steps = 0);

}  // namespace vln::agents
