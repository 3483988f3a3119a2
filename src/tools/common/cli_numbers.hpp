// Numbers on the command line that CLI11 would take silently wrong: it reads unsigned options with
// strtoull, which wraps "-1" to 2^64-1 and saturates 2^64 without a word. Such options are read
// as text and converted strictly here.
#pragma once

#include <charconv>
#include <cstdint>
#include <limits>
#include <string>

#include "vln/core/error.hpp"

namespace vln::tools {

/// A decimal 0..2^64-1, or a DataError naming the option and what was given.
inline std::uint64_t parse_u64(const std::string& text, const std::string& option) {
  std::uint64_t value = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || ptr != end)
    throw DataError(option, "", option.substr(option.find_first_not_of('-')),
                    "expected a decimal integer 0.." +
                        std::to_string(std::numeric_limits<std::uint64_t>::max()) + ", got '" +
                        text + "'");
  return value;
}

}  // namespace vln::tools
