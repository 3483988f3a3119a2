// EnvDrop's panoramic environment (r2r_src/env.py, agent.py, utils.py) over the vln simulator.
#include "vln/sim/panoramic_env.hpp"

#include <algorithm>
#include <cmath>

#include "vln/core/error.hpp"

namespace vln::sim {

namespace {

// Python's math.radians(30): 30 * (pi / 180), the base heading step of EnvDrop.
const double kRadians30 = 30.0 * (geom::kPi / 180.0);

double base_heading(int view_index) {
  return (view_index % geom::kHeadingCount) * kRadians30;
}

std::vector<float> build_point_angle_table() {
  const std::size_t row = kAngleFeatureSize;
  std::vector<float> table(static_cast<std::size_t>(geom::kViewCount) * geom::kViewCount * row);
  for (int base = 0; base < geom::kViewCount; ++base)
    for (int view = 0; view < geom::kViewCount; ++view)
      angle_feature(
          discrete_heading(view) - base_heading(base), discrete_elevation(view),
          table.data() + (static_cast<std::size_t>(base) * geom::kViewCount + view) * row);
  return table;
}

std::shared_ptr<const NavigableCache> navigable_of(
    const std::shared_ptr<const PanoramaCache>& panorama) {
  VLN_CHECK(panorama != nullptr, "null PanoramaCache");
  return panorama->navigable_ptr();
}

}  // namespace

void angle_feature(double heading, double elevation, float* out) {
  const float block[4] = {
      static_cast<float>(std::sin(heading)), static_cast<float>(std::cos(heading)),
      static_cast<float>(std::sin(elevation)), static_cast<float>(std::cos(elevation))};
  for (int k = 0; k < kAngleFeatureSize; ++k) out[k] = block[k % 4];
}

AngleFeature angle_feature(double heading, double elevation) {
  AngleFeature out;
  angle_feature(heading, elevation, out.data());
  return out;
}

const float* point_angle_features(int view_index) {
  VLN_CHECK(view_index >= 0 && view_index < geom::kViewCount, "view index " << view_index);
  static const std::vector<float> table = build_point_angle_table();
  return table.data() + static_cast<std::size_t>(view_index) * geom::kViewCount * kAngleFeatureSize;
}

std::uint32_t start_episode(Simulator& sim, std::size_t i, const data::Episode& ep) {
  sim.newEpisode(i, ep.scan, ep.path.front(), ep.heading, 0.0);
  const graph::ScanGraph& g = sim.graph(i);
  const auto goal = static_cast<std::uint32_t>(g.index_or_throw(ep.path.back()));
  if (!g.next_hop(sim.location_index(i), goal))
    throw DataError(g.source().empty() ? g.scan_id() : g.source(), "episode " + ep.instr_id, "path",
                    "goal " + ep.path.back() + " is unreachable from " + ep.path.front());
  return goal;
}

DataError unreachable_next_hop(const graph::ScanGraph& g, std::uint32_t here, std::uint32_t next,
                               std::uint32_t goal) {
  return DataError(
      g.source().empty() ? g.scan_id() : g.source(), "scan " + g.scan_id(), "unobstructed",
      "the shortest path to " + g.id(goal) + " goes from " + g.id(here) + " to " + g.id(next) +
          ", which the simulator cannot move to (an asymmetric unobstructed pair)");
}

// ---- PanoramicEnv ----------------------------------------------------------------------------

PanoramicEnv::PanoramicEnv(std::shared_ptr<const PanoramaCache> panorama,
                           const data::FeatureStore* features, std::size_t capacity)
    : panorama_(std::move(panorama)), features_(features), sim_(navigable_of(panorama_), capacity) {
  VLN_CHECK(panorama_->navigable().config().discretized,
            "the panoramic environment needs a discretized simulator");
}

void PanoramicEnv::reset(const std::vector<const data::Episode*>& episodes) {
  VLN_CHECK(episodes.size() <= sim_.batch_size(),
            episodes.size() << " episodes > capacity " << sim_.batch_size());
  states_.assign(episodes.size(), PanoramicState{});
  observations_.assign(episodes.size(), PanoramicObservation{});
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    VLN_CHECK(episodes[i] != nullptr && !episodes[i]->path.empty(), "episode without a path");
    states_[i].episode = episodes[i];
    start(i);
  }
}

void PanoramicEnv::start(std::size_t i) {
  PanoramicState& s = states_[i];
  const data::Episode& ep = *s.episode;
  s.goal_ix = start_episode(sim_, i, ep);
  s.ix = sim_.location_index(i);
  s.view_index = sim_.view_index(i);
  const SimState& state = sim_.state(i);
  s.trajectory = {PathEntry{s.ix, state.heading, state.elevation}};
  s.ended = false;
  observe(i);
}

