// MatterSim v0.2 navigation semantics (see simulator.hpp for the exact arithmetic we follow).
#include "vln/sim/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>

#include "vln/core/error.hpp"
#include "vln/sim/actions.hpp"

namespace vln::sim {

namespace {

// MatterSim's constants: M_PI*2.0/headingCount and M_PI/6.0.
constexpr int kHeadingCount = 12;
constexpr double kHeadingIncrement = geom::kPi * 2.0 / kHeadingCount;
constexpr double kElevationIncrement = geom::kPi / 6.0;

std::string env_name(std::size_t env, std::size_t batch) {
  return "environment " + std::to_string(env) + " of " + std::to_string(batch);
}

}  // namespace

// ---- actions ---------------------------------------------------------------------------------

ActionTuple action_tuple(LowLevelAction action) {
  switch (action) {
    case LowLevelAction::Left: return {0, -1, 0};
    case LowLevelAction::Right: return {0, 1, 0};
    case LowLevelAction::Up: return {0, 0, 1};
    case LowLevelAction::Down: return {0, 0, -1};
    case LowLevelAction::Forward: return {1, 0, 0};
    case LowLevelAction::Stop: return {0, 0, 0};
  }
  VLN_CHECK(false, "unknown LowLevelAction " << static_cast<int>(action));
  return {};
}

const char* action_name(LowLevelAction action) {
  switch (action) {
    case LowLevelAction::Left: return "left";
    case LowLevelAction::Right: return "right";
    case LowLevelAction::Up: return "up";
    case LowLevelAction::Down: return "down";
    case LowLevelAction::Forward: return "forward";
    case LowLevelAction::Stop: return "stop";
  }
  return "?";
}

// ---- config and geometry ---------------------------------------------------------------------

void SimConfig::validate() const {
  if (width <= 0) throw DataError("SimConfig", "", "width", "expected > 0 pixels");
  if (height <= 0) throw DataError("SimConfig", "", "height", "expected > 0 pixels");
  if (!(vfov > 0.0 && vfov < geom::kPi))
    throw DataError("SimConfig", "", "vfov", "expected radians in (0, pi)");
  if (!(min_elevation < 0.0 && min_elevation > -geom::kPi / 2.0))
    throw DataError("SimConfig", "", "min_elevation", "expected radians in (-pi/2, 0)");
  if (!(max_elevation > 0.0 && max_elevation < geom::kPi / 2.0))
    throw DataError("SimConfig", "", "max_elevation", "expected radians in (0, pi/2)");
}

double discrete_heading(int view) {
  return static_cast<double>(view % kHeadingCount) * kHeadingIncrement;
}

double discrete_elevation(int view) {
  const int row = view / kHeadingCount;
  return row == 0 ? -kElevationIncrement : row == 2 ? kElevationIncrement : 0.0;
}

void compute_navigable(const graph::ScanGraph& graph, const SimConfig& cfg, std::size_t ix,
                       double heading, double elevation, std::vector<NavigableEntry>& out) {
  struct Keyed {
    double key;
    NavigableEntry entry;
  };
  // Small fixed-capacity work list; real scans have at most 13 neighbours.
  thread_local std::vector<Keyed> keyed;
  keyed.clear();
  keyed.push_back({0.0, NavigableEntry{static_cast<std::uint32_t>(ix), 0.0, 0.0, 0.0}});

  const double adjusted_heading = geom::kPi / 2.0 - heading;
  const float cam_x = static_cast<float>(std::cos(adjusted_heading));
  const float cam_y = static_cast<float>(std::sin(adjusted_heading));
  const double cos_half_hfov = std::cos(cfg.vfov * cfg.width / cfg.height / 2.0);
  const graph::PositionF here = graph.position_f(ix);
  const auto& unobstructed = graph.panorama(ix).unobstructed;
  for (std::size_t j = 0; j < graph.size(); ++j) {
    if (j == ix || !unobstructed[j] || !graph.included(j)) continue;
    const graph::PositionF there = graph.position_f(j);
    const float tx = there.x - here.x, ty = there.y - here.y, tz = there.z - here.z;
    const float length = std::sqrt(tx * tx + ty * ty + tz * tz);
    const float zero = 0.0f;  // target_dir.z after projecting onto the x-y plane
    const float flat_sq = tx * tx + ty * ty + zero * zero;
    const float flat_length = std::sqrt(flat_sq);
    const double rel_elevation =
        std::atan2(static_cast<double>(tz), static_cast<double>(flat_length)) - elevation;
    const float inv_length = 1.0f / std::sqrt(flat_sq);  // glm::normalize; inf straight up/down
    const float nx = tx * inv_length, ny = ty * inv_length, nz = zero * inv_length;
    const double cos_angle = static_cast<double>(nx * cam_x + ny * cam_y + nz * zero);
    if (!(cos_angle >= cos_half_hfov)) continue;  // NaN (vertical neighbour) is never kept
    const float rel_heading = std::atan2(tx * cam_y - ty * cam_x, tx * cam_x + ty * cam_y);
    keyed.push_back({0.0, NavigableEntry{static_cast<std::uint32_t>(j),
                                         static_cast<double>(rel_heading), rel_elevation,
                                         static_cast<double>(length)}});
  }
  for (auto& k : keyed)
    k.key = std::sqrt(k.entry.rel_heading * k.entry.rel_heading +
                      k.entry.rel_elevation * k.entry.rel_elevation);
  // std::sort with the same key as MatterSim's ViewpointPtrComp gives the same order.
  std::sort(keyed.begin(), keyed.end(), [](const Keyed& a, const Keyed& b) { return a.key < b.key; });
  out.clear();
  for (const auto& k : keyed) out.push_back(k.entry);
}

// ---- NavigableTable / NavigableCache ---------------------------------------------------------

NavigableTable::NavigableTable(const graph::ScanGraph& graph, const SimConfig& cfg)
    : graph_(&graph) {
  const std::size_t n = graph.size();
  offsets_.reserve(n * geom::kViewCount + 1);
  offsets_.push_back(0);
  std::vector<NavigableEntry> scratch;
  for (std::size_t ix = 0; ix < n; ++ix) {
    for (int view = 0; view < geom::kViewCount; ++view) {
      compute_navigable(graph, cfg, ix, discrete_heading(view), discrete_elevation(view), scratch);
      entries_.insert(entries_.end(), scratch.begin(), scratch.end());
      offsets_.push_back(static_cast<std::uint32_t>(entries_.size()));
    }
  }
}

struct NavigableCache::Impl {
  struct Slot {
    std::once_flag once;
    std::unique_ptr<NavigableTable> table;
  };
  std::mutex mutex;
  std::map<std::string, std::unique_ptr<Slot>> slots;
};

NavigableCache::NavigableCache(const graph::NavGraphSet& graphs, SimConfig cfg)
    : graphs_(&graphs), cfg_(cfg), impl_(std::make_unique<Impl>()) {
  cfg_.validate();
}

NavigableCache::~NavigableCache() = default;

const NavigableTable& NavigableCache::scan(const std::string& scan_id) const {
  Impl::Slot* slot = nullptr;
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    auto& entry = impl_->slots[scan_id];
    if (!entry) entry = std::make_unique<Impl::Slot>();
    slot = entry.get();
  }
  std::call_once(slot->once, [&] {
    slot->table = std::make_unique<NavigableTable>(graphs_->scan(scan_id), cfg_);
  });
  return *slot->table;
}

