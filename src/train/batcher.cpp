#include "vln/train/batcher.hpp"

#include "vln/core/error.hpp"
#include "vln/core/rng.hpp"

namespace vln::train {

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
    if (state.at("episodes").get<std::size_t>() != n_ ||
        state.at("seed").get<std::uint64_t>() != seed_)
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
