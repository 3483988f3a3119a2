// Panoramic candidates (EnvDrop and Speaker-Follower sweeps) from the precomputed view tables.
#include "vln/sim/panorama.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <unordered_map>

#include "vln/core/error.hpp"

namespace vln::sim {

namespace {
// Python's math.radians(30): 30 * (pi / 180).
const double kRadians30 = 30.0 * (geom::kPi / 180.0);

// volatile so the compiler cannot rewrite pow(x, 2) as x * x: EnvDrop and Speaker-Follower
// compute _loc_distance as np.sqrt(rel_heading ** 2 + rel_elevation ** 2), and CPython's float **
// is C pow, which differs from x * x in the last bit for some angles (e.g. 0.4296 rad).
volatile double g_two = 2.0;

double loc_distance(const NavigableEntry& e) {
  const double two = g_two;
  return std::sqrt(std::pow(e.rel_heading, two) + std::pow(e.rel_elevation, two));
}
}  // namespace

std::vector<PanoramaCandidate> sweep_panorama(const NavigableTable& table, std::size_t ix) {
  const graph::ScanGraph& g = table.graph();
  std::vector<PanoramaCandidate> out;
  std::unordered_map<std::uint32_t, std::size_t> slot;  // neighbour -> position in out
  for (int view = 0; view < geom::kViewCount; ++view) {
    // The sweeping simulator's state: discretized heading and elevation of this view.
    const double state_heading = discrete_heading(view);
    const double state_elevation = discrete_elevation(view);
    const NavigableSpan nav = table.view(ix, view);
    for (std::size_t k = 1; k < nav.size(); ++k) {
      const NavigableEntry& e = nav[k];
      const double distance = loc_distance(e);
      auto it = slot.find(e.ix);
      if (it != slot.end() && !(distance < out[it->second].angular_distance)) continue;
      if (it == slot.end()) {
        it = slot.emplace(e.ix, out.size()).first;
        out.emplace_back();
        out.back().viewpointId = g.id(e.ix);
      }
      PanoramaCandidate& c = out[it->second];
      c.ix = e.ix;
      c.pointId = view;
      c.idx = static_cast<int>(k);
      c.normalized_heading = state_heading + e.rel_heading;
      c.heading = c.normalized_heading;
      c.elevation = state_elevation + e.rel_elevation;
      c.angular_distance = distance;
      c.distance = e.rel_distance;
    }
  }
  return out;
}

void relative_to_view(std::vector<PanoramaCandidate>& candidates, int view_index) {
  const double base_heading = (view_index % geom::kHeadingCount) * kRadians30;
  for (auto& c : candidates) c.heading = c.normalized_heading - base_heading;
}

struct PanoramaCache::Impl {
  struct Slot {
    std::once_flag once;
    std::vector<PanoramaCandidate> candidates;
  };
  std::mutex mutex;
  std::map<std::pair<std::string, std::size_t>, std::unique_ptr<Slot>> slots;
};

PanoramaCache::PanoramaCache(std::shared_ptr<const NavigableCache> cache)
    : cache_(std::move(cache)), impl_(std::make_unique<Impl>()) {
  VLN_CHECK(cache_ != nullptr, "null NavigableCache");
}

PanoramaCache::~PanoramaCache() = default;

const std::vector<PanoramaCandidate>& PanoramaCache::absolute(const std::string& scan_id,
                                                              std::size_t ix) const {
  const NavigableTable& table = cache_->scan(scan_id);
  if (ix >= table.graph().size())
    throw DataError("PanoramaCache", "scan " + scan_id, "ix",
                    "viewpoint index " + std::to_string(ix) + " out of range (" +
                        std::to_string(table.graph().size()) + " records)");
  Impl::Slot* slot = nullptr;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    auto& entry = impl_->slots[{scan_id, ix}];
    if (!entry) entry = std::make_unique<Impl::Slot>();
    slot = entry.get();
  }
  std::call_once(slot->once, [&] { slot->candidates = sweep_panorama(table, ix); });
  return slot->candidates;
}

void PanoramaCache::candidates(const std::string& scan_id, std::size_t ix, int view_index,
                               std::vector<PanoramaCandidate>& out) const {
  VLN_CHECK(view_index >= 0 && view_index < geom::kViewCount, "view index " << view_index);
  out = absolute(scan_id, ix);
  relative_to_view(out, view_index);
}

