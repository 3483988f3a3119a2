#include "vln/sim/low_level_env.hpp"

#include "vln/core/error.hpp"
#include "vln/sim/actions.hpp"
#include "vln/sim/teacher.hpp"

namespace vln::sim {

LowLevelEnv::LowLevelEnv(std::shared_ptr<const NavigableCache> cache,
                         const data::FeatureStore* features, std::size_t capacity)
    : cache_(cache), features_(features), sim_(cache, capacity) {}

void LowLevelEnv::reset(const std::vector<const data::Episode*>& episodes) {
  VLN_CHECK(episodes.size() <= sim_.batch_size(),
            episodes.size() << " episodes > capacity " << sim_.batch_size());
  episodes_ = episodes;
  goal_ix_.assign(episodes.size(), 0);
  panorama_features_.assign(episodes.size(), nullptr);
  observations_.assign(episodes.size(), LowLevelObservation{});
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    const auto& ep = *episodes[i];
    VLN_CHECK(!ep.path.empty(), "episode " << ep.instr_id << " has an empty path");
    sim_.newEpisode(i, ep.scan, ep.path.front(), ep.heading, 0.0);
    goal_ix_[i] = static_cast<std::uint32_t>(sim_.graph(i).index_or_throw(ep.path.back()));
    observations_[i].ix = ~0u;  // force the feature look-up
    observe(i);
  }
}

void LowLevelEnv::observe(std::size_t i) {
  const auto& state = sim_.state(i);
  const auto& graph = sim_.graph(i);
  LowLevelObservation& o = observations_[i];
  bool moved = o.ix != sim_.location_index(i);
  o.scan = state.scanId;
  o.viewpoint = state.location.viewpointId;
  o.ix = sim_.location_index(i);
  o.heading = state.heading;
  o.elevation = state.elevation;
  o.view_index = state.viewIndex;
  o.navigable_count = static_cast<int>(state.navigableLocations.size());
  o.teacher_action = static_cast<std::int64_t>(teacher_action(graph, state, goal_ix_[i]).action);
  o.distance_to_goal = graph.distance(o.ix, goal_ix_[i]);
  if (features_) {
    if (moved) panorama_features_[i] = features_->at(o.scan, o.viewpoint);
    o.feature = panorama_features_[i] + static_cast<std::size_t>(o.view_index) * features_->dim();
  }
}

void LowLevelEnv::step(const std::vector<std::int64_t>& actions) {
  VLN_CHECK(actions.size() == episodes_.size(),
            actions.size() << " actions for " << episodes_.size() << " agents");
  for (std::size_t i = 0; i < actions.size(); ++i) {
    std::int64_t a = actions[i];
    if (a < 0 || a > static_cast<std::int64_t>(LowLevelAction::Forward)) continue;
    auto action = static_cast<LowLevelAction>(a);
    if (action == LowLevelAction::Forward && observations_[i].navigable_count <= 1) continue;
    auto tuple = action_tuple(action);
    sim_.makeAction(i, tuple.index, tuple.heading, tuple.elevation);
    observe(i);
  }
}

}  // namespace vln::sim
