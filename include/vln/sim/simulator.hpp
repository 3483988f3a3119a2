// Batched simulator with MatterSim v0.2 navigation semantics, rendering off (reference digest
// sections 1.2-1.5). Angles in radians, positions in metres, world frame z-up; heading from +y,
// turning right positive; elevation up positive.
//
// Arithmetic follows MatterSim exactly: positions are float32 (jsoncpp asFloat -> glm::vec3),
// the direction to a neighbour, its length, the field-of-view cosine and the atan2 for
// rel_heading are float32 (glm::vec3 maths; atan2 of two floats resolves to the float overload
// in a build that includes OpenCV), rel_elevation = atan2(double(dz), double(|d_xy|)) - elevation
// in double, the FOV test is cos_angle >= cos(vfov * width / height / 2) and the list is sorted
// with std::sort by sqrt(rel_heading^2 + rel_elevation^2) (entry 0 = the current location).
//
// Speed: in discretized mode every (viewpoint, view) pair has only 36 possible states, so the
// navigable lists of a scan are computed once (NavigableTable, shared through NavigableCache)
// and a step is a table look-up; SimState strings are rewritten only where they change.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vln/geom/angles.hpp"
#include "vln/graph/nav_graph.hpp"

namespace vln::sim {

struct SimConfig {
  int width = 640;                          ///< image width (pixels); only the aspect ratio matters
  int height = 480;                         ///< image height (pixels)
  double vfov = geom::deg2rad(60.0);        ///< vertical field of view (radians)
  bool discretized = true;                  ///< 30-degree views (viewIndex 0..35), as all R2R code
  double min_elevation = -0.94;             ///< continuous mode only (radians)
  double max_elevation = 0.94;              ///< continuous mode only (radians)
  /// Throws vln::DataError (file "SimConfig") for width/height <= 0, vfov outside (0, pi),
  /// or elevation limits outside MatterSim's accepted ranges (-pi/2, 0) and (0, pi/2).
  void validate() const;
};

struct Viewpoint {
  std::string viewpointId;
  std::uint32_t ix = 0;  ///< index into the scan's connectivity records
  double x = 0, y = 0, z = 0;  ///< position (metres; float32 values, as MatterSim)
  double rel_heading = 0;      ///< relative to the camera heading (radians), right positive
  double rel_elevation = 0;    ///< relative to the camera elevation (radians), up positive
  double rel_distance = 0;     ///< 3-D distance from the agent (metres)
};

struct SimState {
  std::string scanId;
  int step = 0;       ///< actions since newEpisode
  int viewIndex = 0;  ///< 0..35 in discretized mode (0 in continuous mode)
  double heading = 0;    ///< radians, [0, 2pi)
  double elevation = 0;  ///< radians
  Viewpoint location;    ///< rel_* are 0
  std::vector<Viewpoint> navigableLocations;  ///< [0] = location, then by angular distance
};

/// One navigable location in the hot path (no strings).
struct NavigableEntry {
  std::uint32_t ix = 0;
  double rel_heading = 0, rel_elevation = 0, rel_distance = 0;
};

/// A contiguous read-only range of NavigableEntry.
struct NavigableSpan {
  const NavigableEntry* data = nullptr;
  std::size_t count = 0;
  std::size_t size() const { return count; }
  bool empty() const { return count == 0; }
  const NavigableEntry& operator[](std::size_t k) const { return data[k]; }
  const NavigableEntry* begin() const { return data; }
  const NavigableEntry* end() const { return data + count; }
};

/// MatterSim's populateNavigable for one agent at viewpoint `ix` with camera `heading` and
/// `elevation` (radians, as stored in the state): writes entry 0 (ix itself, zeros) and every
/// neighbour j (unobstructed[ix][j], included[j], j != ix) inside the horizontal field of view,
/// sorted. `out` is cleared first and keeps its capacity.
void compute_navigable(const graph::ScanGraph& graph, const SimConfig& cfg, std::size_t ix,
                       double heading, double elevation, std::vector<NavigableEntry>& out);

/// Discretized heading (radians) of view `view`: (view % 12) * (2pi / 12), as MatterSim stores it.
double discrete_heading(int view);
/// Discretized elevation (radians) of view `view`: -pi/6, 0 or pi/6.
double discrete_elevation(int view);

/// navigableLocations of every (viewpoint, view) of one scan for the 36 discretized views.
class NavigableTable {
 public:
  NavigableTable(const graph::ScanGraph& graph, const SimConfig& cfg);
  const graph::ScanGraph& graph() const { return *graph_; }
  /// Entries for viewpoint ix looking at discretized view `view` (0..35); [0] = ix.
  NavigableSpan view(std::size_t ix, int view) const {
    const std::size_t k = ix * geom::kViewCount + static_cast<std::size_t>(view);
    return {entries_.data() + offsets_[k], offsets_[k + 1] - offsets_[k]};
  }

