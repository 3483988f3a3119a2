// Speaker-Follower's panoramic environment batch, torch-free (reference digest 1.6 and 5.1): per
// agent the 36-view panorama feature with SF's loc embedding, the action list [STOP] + SF's
// candidates sorted by |rel_heading|, the candidate teacher, and the _navigate_to_location
// executor recording every low-level action's state (as PanoramicEnv does for EnvDrop).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/data/trajectory.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/panoramic_env.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::sim {

/// SF's loc embedding size: four blocks of 32 (sin h, cos h, sin e, cos e).
constexpr int kSfLocEmbeddingSize = 128;
/// Index of STOP in SF's action list; candidate k of an observation is action k + 1.
constexpr int kSfStop = 0;

/// SF's block encoding of (heading, elevation), radians, written to out[0..128): 32 x sin h,
/// 32 x cos h, 32 x sin e, 32 x cos e (sin/cos in double, stored as float32).
void sf_loc_embedding(double heading, double elevation, float* out);

/// The loc embedding of view `view` (0..35) for an agent looking at `agent_view`: heading
/// ((view - agent_view) mod 12) * 30 deg (in [0, 330]), elevation (row - 1) * 30 deg.
void sf_view_loc_embedding(int view, int agent_view, float* out);

/// An agent's observation (SF env.py observe).
struct SfObservation {
  std::string scan, viewpoint;
  std::uint32_t ix = 0;               ///< viewpoint index in the scan
  double heading = 0, elevation = 0;  ///< radians (MatterSim convention)
  int view_index = 0;                 ///< 0..35
  const float* features = nullptr;    ///< 36 x feature_dim (row = view), nullptr in no-vision mode
  /// speaker_follower_panorama's list (sorted by |rel_heading|): candidate k is action k + 1.
  std::vector<SfCandidate> candidates;
  /// Action on the shortest path to the goal: kSfStop at the goal, else 1 + candidate index.
  int teacher = kSfStop;
  double distance_to_goal = 0;  ///< shortest-path metres
  int action_count() const { return static_cast<int>(candidates.size()) + 1; }
  /// The action that goes to `viewpoint_id`: kSfStop for this viewpoint, 1 + k for candidate
  /// k, -1 when it is not a candidate (not navigable from here).
  int action_to(const std::string& viewpoint_id) const {
    if (viewpoint_id == viewpoint) return kSfStop;
    for (std::size_t k = 0; k < candidates.size(); ++k)
      if (candidates[k].viewpointId == viewpoint_id) return static_cast<int>(k) + 1;
    return -1;
  }
};

/// Everything that makes one SF agent what it is: copy it to branch (beam search), set it back to
/// continue. Copy cost: the trajectory vector (24-byte PathEntry per low-level action).
struct SfAgentState {
  const data::Episode* episode = nullptr;
  std::uint32_t goal_ix = 0;
  std::uint32_t ix = 0;  ///< viewpoint index in the scan
  int view_index = 0;    ///< 0..35 (the discretized simulator's heading and elevation)
  bool ended = false;
  std::vector<PathEntry> trajectory;  ///< start + one entry per low-level action
};

/// A batch of SF panoramic agents over a shared navigable cache. Not thread-safe.
class SpeakerFollowerEnv {
 public:
  /// features may be null (no-vision mode); capacity = the largest batch reset() accepts.
  SpeakerFollowerEnv(std::shared_ptr<const NavigableCache> cache,
                     const data::FeatureStore* features, std::size_t capacity);

  /// One agent per episode at its path's start (episode heading, elevation 0); the trajectory
  /// starts with that state. DataError: unknown scan or viewpoint, a missing feature row, a
  /// goal unreachable from the start, a shortest-path hop the simulator cannot move to.
  void reset(const std::vector<const data::Episode*>& episodes);
  std::size_t size() const { return states_.size(); }
  std::size_t capacity() const { return sim_.batch_size(); }
  const SfObservation& observation(std::size_t i) const { return observations_.at(i); }
  const std::vector<SfObservation>& observations() const { return observations_; }
  const data::Episode& episode(std::size_t i) const { return *states_.at(i).episode; }
  bool ended(std::size_t i) const { return states_.at(i).ended; }
  const graph::ScanGraph& graph(std::size_t i) const { return sim_.graph(i); }

  /// Per agent: an action (kSfStop: the agent ends, nothing is recorded; k >= 1: turn the
  /// minimal way to candidate k - 1's view, adjust the row, move, recording the state after
  /// every low-level action) or -1 (no-op, for agents that already ended). Any other action
  /// for an ended agent or outside [-1, action_count) is a bug (InternalError).
  void step(const std::vector<int>& actions);
  /// The same for agent i alone.
  void step(std::size_t i, int action);
  /// The teacher's action for every agent (-1 for agents that ended).
  std::vector<int> teacher_actions() const;

  /// D of the view features (0 in no-vision mode); panorama and action rows are D + 128 floats.
  int feature_dim() const { return features_ ? features_->dim() : 0; }
  int embedding_dim() const { return feature_dim() + kSfLocEmbeddingSize; }
  /// 36 rows of [feature of view v ; sf_view_loc_embedding(v, view_index)].
  void panorama_features(std::size_t i, float* out) const;
  /// action_count() rows: a zero STOP row, then per candidate [feature of absViewIndex ;
  /// sf_loc_embedding(rel_heading, rel_elevation)].
  void action_embeddings(std::size_t i, float* out) const;

  /// The trajectory as results-file entries (viewpoint ids).
  std::vector<data::TrajectoryPoint> trajectory(std::size_t i) const;
  /// The same for a saved state.
  std::vector<data::TrajectoryPoint> trajectory(const SfAgentState& state) const;
  /// Copy / restore (newEpisode at the state's viewpoint and view, then a new observation: the
  /// candidate list and the feature look-up).
  const SfAgentState& state(std::size_t i) const { return states_.at(i); }
  void set_state(std::size_t i, const SfAgentState& state);

 private:
  using State = SfAgentState;
  void start(std::size_t i);
  void observe(std::size_t i);
  void execute(std::size_t i, const SfCandidate& target);

  std::shared_ptr<const NavigableCache> cache_;
  const data::FeatureStore* features_;
  Simulator sim_;
  std::vector<State> states_;
  std::vector<SfObservation> observations_;
};

}  // namespace vln::sim