// ---- Simulator -------------------------------------------------------------------------------

Simulator::Simulator(const graph::NavGraphSet& graphs, SimConfig cfg, std::size_t batch_size)
    : Simulator(std::make_shared<NavigableCache>(graphs, cfg), batch_size) {}

Simulator::Simulator(std::shared_ptr<const NavigableCache> cache, std::size_t batch_size)
    : cache_(std::move(cache)), hot_(batch_size), states_(batch_size), shown_ix_(batch_size) {
  VLN_CHECK(cache_ != nullptr, "null NavigableCache");
  if (batch_size == 0) throw DataError("Simulator", "", "batch_size", "expected >= 1");
}

Simulator::~Simulator() = default;
Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;

const graph::ScanGraph& Simulator::graph(std::size_t env) const {
  VLN_CHECK(env < hot_.size() && hot_[env].table, "environment " << env << " has no episode");
  return hot_[env].table->graph();
}

void Simulator::set_view(Hot& hot, double heading, double elevation) const {
  // MatterSim setHeadingElevation.
  double h = std::fmod(heading, geom::kPi * 2.0);
  while (h < 0.0) h += geom::kPi * 2.0;
  if (config().discretized) {
    int step = static_cast<int>(std::lround(h / kHeadingIncrement));
    if (step == kHeadingCount) step = 0;
    hot.heading = static_cast<double>(step) * kHeadingIncrement;
    if (elevation < -kElevationIncrement / 2.0) {
      hot.elevation = -kElevationIncrement;
      hot.view = step;
    } else if (elevation > kElevationIncrement / 2.0) {
      hot.elevation = kElevationIncrement;
      hot.view = step + 2 * kHeadingCount;
    } else {
      hot.elevation = 0.0;
      hot.view = step + kHeadingCount;
    }
  } else {
    hot.heading = h;
    hot.elevation = std::max(std::min(elevation, config().max_elevation), config().min_elevation);
    hot.view = 0;
  }
}