 private:
  const graph::ScanGraph* graph_;
  std::vector<NavigableEntry> entries_;
  std::vector<std::uint32_t> offsets_;  // (size * 36 + 1) offsets into entries_
};

/// Thread-safe, lazily filled NavigableTables per scan; share one between simulators and
/// panorama caches with the same config. The NavGraphSet must outlive it.
class NavigableCache {
 public:
  NavigableCache(const graph::NavGraphSet& graphs, SimConfig cfg);
  ~NavigableCache();
  const graph::NavGraphSet& graphs() const { return *graphs_; }
  const SimConfig& config() const { return cfg_; }
  /// Loads the scan graph and builds its table on first use; unknown scan -> DataError.
  const NavigableTable& scan(const std::string& scan_id) const;

 private:
  struct Impl;
  const graph::NavGraphSet* graphs_;
  SimConfig cfg_;
  std::unique_ptr<Impl> impl_;
};

/// Batched simulator (MatterSim v0.2 API, rendering off). Not thread-safe; use one per thread.
class Simulator {
 public:
  /// `graphs` must outlive the simulator. batch_size >= 1.
  Simulator(const graph::NavGraphSet& graphs, SimConfig cfg, std::size_t batch_size);
  /// Shares precomputed tables with other simulators/panorama caches.
  Simulator(std::shared_ptr<const NavigableCache> cache, std::size_t batch_size);
  ~Simulator();
  Simulator(Simulator&&) noexcept;
  Simulator& operator=(Simulator&&) noexcept;

  std::size_t batch_size() const { return states_.size(); }
  const SimConfig& config() const { return cache_->config(); }
  const NavigableCache& cache() const { return *cache_; }

  /// Starts every environment (vectors of batch_size). Heading is normalised into [0, 2pi) and,
  /// in discretized mode, snapped to 30-degree steps; elevation snaps to -30/0/+30 degrees
  /// (continuous mode: clamped to the limits). All inputs are checked before any environment
  /// changes: unknown scan or viewpoint, an excluded viewpoint, non-finite angles or wrong
  /// vector sizes -> vln::DataError naming the environment.
  void newEpisode(const std::vector<std::string>& scanIds,
                  const std::vector<std::string>& viewpointIds, const std::vector<double>& headings,
                  const std::vector<double>& elevations);
  /// Single environment version of newEpisode.
  void newEpisode(std::size_t env, const std::string& scanId, const std::string& viewpointId,
                  double heading, double elevation);

  /// MatterSim makeAction: move to navigableLocations[index] (computed for the old view), then
  /// turn: discretized mode uses only the sign of heading/elevation (+-30 degrees), continuous
  /// mode adds them. All environments are checked first; if any index is outside
  /// [0, navigableLocations.size()) (or an env has no episode, or an angle is not finite)
  /// vln::DataError names the first bad environment and its index and NO environment changes.
  void makeAction(const std::vector<int>& index, const std::vector<double>& heading,
                  const std::vector<double>& elevation);
  /// Single environment version (other environments untouched); same checks.
  void makeAction(std::size_t env, int index, double heading, double elevation);

  const std::vector<SimState>& getState() const { return states_; }
  const SimState& state(std::size_t env) const { return states_.at(env); }

  // ---- hot-path accessors (no strings) ----
  std::uint32_t location_index(std::size_t env) const { return hot_[env].ix; }
  int view_index(std::size_t env) const { return hot_[env].view; }
  NavigableSpan navigable(std::size_t env) const { return {hot_[env].nav, hot_[env].nav_count}; }
  /// Graph of the scan env is in (requires an episode).
  const graph::ScanGraph& graph(std::size_t env) const;

 private:
  struct Hot {
    const NavigableTable* table = nullptr;
    std::uint32_t ix = 0;
    int view = 0;
    int step = 0;
    double heading = 0, elevation = 0;
    const NavigableEntry* nav = nullptr;
    std::size_t nav_count = 0;
    std::vector<NavigableEntry> scratch;  // continuous mode only
  };
  void check_action(std::size_t env, int index, double heading, double elevation) const;
  void apply_action(std::size_t env, int index, double heading, double elevation);
  void set_view(Hot& hot, double heading, double elevation) const;
  void refresh_navigable(Hot& hot);
  void sync_state(std::size_t env, bool location_changed);

  std::shared_ptr<const NavigableCache> cache_;
  std::vector<Hot> hot_;
  std::vector<SimState> states_;
  std::vector<std::vector<std::uint32_t>> shown_ix_;  // ix behind each navigableLocations entry
};

}  // namespace vln::sim
