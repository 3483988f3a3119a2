#include "vln/train/env.hpp"

#include "vln/core/error.hpp"
#include "vln/core/rng.hpp"
#include "vln/sim/actions.hpp"
#include "vln/sim/teacher.hpp"

namespace vln::train {

EnvBatch::EnvBatch(std::shared_ptr<const sim::NavigableCache> cache,
                   const data::FeatureStore* features, std::size_t capacity)
    : cache_(cache), features_(features), sim_(cache, capacity) {}

void EnvBatch::reset(const std::vector<const data::Episode*>& episodes) {
  VLN_CHECK(episodes.size() <= sim_.batch_size(),
            episodes.size() << " episodes > capacity " << sim_.batch_size());
  episodes_ = episodes;
  goal_ix_.assign(episodes.size(), 0);
  panorama_features_.assign(episodes.size(), nullptr);
  observations_.assign(episodes.size(), Observation{});
  for (std::size_t i = 0; i < episodes.size(); ++i) {
    const auto& ep = *episodes[i];
    VLN_CHECK(!ep.path.empty(), "episode " << ep.instr_id << " has an empty path");
    sim_.newEpisode(i, ep.scan, ep.path.front(), ep.heading, 0.0);
    goal_ix_[i] = static_cast<std::uint32_t>(sim_.graph(i).index_or_throw(ep.path.back()));
    observations_[i].ix = ~0u;  // force the feature look-up
    observe(i);
  }
}

void EnvBatch::observe(std::size_t i) {
  const auto& state = sim_.state(i);
  const auto& graph = sim_.graph(i);
  Observation& o = observations_[i];
  bool moved = o.ix != sim_.location_index(i);
  o.scan = state.scanId;
  o.viewpoint = state.location.viewpointId;
  o.ix = sim_.location_index(i);
  o.heading = state.heading;
  o.elevation = state.elevation;
  o.view_index = state.viewIndex;
  o.navigable_count = static_cast<int>(state.navigableLocations.size());
  o.teacher_action =
      static_cast<std::int64_t>(sim::teacher_action(graph, state, goal_ix_[i]).action);
  o.distance_to_goal = graph.distance(o.ix, goal_ix_[i]);
  if (features_) {
    if (moved) panorama_features_[i] = features_->at(o.scan, o.viewpoint);
    o.feature = panorama_features_[i] + static_cast<std::size_t>(o.view_index) * features_->dim();
  }
}

void EnvBatch::step(const std::vector<std::int64_t>& actions) {
  VLN_CHECK(actions.size() == episodes_.size(),
            actions.size() << " actions for " << episodes_.size() << " agents");
  for (std::size_t i = 0; i < actions.size(); ++i) {
    std::int64_t a = actions[i];
    if (a < 0 || a > static_cast<std::int64_t>(sim::LowLevelAction::Forward)) continue;
    auto action = static_cast<sim::LowLevelAction>(a);
    if (action == sim::LowLevelAction::Forward && observations_[i].navigable_count <= 1) continue;
    auto tuple = sim::action_tuple(action);
    sim_.makeAction(i, tuple.index, tuple.heading, tuple.elevation);
    observe(i);
  }
}

// ---- EpisodeBatcher -----------------------------------------------------------------------
EpisodeBatcher::EpisodeBatcher(std::size_t n, std::uint64_t seed) : n_(n), seed_(seed) {
  VLN_CHECK(n > 0, "no episodes to batch");
  shuffle_epoch();
}

void EpisodeBatcher::shuffle_epoch() {
  order_.resize(n_);
  for (std::size_t i = 0; i < n_; ++i) order_[i] = i;
  Rng rng(seed_ * 0x9E3779B97F4A7C15ULL + epoch_ * 0xBF58476D1CE4E5B9ULL + 10);
  rng.shuffle(order_);
}

std::vector<std::size_t> EpisodeBatcher::next(std::size_t batch_size) {
  std::vector<std::size_t> batch;
  batch.reserve(batch_size);
  while (batch.size() < batch_size) {
    if (cursor_ == n_) {
      ++epoch_;
      cursor_ = 0;
      shuffle_epoch();
    }
    batch.push_back(order_[cursor_++]);
  }
  return batch;
}

nlohmann::json EpisodeBatcher::state() const {
  return {{"episodes", n_}, {"seed", seed_}, {"epoch", epoch_}, {"cursor", cursor_}};
}

void EpisodeBatcher::restore(const nlohmann::json& state) {
  try {
    if (state.at("episodes").get<std::size_t>() != n_ || state.at("seed").get<std::uint64_t>() != seed_)
      throw DataError("checkpoint", "batcher", "episodes",
                      "the checkpoint was trained on a different number of episodes or seed");
    epoch_ = state.at("epoch");
    cursor_ = state.at("cursor");
  } catch (const nlohmann::json::exception& e) {
    throw DataError("checkpoint", "batcher", "", std::string("malformed state: ") + e.what());
  }
  VLN_CHECK(cursor_ <= n_, "cursor " << cursor_);
  shuffle_epoch();
}

}  // namespace vln::train