std::vector<PanoramaCandidate> PanoramaCache::candidates(const std::string& scan_id,
                                                         std::size_t ix, int view_index) const {
  std::vector<PanoramaCandidate> out;
  candidates(scan_id, ix, view_index, out);
  return out;
}

std::vector<SfCandidate> speaker_follower_panorama(const NavigableTable& table, std::size_t ix,
                                                   int view_index) {
  VLN_CHECK(view_index >= 0 && view_index < geom::kViewCount, "view index " << view_index);
  const graph::ScanGraph& g = table.graph();
  const double angle_inc = geom::kPi / 6.0;  // np.pi / 6.
  const int heading_step = view_index % geom::kHeadingCount;
  std::vector<SfCandidate> found;
  std::unordered_map<std::uint32_t, std::size_t> slot;
  for (int rel_view = 0; rel_view < geom::kViewCount; ++rel_view) {
    const double base_rel_heading = (rel_view % 12) * angle_inc;
    const double base_rel_elevation = (rel_view / 12 - 1) * angle_inc;
    const int abs_view = (heading_step + rel_view % 12) % 12 + 12 * (rel_view / 12);
    const NavigableSpan nav = table.view(ix, abs_view);
    for (std::size_t k = 1; k < nav.size(); ++k) {
      const NavigableEntry& e = nav[k];
      const double distance = loc_distance(e);
      auto it = slot.find(e.ix);
      if (it != slot.end() && !(distance < found[it->second].angular_distance)) continue;
      if (it == slot.end()) {
        it = slot.emplace(e.ix, found.size()).first;
        found.emplace_back();
        found.back().viewpointId = g.id(e.ix);
      }
      SfCandidate& c = found[it->second];
      c.ix = e.ix;
      c.absViewIndex = abs_view;
      const double x = base_rel_heading + e.rel_heading;
      // _canonical_angle: x - 2pi * round(x / 2pi), Python 3 round = half to even.
      c.rel_heading = x - 2 * geom::kPi * std::nearbyint(x / (2 * geom::kPi));
      c.rel_elevation = base_rel_elevation + e.rel_elevation;
      c.angular_distance = distance;
    }
  }
  std::stable_sort(found.begin(), found.end(), [](const SfCandidate& a, const SfCandidate& b) {
    return std::abs(a.rel_heading) < std::abs(b.rel_heading);
  });
  return found;
}

std::vector<ActionTuple> envdrop_actions(int view_index, int pointId, int idx) {
  VLN_CHECK(view_index >= 0 && view_index < geom::kViewCount, "view index " << view_index);
  VLN_CHECK(pointId >= 0 && pointId < geom::kViewCount, "pointId " << pointId);
  std::vector<ActionTuple> out;
  int level = view_index / 12;
  const int target_level = pointId / 12;
  for (; level < target_level; ++level) out.push_back(action_tuple(LowLevelAction::Up));
  for (; level > target_level; --level) out.push_back(action_tuple(LowLevelAction::Down));
  // Elevation changes keep the heading, so only right turns remain.
  const int turns = ((pointId % 12) - (view_index % 12) + 12) % 12;
  for (int t = 0; t < turns; ++t) out.push_back(action_tuple(LowLevelAction::Right));
  out.push_back(ActionTuple{idx, 0, 0});
  return out;
}

std::vector<ActionTuple> speaker_follower_actions(int view_index, int pointId, int idx) {
  VLN_CHECK(view_index >= 0 && view_index < geom::kViewCount, "view index " << view_index);
  VLN_CHECK(pointId >= 0 && pointId < geom::kViewCount, "pointId " << pointId);
  std::vector<ActionTuple> out;
  int heading = (pointId % 12) - (view_index % 12);
  heading = ((heading + 6) % 12 + 12) % 12 - 6;  // Python (h + 6) % 12 - 6 -> [-6, 5]
  for (int t = 0; t < std::abs(heading); ++t)
    out.push_back(action_tuple(heading > 0 ? LowLevelAction::Right : LowLevelAction::Left));
  const int elevation = pointId / 12 - view_index / 12;
  for (int t = 0; t < std::abs(elevation); ++t)
    out.push_back(action_tuple(elevation > 0 ? LowLevelAction::Up : LowLevelAction::Down));
  out.push_back(ActionTuple{idx, 0, 0});
  return out;
}

}  // namespace vln::sim
