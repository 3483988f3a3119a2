// The trainer's episode order: deterministic, resumable batches of training episodes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

namespace vln::train {

/// Deterministic episode order: each epoch is a fresh permutation of [0, n) derived from (seed,
/// epoch); a batch that runs past the end continues in the next epoch (as the reference's
/// wrap-around with reshuffle). The state is (epoch, cursor), so resuming is exact.
class EpisodeBatcher {
 public:
  EpisodeBatcher(std::size_t n, std::uint64_t seed);
  std::vector<std::size_t> next(std::size_t batch_size);
  nlohmann::json state() const;
  void restore(const nlohmann::json& state);  ///< throws DataError("checkpoint", ...) if bad

 private:
  void shuffle_epoch();
  std::size_t n_;
  std::uint64_t seed_;
  std::uint64_t epoch_ = 0;
  std::size_t cursor_ = 0;
  std::vector<std::size_t> order_;
};

}  // namespace vln::train
