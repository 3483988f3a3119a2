// base64 (RFC 4648, padded) as the feature TSV uses it. The decoder is the first load's inner
// loop (4 GB of text at the official size): whole quads go through four lookup tables (or AVX2,
// 32 characters at a time, where the CPU has it), and only the last quad, which may carry '=',
// and a text with an invalid character take the exact character-by-character path that names
// the offending offset.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace vln::data::base64 {

/// Decoded size of a padded base64 text, or -1 for a length that is not a multiple of 4.
std::ptrdiff_t decoded_size(const char* text, std::size_t n);

/// Extra bytes `out` needs past decoded_size: the fast paths store whole words.
constexpr std::size_t kOutputSlack = 8;

/// Which decoder: the fastest the CPU has (AVX2, else the tables), the tables alone, or the
/// character-by-character one alone (the reference the others are tested against).
enum class Path { fastest, tables, exact };

/// Decode `text` into `out` (capacity >= decoded_size + kOutputSlack). Returns "" or the problem
/// ("invalid base64 character 'x' at offset N", a length not a multiple of 4); every path gives
/// the same bytes and the same problem.
std::string decode(const char* text, std::size_t n, std::uint8_t* out, Path path = Path::fastest);

std::string encode(const void* data, std::size_t bytes);

}  // namespace vln::data::base64
