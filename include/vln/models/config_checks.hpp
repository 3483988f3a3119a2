// The checks every network configuration makes of its recipe values: a DataError naming the
// recipe key, the way every bad recipe value is reported.
#pragma once

#include <string>

#include "vln/core/error.hpp"

namespace vln::models {

/// DataError("recipe", "", key, ...) unless value > 0.
inline void require_positive(int value, const char* key) {
  if (value <= 0) throw DataError("recipe", "", key, "expected > 0, got " + std::to_string(value));
}

/// DataError("recipe", "", key, ...) unless 0 <= p < 1 (a dropout probability).
inline void require_probability(double p, const char* key) {
  if (!(p >= 0.0 && p < 1.0))
    throw DataError("recipe", "", key,
                    "expected a probability in [0, 1), got " + std::to_string(p));
}

}  // namespace vln::models