void Simulator::refresh_navigable(Hot& hot) {
  if (config().discretized) {
    NavigableSpan span = hot.table->view(hot.ix, hot.view);
    hot.nav = span.data;
    hot.nav_count = span.count;
  } else {
    compute_navigable(hot.table->graph(), config(), hot.ix, hot.heading, hot.elevation,
                      hot.scratch);
    hot.nav = hot.scratch.data();
    hot.nav_count = hot.scratch.size();
  }
}

void Simulator::sync_state(std::size_t env, bool location_changed) {
  const Hot& hot = hot_[env];
  const graph::ScanGraph& g = hot.table->graph();
  SimState& s = states_[env];
  s.step = hot.step;
  s.viewIndex = hot.view;
  s.heading = hot.heading;
  s.elevation = hot.elevation;
  if (location_changed) {
    const graph::PositionF& p = g.position_f(hot.ix);
    s.location.viewpointId = g.id(hot.ix);  // reuses the string's capacity
    s.location.ix = hot.ix;
    s.location.x = p.x;
    s.location.y = p.y;
    s.location.z = p.z;
    s.location.rel_heading = s.location.rel_elevation = s.location.rel_distance = 0.0;
  }
  // Rewrite navigableLocations in place: strings are copied only where the viewpoint differs.
  auto& nav = s.navigableLocations;
  auto& shown = shown_ix_[env];
  if (nav.size() > hot.nav_count) {
    nav.resize(hot.nav_count);
    shown.resize(hot.nav_count);
  }
  for (std::size_t k = 0; k < hot.nav_count; ++k) {
    const NavigableEntry& e = hot.nav[k];
    if (k == nav.size()) {
      nav.emplace_back();
      shown.push_back(e.ix + 1);  // force the copy below
    }
    Viewpoint& v = nav[k];
    if (shown[k] != e.ix || v.viewpointId.empty()) {
      const graph::PositionF& p = g.position_f(e.ix);
      v.viewpointId = g.id(e.ix);
      v.ix = e.ix;
      v.x = p.x;
      v.y = p.y;
      v.z = p.z;
      shown[k] = e.ix;
    }
    v.rel_heading = e.rel_heading;
    v.rel_elevation = e.rel_elevation;
    v.rel_distance = e.rel_distance;
  }
}

void Simulator::newEpisode(const std::vector<std::string>& scanIds,
                           const std::vector<std::string>& viewpointIds,
                           const std::vector<double>& headings,
                           const std::vector<double>& elevations) {
  const std::size_t n = batch_size();
  if (scanIds.size() != n || viewpointIds.size() != n || headings.size() != n ||
      elevations.size() != n)
    throw DataError("newEpisode", "", "",
                    "expected " + std::to_string(n) + " scanIds, viewpointIds, headings and "
                    "elevations (batch size), got " + std::to_string(scanIds.size()) + ", " +
                    std::to_string(viewpointIds.size()) + ", " + std::to_string(headings.size()) +
                    ", " + std::to_string(elevations.size()));
  // Check everything before changing anything.
  std::vector<const NavigableTable*> tables(n);
  std::vector<std::uint32_t> ixs(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::string env = env_name(i, n);
    if (!cache_->graphs().has_scan(scanIds[i]))
      throw DataError("newEpisode", env, "scanId", "unknown scan '" + scanIds[i] + "'");
    tables[i] = &cache_->scan(scanIds[i]);
    const auto ix = tables[i]->graph().index(viewpointIds[i]);
    if (!ix)
      throw DataError("newEpisode", env, "viewpointId",
                      "unknown viewpoint '" + viewpointIds[i] + "' in scan " + scanIds[i]);
    if (!tables[i]->graph().included(*ix))
      throw DataError("newEpisode", env, "viewpointId",
                      "viewpoint '" + viewpointIds[i] + "' is excluded from the connectivity "
                      "graph of scan " + scanIds[i]);
    if (!std::isfinite(headings[i]))
      throw DataError("newEpisode", env, "heading", "expected a finite angle (radians)");
    if (!std::isfinite(elevations[i]))
      throw DataError("newEpisode", env, "elevation", "expected a finite angle (radians)");
    ixs[i] = static_cast<std::uint32_t>(*ix);
  }
  for (std::size_t i = 0; i < n; ++i) {
    Hot& hot = hot_[i];
    hot.table = tables[i];
    hot.ix = ixs[i];
    hot.step = 0;
    set_view(hot, headings[i], elevations[i]);
    refresh_navigable(hot);
    states_[i].scanId = scanIds[i];
    shown_ix_[i].clear();
    states_[i].navigableLocations.clear();
    sync_state(i, true);
  }
}