void PanoramicEnv::observe(std::size_t i) {
  const PanoramicState& s = states_[i];
  const SimState& state = sim_.state(i);
  const graph::ScanGraph& g = sim_.graph(i);
  PanoramicObservation& o = observations_[i];
  o.scan = state.scanId;
  o.viewpoint = state.location.viewpointId;
  o.ix = s.ix;
  o.heading = state.heading;
  o.elevation = state.elevation;
  o.view_index = s.view_index;
  o.features = features_ ? features_->at(o.scan, o.viewpoint) : nullptr;
  panorama_->candidates(o.scan, o.ix, o.view_index, o.candidates);
  o.distance_to_goal = g.distance(o.ix, s.goal_ix);
  o.teacher = static_cast<int>(o.candidates.size());  // STOP at the goal
  if (o.ix == s.goal_ix) return;
  const std::uint32_t next = *g.next_hop(o.ix, s.goal_ix);  // reachable: checked in start()
  const auto it = std::find_if(o.candidates.begin(), o.candidates.end(),
                               [next](const PanoramaCandidate& c) { return c.ix == next; });
  if (it == o.candidates.end()) throw unreachable_next_hop(g, o.ix, next, s.goal_ix);
  o.teacher = static_cast<int>(it - o.candidates.begin());
}

void PanoramicEnv::execute(std::size_t i, const PanoramaCandidate& target) {
  PanoramicState& s = states_[i];
  for (const ActionTuple& a : envdrop_actions(s.view_index, target.pointId, target.idx)) {
    if (a.index != 0) {  // the move: make_equiv_action asserts the target is at idx
      const NavigableSpan nav = sim_.navigable(i);
      VLN_CHECK(static_cast<std::size_t>(a.index) < nav.size() && nav[a.index].ix == target.ix,
                "candidate " << target.viewpointId << " is not navigable index " << a.index
                             << " of view " << sim_.view_index(i));
    }
    sim_.makeAction(i, a.index, a.heading, a.elevation);
    const SimState& state = sim_.state(i);
    s.trajectory.push_back({sim_.location_index(i), state.heading, state.elevation});
  }
  s.ix = sim_.location_index(i);
  s.view_index = sim_.view_index(i);
}

void PanoramicEnv::step(const std::vector<int>& choices) {
  VLN_CHECK(choices.size() == states_.size(),
            choices.size() << " choices for " << states_.size() << " agents");
  for (std::size_t i = 0; i < choices.size(); ++i) {
    const int choice = choices[i];
    if (choice == -1) continue;
    const auto& candidates = observations_[i].candidates;
    VLN_CHECK(!states_[i].ended, "agent " << i << " has ended but got choice " << choice);
    VLN_CHECK(choice >= 0 && choice <= static_cast<int>(candidates.size()),
              "choice " << choice << " for agent " << i << " with " << candidates.size()
                        << " candidates");
    if (choice == static_cast<int>(candidates.size())) {
      states_[i].ended = true;  // STOP: EnvDrop records nothing
      continue;
    }
    execute(i, candidates[static_cast<std::size_t>(choice)]);
    observe(i);
  }
}

std::vector<int> PanoramicEnv::teacher_choices() const {
  std::vector<int> out(states_.size(), -1);
  for (std::size_t i = 0; i < out.size(); ++i)
    if (!states_[i].ended) out[i] = observations_[i].teacher;
  return out;
}

void PanoramicEnv::candidate_features(std::size_t i, float* out, bool with_stop) const {
  const PanoramicObservation& o = observations_.at(i);
  const std::size_t dim = static_cast<std::size_t>(feature_dim());
  for (const PanoramaCandidate& c : o.candidates) {
    if (o.features) std::copy_n(o.features + static_cast<std::size_t>(c.pointId) * dim, dim, out);
    angle_feature(c.heading, c.elevation, out + dim);
    out += dim + kAngleFeatureSize;
  }
  if (with_stop) std::fill_n(out, dim + kAngleFeatureSize, 0.0f);
}

void PanoramicEnv::view_features(std::size_t i, float* out) const {
  const PanoramicObservation& o = observations_.at(i);
  const std::size_t dim = static_cast<std::size_t>(feature_dim());
  const float* angles = point_angle_features(o.view_index);
  for (int v = 0; v < geom::kViewCount; ++v) {
    if (o.features) std::copy_n(o.features + static_cast<std::size_t>(v) * dim, dim, out);
    std::copy_n(angles + static_cast<std::size_t>(v) * kAngleFeatureSize, kAngleFeatureSize,
                out + dim);
    out += dim + kAngleFeatureSize;
  }
}

std::vector<data::TrajectoryPoint> PanoramicEnv::trajectory(std::size_t i) const {
  const graph::ScanGraph& g = sim_.graph(i);
  std::vector<data::TrajectoryPoint> out;
  out.reserve(states_.at(i).trajectory.size());
  for (const PathEntry& e : states_[i].trajectory)
    out.push_back({g.id(e.ix), e.heading, e.elevation});
  return out;
}

void PanoramicEnv::set_state(std::size_t i, const PanoramicState& state) {
  VLN_CHECK(i < states_.size(), "agent " << i << " of " << states_.size());
  VLN_CHECK(state.episode != nullptr && !state.trajectory.empty(), "state without an episode");
  const graph::ScanGraph& g = panorama_->navigable().graphs().scan(state.episode->scan);
  VLN_CHECK(state.ix < g.size(), "viewpoint index " << state.ix);
  sim_.newEpisode(i, state.episode->scan, g.id(state.ix), discrete_heading(state.view_index),
                  discrete_elevation(state.view_index));
  VLN_CHECK(sim_.view_index(i) == state.view_index, "view " << state.view_index);
  states_[i] = state;
  observe(i);
}

}  // namespace vln::sim
