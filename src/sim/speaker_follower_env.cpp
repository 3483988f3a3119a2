// Speaker-Follower's panoramic environment (tasks/R2R/env.py) over the vln simulator.
#include "vln/sim/speaker_follower_env.hpp"

#include <algorithm>
#include <cmath>

#include "vln/core/error.hpp"

namespace vln::sim {

namespace {

constexpr int kBlock = kSfLocEmbeddingSize / 4;

}  // namespace

void sf_loc_embedding(double heading, double elevation, float* out) {
  const float values[4] = {
      static_cast<float>(std::sin(heading)), static_cast<float>(std::cos(heading)),
      static_cast<float>(std::sin(elevation)), static_cast<float>(std::cos(elevation))};
  for (int b = 0; b < 4; ++b) std::fill_n(out + b * kBlock, kBlock, values[b]);
}

void sf_view_loc_embedding(int view, int agent_view, float* out) {
  VLN_CHECK(
      view >= 0 && view < geom::kViewCount && agent_view >= 0 && agent_view < geom::kViewCount,
      "view " << view << " agent view " << agent_view);
  const int steps =
      ((view - agent_view) % geom::kHeadingCount + geom::kHeadingCount) % geom::kHeadingCount;
  const int row = view / geom::kHeadingCount;
  sf_loc_embedding(steps * geom::kViewStep, (row - 1) * geom::kViewStep, out);
}

SpeakerFollowerEnv::SpeakerFollowerEnv(std::shared_ptr<const NavigableCache> cache,
                                       const data::FeatureStore* features, std::size_t capacity)
    : cache_(cache), features_(features), sim_(std::move(cache), capacity) {
  VLN_CHECK(cache_ && cache_->config().discretized,
            "the Speaker-Follower environment needs a discretized simulator");
}

void SpeakerFollowerEnv::reset(const std::vector<const data::Episode*>& episodes) {
  VLN_CHECK(episodes.size() <= sim_.batch_size(),
            episodes.size() << " episodes > capacity " << sim_.batch_size());
  states_.assign(episodes.size(), State{});
  observations_.assign(episodes.size(), SfObservation{});
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    VLN_CHECK(episodes[i] != nullptr && !episodes[i]->path.empty(), "episode without a path");
    states_[i].episode = episodes[i];
    start(i);
  }
}

void SpeakerFollowerEnv::start(std::size_t i) {
  State& s = states_[i];
  const data::Episode& ep = *s.episode;
  s.goal_ix = start_episode(sim_, i, ep);
  const std::uint32_t ix = sim_.location_index(i);
  const SimState& state = sim_.state(i);
  s.trajectory = {PathEntry{ix, state.heading, state.elevation}};
  s.ended = false;
  observe(i);
}

void SpeakerFollowerEnv::observe(std::size_t i) {
  State& s = states_[i];
  const SimState& state = sim_.state(i);
  const graph::ScanGraph& g = sim_.graph(i);
  SfObservation& o = observations_[i];
  o.scan = state.scanId;
  o.viewpoint = state.location.viewpointId;
  o.ix = sim_.location_index(i);
  o.heading = state.heading;
  o.elevation = state.elevation;
  o.view_index = sim_.view_index(i);
  o.features = features_ ? features_->at(o.scan, o.viewpoint) : nullptr;
  states_[i].ix = o.ix;
  states_[i].view_index = o.view_index;
  o.candidates = speaker_follower_panorama(cache_->scan(o.scan), o.ix, o.view_index);
  o.distance_to_goal = g.distance(o.ix, s.goal_ix);
  o.teacher = kSfStop;
  if (o.ix == s.goal_ix) return;
  const std::uint32_t next = *g.next_hop(o.ix, s.goal_ix);  // reachable: checked in start()
  const auto it = std::find_if(o.candidates.begin(), o.candidates.end(),
                               [next](const SfCandidate& c) { return c.ix == next; });
  if (it == o.candidates.end()) throw unreachable_next_hop(g, o.ix, next, s.goal_ix);
  o.teacher = 1 + static_cast<int>(it - o.candidates.begin());
}

