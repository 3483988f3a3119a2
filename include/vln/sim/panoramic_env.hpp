// Panoramic (EnvDrop) environment batch, torch-free (reference digest 1.6 and 6.1): per agent
// the 36 view features, EnvDrop's candidate list (make_candidate, cached form), the candidate
// teacher and the executor of make_equiv_action, with the trajectory EnvDrop records.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/core/error.hpp"
#include "vln/data/episode.hpp"
#include "vln/data/features.hpp"
#include "vln/data/trajectory.hpp"
#include "vln/sim/panorama.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::sim {

/// EnvDrop's angleFeatSize: [sin h, cos h, sin e, cos e] tiled 32 times.
constexpr int kAngleFeatureSize = 128;
using AngleFeature = std::array<float, kAngleFeatureSize>;

/// EnvDrop utils.angle_feature: sin/cos in double, stored as float32, interleaved
/// (sin h, cos h, sin e, cos e, sin h, ...). Angles in radians.
AngleFeature angle_feature(double heading, double elevation);
/// Same, written to out[0..128).
void angle_feature(double heading, double elevation, float* out);

/// EnvDrop get_point_angle_feature(view_index): 36 x 128 floats, row v = angle_feature(heading
/// of view v - (view_index % 12) * radians(30), elevation of view v). Points into a table built
/// once (thread-safe); view_index in 0..35.
const float* point_angle_features(int view_index);

/// One trajectory entry, compact so that copying a state is cheap (no strings).
/// What every panoramic environment does at an episode's start: agent `i` of `sim` starts at
/// the path's start with the episode heading and elevation 0; returns the goal's index. A goal
/// the graph cannot reach -> DataError naming the graph file, the episode and "path".
std::uint32_t start_episode(Simulator& sim, std::size_t i, const data::Episode& episode);

/// The error for a shortest path whose next hop `next` (from `here` towards `goal`) is not among
/// the simulator's candidates (an asymmetric unobstructed pair): names the graph file and
/// "unobstructed".
DataError unreachable_next_hop(const graph::ScanGraph& graph, std::uint32_t here,
                               std::uint32_t next, std::uint32_t goal);

struct PathEntry {
  std::uint32_t ix = 0;               ///< viewpoint index in the scan
  double heading = 0, elevation = 0;  ///< radians, as the simulator state holds them
};

/// An agent's observation (EnvDrop env.py _get_obs).
struct PanoramicObservation {
  std::string scan, viewpoint;
  std::uint32_t ix = 0;               ///< viewpoint index in the scan
  double heading = 0, elevation = 0;  ///< radians (MatterSim convention)
  int view_index = 0;                 ///< 0..35
  const float* features = nullptr;    ///< 36 x feature_dim (row = view), nullptr in no-vision mode
  /// make_candidate's list (order of first discovery; heading relative to view_index).
  std::vector<PanoramaCandidate> candidates;
  /// Candidate on the shortest path to the goal; == candidates.size() (STOP) at the goal.
  int teacher = 0;
  double distance_to_goal = 0;  ///< shortest-path metres
};

/// Everything that makes one agent what it is: copy it to branch (beam search), set it back to
/// continue. Copy cost: a vector of 24-byte PathEntry (one per low-level action) and a few words.
struct PanoramicState {
  const data::Episode* episode = nullptr;
  std::uint32_t goal_ix = 0;
  std::uint32_t ix = 0;
  int view_index = 0;
  bool ended = false;
  std::vector<PathEntry> trajectory;  ///< start + one entry per low-level action (EnvDrop)
};

/// A batch of panoramic agents over shared caches. Not thread-safe; one per thread.
class PanoramicEnv {
 public:
  /// features may be null (no-vision mode); capacity = the largest batch reset() accepts.
  PanoramicEnv(std::shared_ptr<const PanoramaCache> panorama, const data::FeatureStore* features,
               std::size_t capacity);

  /// One agent per episode, at its path's start with the episode heading and elevation 0; the
  /// trajectory starts with that state. Errors (DataError): unknown scan or viewpoint, a missing
  /// feature row (naming the feature file), a goal unreachable from the start.
  void reset(const std::vector<const data::Episode*>& episodes);
  std::size_t size() const { return states_.size(); }
  const PanoramicObservation& observation(std::size_t i) const { return observations_.at(i); }
  const std::vector<PanoramicObservation>& observations() const { return observations_; }
  const data::Episode& episode(std::size_t i) const { return *states_.at(i).episode; }
  bool ended(std::size_t i) const { return states_.at(i).ended; }
  const graph::ScanGraph& graph(std::size_t i) const { return sim_.graph(i); }

  /// Per agent: a candidate index (turns as make_equiv_action, then the move; every low-level
  /// action appends its resulting state to the trajectory), == candidates.size() (STOP: the
  /// agent ends, nothing is appended) or -1 (no-op, for agents that already ended). A move for
  /// an ended agent or an index outside [-1, size] is a bug (InternalError).
  void step(const std::vector<int>& choices);
  /// The teacher's choice for every agent (-1 for agents that ended).
  std::vector<int> teacher_choices() const;

  /// D of the view features (0 in no-vision mode); candidate rows are D + 128 floats.
  int feature_dim() const { return features_ ? features_->dim() : 0; }
  int candidate_feature_dim() const { return feature_dim() + kAngleFeatureSize; }
  /// Rows (feature of pointId ++ angle_feature(heading, elevation)) for every candidate of agent
  /// i, then a zero STOP row if with_stop: (candidates.size() + with_stop) x candidate_feature_dim.
  void candidate_features(std::size_t i, float* out, bool with_stop = true) const;
  /// EnvDrop's view features: 36 rows of (feature of view v ++ point_angle_features(view)[v]).
  void view_features(std::size_t i, float* out) const;

  /// The trajectory as results-file entries (viewpoint ids).
  std::vector<data::TrajectoryPoint> trajectory(std::size_t i) const;
  /// Copy (cost: the trajectory vector) / restore (newEpisode on the simulator and a new
  /// observation: two hash look-ups, the cached candidate list copied, the feature look-up).
  const PanoramicState& state(std::size_t i) const { return states_.at(i); }
  void set_state(std::size_t i, const PanoramicState& state);

 private:
  void start(std::size_t i);
  void observe(std::size_t i);
  void execute(std::size_t i, const PanoramaCandidate& target);

  std::shared_ptr<const PanoramaCache> panorama_;
  const data::FeatureStore* features_;
  Simulator sim_;
  std::vector<PanoramicState> states_;
  std::vector<PanoramicObservation> observations_;
};

}  // namespace vln::sim