void Simulator::newEpisode(std::size_t env, const std::string& scanId,
                           const std::string& viewpointId, double heading, double elevation) {
  VLN_CHECK(env < batch_size(), "environment " << env << " of " << batch_size());
  // Reuse the batched checks on a one-element view of the request.
  const std::size_t n = batch_size();
  const std::string name = env_name(env, n);
  if (!cache_->graphs().has_scan(scanId))
    throw DataError("newEpisode", name, "scanId", "unknown scan '" + scanId + "'");
  const NavigableTable& table = cache_->scan(scanId);
  const auto ix = table.graph().index(viewpointId);
  if (!ix)
    throw DataError("newEpisode", name, "viewpointId",
                    "unknown viewpoint '" + viewpointId + "' in scan " + scanId);
  if (!table.graph().included(*ix))
    throw DataError("newEpisode", name, "viewpointId",
                    "viewpoint '" + viewpointId + "' is excluded from the connectivity graph of "
                    "scan " + scanId);
  if (!std::isfinite(heading))
    throw DataError("newEpisode", name, "heading", "expected a finite angle (radians)");
  if (!std::isfinite(elevation))
    throw DataError("newEpisode", name, "elevation", "expected a finite angle (radians)");
  Hot& hot = hot_[env];
  hot.table = &table;
  hot.ix = static_cast<std::uint32_t>(*ix);
  hot.step = 0;
  set_view(hot, heading, elevation);
  refresh_navigable(hot);
  states_[env].scanId = scanId;
  shown_ix_[env].clear();
  states_[env].navigableLocations.clear();
  sync_state(env, true);
}

void Simulator::check_action(std::size_t env, int index, double heading, double elevation) const {
  const Hot& hot = hot_[env];
  const std::string name = env_name(env, batch_size());
  if (!hot.table)
    throw DataError("makeAction", name, "", "newEpisode must be called before makeAction");
  if (index < 0 || static_cast<std::size_t>(index) >= hot.nav_count)
    throw DataError("makeAction", name, "index",
                    "invalid action index " + std::to_string(index) + ": expected 0.." +
                        std::to_string(hot.nav_count - 1) + " (" + std::to_string(hot.nav_count) +
                        " navigable locations)");
  if (!std::isfinite(heading))
    throw DataError("makeAction", name, "heading", "expected a finite angle (radians)");
  if (!std::isfinite(elevation))
    throw DataError("makeAction", name, "elevation", "expected a finite angle (radians)");
}

void Simulator::apply_action(std::size_t env, int index, double heading, double elevation) {
  Hot& hot = hot_[env];
  const std::uint32_t old_ix = hot.ix;
  hot.ix = hot.nav[index].ix;  // move first, using the list computed for the old view
  hot.step += 1;
  double h = heading, e = elevation;
  if (config().discretized) {
    if (h > 0.0) h = kHeadingIncrement;
    if (h < 0.0) h = -kHeadingIncrement;
    if (e > 0.0) e = kElevationIncrement;
    if (e < 0.0) e = -kElevationIncrement;
  }
  set_view(hot, hot.heading + h, hot.elevation + e);
  refresh_navigable(hot);
  sync_state(env, hot.ix != old_ix);
}

void Simulator::makeAction(const std::vector<int>& index, const std::vector<double>& heading,
                           const std::vector<double>& elevation) {
  const std::size_t n = batch_size();
  if (index.size() != n || heading.size() != n || elevation.size() != n)
    throw DataError("makeAction", "", "",
                    "expected " + std::to_string(n) + " indices, headings and elevations (batch "
                    "size), got " + std::to_string(index.size()) + ", " +
                    std::to_string(heading.size()) + ", " + std::to_string(elevation.size()));
  for (std::size_t i = 0; i < n; ++i) check_action(i, index[i], heading[i], elevation[i]);
  for (std::size_t i = 0; i < n; ++i) apply_action(i, index[i], heading[i], elevation[i]);
}

void Simulator::makeAction(std::size_t env, int index, double heading, double elevation) {
  VLN_CHECK(env < batch_size(), "environment " << env << " of " << batch_size());
  check_action(env, index, heading, elevation);
  apply_action(env, index, heading, elevation);
}

}  // namespace vln::sim