void SpeakerFollowerEnv::execute(std::size_t i, const SfCandidate& target) {
  State& s = states_[i];
  // idx 1 is a placeholder: SF looks the target up by id once it faces the view.
  for (ActionTuple a : speaker_follower_actions(sim_.view_index(i), target.absViewIndex, 1)) {
    if (a.index != 0) {
      const NavigableSpan nav = sim_.navigable(i);
      const auto it = std::find_if(nav.begin() + 1, nav.end(), [&target](const NavigableEntry& e) {
        return e.ix == target.ix;
      });
      VLN_CHECK(it != nav.end(), "candidate " << target.viewpointId
                                              << " is not navigable from view "
                                              << sim_.view_index(i));
      a.index = static_cast<int>(it - nav.begin());
    }
    sim_.makeAction(i, a.index, a.heading, a.elevation);
    const SimState& state = sim_.state(i);
    s.trajectory.push_back({sim_.location_index(i), state.heading, state.elevation});
  }
}

void SpeakerFollowerEnv::step(const std::vector<int>& actions) {
  VLN_CHECK(actions.size() == states_.size(),
            actions.size() << " actions for " << states_.size() << " agents");
  for (std::size_t i = 0; i < actions.size(); ++i) step(i, actions[i]);
}

void SpeakerFollowerEnv::step(std::size_t i, int action) {
  VLN_CHECK(i < states_.size(), "agent " << i << " of " << states_.size());
  if (action == -1) return;
  const SfObservation& o = observations_[i];
  VLN_CHECK(!states_[i].ended, "agent " << i << " has ended but got action " << action);
  VLN_CHECK(action >= 0 && action < o.action_count(), "action " << action << " for agent " << i
                                                                << " with " << o.action_count()
                                                                << " actions");
  if (action == kSfStop) {
    states_[i].ended = true;
    return;
  }
  execute(i, o.candidates[static_cast<std::size_t>(action - 1)]);
  observe(i);
}

std::vector<int> SpeakerFollowerEnv::teacher_actions() const {
  std::vector<int> out(states_.size(), -1);
  for (std::size_t i = 0; i < out.size(); ++i)
    if (!states_[i].ended) out[i] = observations_[i].teacher;
  return out;
}

void SpeakerFollowerEnv::panorama_features(std::size_t i, float* out) const {
  const SfObservation& o = observations_.at(i);
  const std::size_t dim = static_cast<std::size_t>(feature_dim());
  for (int v = 0; v < geom::kViewCount; ++v) {
    if (o.features) std::copy_n(o.features + static_cast<std::size_t>(v) * dim, dim, out);
    sf_view_loc_embedding(v, o.view_index, out + dim);
    out += dim + kSfLocEmbeddingSize;
  }
}

void SpeakerFollowerEnv::action_embeddings(std::size_t i, float* out) const {
  const SfObservation& o = observations_.at(i);
  const std::size_t dim = static_cast<std::size_t>(feature_dim());
  std::fill_n(out, dim + kSfLocEmbeddingSize, 0.0f);  // STOP
  out += dim + kSfLocEmbeddingSize;
  for (const SfCandidate& c : o.candidates) {
    if (o.features)
      std::copy_n(o.features + static_cast<std::size_t>(c.absViewIndex) * dim, dim, out);
    sf_loc_embedding(c.rel_heading, c.rel_elevation, out + dim);
    out += dim + kSfLocEmbeddingSize;
  }
}

std::vector<data::TrajectoryPoint> SpeakerFollowerEnv::trajectory(std::size_t i) const {
  return trajectory(states_.at(i));
}

std::vector<data::TrajectoryPoint> SpeakerFollowerEnv::trajectory(const SfAgentState& state) const {
  VLN_CHECK(state.episode != nullptr, "state without an episode");
  const graph::ScanGraph& g = cache_->scan(state.episode->scan).graph();
  std::vector<data::TrajectoryPoint> out;
  out.reserve(state.trajectory.size());
  for (const PathEntry& e : state.trajectory) out.push_back({g.id(e.ix), e.heading, e.elevation});
  return out;
}

void SpeakerFollowerEnv::set_state(std::size_t i, const SfAgentState& state) {
  VLN_CHECK(i < states_.size(), "agent " << i << " of " << states_.size());
  VLN_CHECK(state.episode != nullptr && !state.trajectory.empty(), "state without an episode");
  const graph::ScanGraph& g = cache_->scan(state.episode->scan).graph();
  VLN_CHECK(state.ix < g.size(), "viewpoint index " << state.ix);
  sim_.newEpisode(i, state.episode->scan, g.id(state.ix), discrete_heading(state.view_index),
                  discrete_elevation(state.view_index));
  VLN_CHECK(sim_.view_index(i) == state.view_index, "view " << state.view_index);
  states_[i] = state;
  observe(i);
}

}  // namespace vln::sim
