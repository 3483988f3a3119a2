// Panoramic action space (reference digest 1.6): the neighbours of a viewpoint, each with the
// discretized view it is best seen from, and executors that turn "go to candidate k" into
// low-level simulator actions.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/sim/actions.hpp"
#include "vln/sim/simulator.hpp"

namespace vln::sim {

/// One EnvDrop candidate (r2r_src/env.py make_candidate).
struct PanoramaCandidate {
  std::uint32_t ix = 0;     ///< neighbour's index in the scan
  std::string viewpointId;  ///< neighbour's id
  int pointId = 0;          ///< absolute view index (0..35) it is seen best from
  int idx = 0;              ///< its index in that view's navigableLocations (>= 1)
  /// Heading relative to the agent's current view heading (radians, NOT wrapped): EnvDrop's
  /// cached form normalized_heading - (viewIndex % 12) * radians(30).
  double heading = 0;
  double elevation = 0;           ///< absolute elevation from the horizon (radians)
  double normalized_heading = 0;  ///< absolute: view heading + rel_heading in that view
  /// sqrt(rel_heading^2 + rel_elevation^2) in view pointId: EnvDrop's 'distance' field, with
  /// C pow for the squares as Python's ** (x * x differs from it in the last bit for some angles)
  double angular_distance = 0;
  double distance = 0;  ///< metres (MatterSim rel_distance; not EnvDrop's 'distance')
};

/// EnvDrop's sweep (views 0..35 from heading 0, elevation -30 deg): per neighbour the view with
/// the smallest angular distance (first one on ties), in order of first discovery; `heading`
/// holds the absolute (normalized) heading. Uncached.
std::vector<PanoramaCandidate> sweep_panorama(const NavigableTable& table, std::size_t ix);

/// Re-express absolute candidates for an agent looking at `view_index` (sets `heading`).
void relative_to_view(std::vector<PanoramaCandidate>& candidates, int view_index);

/// Thread-safe cache of sweep_panorama per (scan, viewpoint), as EnvDrop's buffered_state_dict.
class PanoramaCache {
 public:
  explicit PanoramaCache(std::shared_ptr<const NavigableCache> cache);
  ~PanoramaCache();
  /// Absolute candidates (heading == normalized_heading); computed once per viewpoint.
  const std::vector<PanoramaCandidate>& absolute(const std::string& scan_id, std::size_t ix) const;
  /// Candidates for an agent at ix looking at view_index (0..35); `out` is overwritten.
  void candidates(const std::string& scan_id, std::size_t ix, int view_index,
                  std::vector<PanoramaCandidate>& out) const;
  std::vector<PanoramaCandidate> candidates(const std::string& scan_id, std::size_t ix,
                                            int view_index) const;
  const NavigableCache& navigable() const { return *cache_; }
  std::shared_ptr<const NavigableCache> navigable_ptr() const { return cache_; }

 private:
  struct Impl;
  std::shared_ptr<const NavigableCache> cache_;
  std::unique_ptr<Impl> impl_;
};

/// Speaker-Follower candidate (tasks/R2R/env.py _get_panorama_states), for an agent at view v.
struct SfCandidate {
  std::uint32_t ix = 0;
  std::string viewpointId;
  int absViewIndex = 0;      ///< absolute view it is seen best from
  double rel_heading = 0;    ///< relative to the agent's heading, wrapped to [-pi, pi]
  double rel_elevation = 0;  ///< absolute elevation from the horizon
  double angular_distance = 0;
};
/// SF's sweep from the agent's view (rows from looking down, headings from the agent's):
/// sorted by |rel_heading| (stable). SF prepends STOP as index 0; this list does not.
std::vector<SfCandidate> speaker_follower_panorama(const NavigableTable& table, std::size_t ix,
                                                   int view_index);

/// EnvDrop make_equiv_action: up/down until the row matches pointId / 12, turn right until
/// viewIndex == pointId, then move with index idx. Starts from the agent's `view_index`.
std::vector<ActionTuple> envdrop_actions(int view_index, int pointId, int idx);
/// Speaker-Follower _navigate_to_location: the minimal number of +-30 degree turns (the delta
/// wrapped into [-6, 5] steps), then up/down to the row, then move with index idx.
std::vector<ActionTuple> speaker_follower_actions(int view_index, int pointId, int idx);

}  // namespace vln::sim
