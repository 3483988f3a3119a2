// The environment batch of low-level (Seq2Seq) agents, beside PanoramicEnv and
// SpeakerFollowerEnv: R2R episodes + vln::sim::Simulator +
// FeatureStore -> per-agent observations (current view feature, navigable count, shortest-path
// teacher action, distance to goal). Torch-free.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/data/trajectory.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::sim {

struct LowLevelObservation {
  std::string scan, viewpoint;
  std::uint32_t ix = 0;               ///< panorama index in the scan
  double heading = 0, elevation = 0;  ///< radians (MatterSim convention)
  int view_index = 0;                 ///< 0..35
  int navigable_count = 0;            ///< |navigableLocations| (entry 0 = here; forward needs >= 2)
  std::int64_t teacher_action = 0;    ///< 0..5 = left, right, up, down, forward, stop (digest 4)
  double distance_to_goal = 0;        ///< shortest-path metres
  const float* feature = nullptr;     ///< dim floats of view `view_index`, or nullptr (no-vision)
};

class LowLevelEnv {
 public:
  /// features may be null (no-vision mode). capacity = largest batch that reset() accepts.
  LowLevelEnv(std::shared_ptr<const NavigableCache> cache, const data::FeatureStore* features,
              std::size_t capacity);

  /// Start one agent per episode (episodes.size() <= capacity) at its path's start with its
  /// heading and elevation 0. A missing feature row -> DataError naming the feature file.
  void reset(const std::vector<const data::Episode*>& episodes);
  std::size_t size() const { return episodes_.size(); }
  const std::vector<LowLevelObservation>& observations() const { return observations_; }
  const data::Episode& episode(std::size_t i) const { return *episodes_[i]; }

  /// One low-level action per agent: 0..4 = left, right, up, down, forward (navigable index 1,
  /// as the reference executes it); anything else (stop, <start>, <ignore>, -1) leaves the agent
  /// where it is. Forward with no navigable location ahead is also a no-op.
  void step(const std::vector<std::int64_t>& actions);

  int feature_dim() const { return features_ ? features_->dim() : 0; }

 private:
  void observe(std::size_t i);

  std::shared_ptr<const NavigableCache> cache_;
  const data::FeatureStore* features_;
  Simulator sim_;
  std::vector<const data::Episode*> episodes_;
  std::vector<std::uint32_t> goal_ix_;
  std::vector<const float*> panorama_features_;  // 36 x dim per agent, refreshed on moves
  std::vector<LowLevelObservation> observations_;
};

/// Trajectory point for the results file from an observation.
inline data::TrajectoryPoint trajectory_point(const LowLevelObservation& o) {
  return {o.viewpoint, o.heading, o.elevation};
}

}  // namespace vln::sim
