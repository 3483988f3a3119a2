// Explicit, seedable randomness. Every component that needs randomness takes an Rng& (or a seed)
// - there is no global generator. Same seed, same machine, same sequence.
#pragma once

#include <cstdint>
#include <random>
#include <vector>

namespace vln {

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}

  /// Uniform integer in [lo, hi] (inclusive).
  std::int64_t uniform_int(std::int64_t lo, std::int64_t hi) {
    return std::uniform_int_distribution<std::int64_t>(lo, hi)(engine_);
  }
  /// Uniform real in [lo, hi).
  double uniform(double lo = 0.0, double hi = 1.0) {
    return std::uniform_real_distribution<double>(lo, hi)(engine_);
  }
  double normal(double mean = 0.0, double stddev = 1.0) {
    return std::normal_distribution<double>(mean, stddev)(engine_);
  }
  bool bernoulli(double p) { return uniform() < p; }
  /// Index drawn with probability proportional to weights (all >= 0, sum > 0).
  std::size_t categorical(const std::vector<double>& weights);
  /// A child generator with an independent stream, derived deterministically.
  Rng fork(std::uint64_t salt) { return Rng(engine_() ^ (salt * 0x9E3779B97F4A7C15ULL)); }

  template <class T>
  void shuffle(std::vector<T>& v) {
    // Fisher-Yates with our own uniform_int so the order is stable across standard libraries.
    for (std::size_t i = v.size(); i > 1; --i) {
      auto j = static_cast<std::size_t>(uniform_int(0, static_cast<std::int64_t>(i) - 1));
      std::swap(v[i - 1], v[j]);
    }
  }
  template <class T>
  const T& pick(const std::vector<T>& v) {
    return v[static_cast<std::size_t>(uniform_int(0, static_cast<std::int64_t>(v.size()) - 1))];
  }

  std::mt19937_64& engine() { return engine_; }

 private:
  std::mt19937_64 engine_;
};

/// Stable 64-bit hash of a string (FNV-1a), for deriving per-item seeds from ids.
std::uint64_t stable_hash(const std::string& text);

}  // namespace vln
