#include "base64.hpp"

#include <array>
#include <cstring>
#include <sstream>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define VLN_BASE64_AVX2 1
#endif

namespace vln::data::base64 {

namespace {

constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

const std::array<std::int8_t, 256>& value_table() {
  static const std::array<std::int8_t, 256> table = [] {
    std::array<std::int8_t, 256> t{};
    t.fill(-1);
    for (int i = 0; i < 64; ++i)
      t[static_cast<unsigned char>(kAlphabet[i])] = static_cast<std::int8_t>(i);
    return t;
  }();
  return table;
}

std::string invalid_character(unsigned char c, std::size_t offset) {
  std::ostringstream msg;
  msg << "invalid base64 character ";
  if (c >= 0x20 && c < 0x7f)
    msg << "'" << static_cast<char>(c) << "'";
  else
    msg << "0x" << std::hex << static_cast<int>(c) << std::dec;
  msg << " at offset " << offset;
  return msg.str();
}

/// Character by character; `base` is the offset of `text` in the whole text (for messages). Only
/// the last quad of `text` may pad with '='.
std::string decode_quads_exact(const char* text, std::size_t n, std::uint8_t* out,
                               std::size_t base) {
  const auto& table = value_table();
  std::size_t o = 0;
  for (std::size_t i = 0; i < n; i += 4) {
    int v[4];
    int pad = 0;
    for (int k = 0; k < 4; ++k) {
      const std::size_t at = i + static_cast<std::size_t>(k);
      const auto c = static_cast<unsigned char>(text[at]);
      if (c == '=' && i + 4 == n && k >= 2) {
        v[k] = 0;
        ++pad;
        continue;
      }
      if (pad > 0 || table[c] < 0) return invalid_character(c, base + at);
      v[k] = table[c];
    }
    const std::uint32_t triple =
        (static_cast<std::uint32_t>(v[0]) << 18) | (static_cast<std::uint32_t>(v[1]) << 12) |
        (static_cast<std::uint32_t>(v[2]) << 6) | static_cast<std::uint32_t>(v[3]);
    out[o++] = static_cast<std::uint8_t>(triple >> 16);
    if (pad < 2) out[o++] = static_cast<std::uint8_t>(triple >> 8);
    if (pad < 1) out[o++] = static_cast<std::uint8_t>(triple);
  }
  return "";
}

// Four tables, one per position in a quad, holding that character's bits already in their
// place in the little-endian word of the three output bytes; an invalid character sets bit 24.
constexpr std::uint32_t kInvalid = 0x01ffffff;

struct QuadTables {
  std::array<std::uint32_t, 256> at[4];
};

const QuadTables& quad_tables() {
  static const QuadTables tables = [] {
    QuadTables t;
    for (auto& table : t.at) table.fill(kInvalid);
    for (std::uint32_t v = 0; v < 64; ++v) {
      const auto c = static_cast<unsigned char>(kAlphabet[v]);
      t.at[0][c] = v << 2;
      t.at[1][c] = (v >> 4) | ((v & 0x0f) << 12);
      t.at[2][c] = ((v >> 2) << 8) | ((v & 0x03) << 22);
      t.at[3][c] = v << 16;
    }
    return t;
  }();
  return tables;
}

bool host_is_little_endian() {
  const std::uint32_t probe = 1;
  unsigned char first;
  std::memcpy(&first, &probe, 1);
  return first == 1;
}

/// Whole quads of text[0, n) with the tables; false at the first invalid character.
bool decode_quads_tables(const char* text, std::size_t n, std::uint8_t* out) {
  const QuadTables& t = quad_tables();
  const auto* s = reinterpret_cast<const unsigned char*>(text);
  for (std::size_t i = 0; i < n; i += 4, out += 3) {
    const std::uint32_t word =
        t.at[0][s[i]] | t.at[1][s[i + 1]] | t.at[2][s[i + 2]] | t.at[3][s[i + 3]];
    if (word >= 0x01000000) return false;
    std::memcpy(out, &word, 4);  // the fourth byte is overwritten next (kOutputSlack)
  }
  return true;
}

#ifdef VLN_BASE64_AVX2
/// 32 characters -> 24 bytes at a time, as long as 32 remain in text[0, n). Returns the number
/// of characters decoded (a multiple of 32); stops before a block holding an invalid character.
/// Validation and translation are nibble lookups (pshufb), the packing two multiply-adds and a
/// shuffle: the method of Mula and Lemire, "Faster Base64 Encoding and Decoding Using AVX2
/// Instructions" (2018).
__attribute__((target("avx2"))) std::size_t decode_blocks_avx2(const char* text, std::size_t n,
                                                               std::uint8_t* out) {
  // A character is invalid when the classes its low nibble rules out include its high nibble's
  // class. Classes: 0x01 high 2, 0x02 high 3, 0x04 high 4 or 6, 0x08 high 5 or 7, 0x10 the rest.
  const __m256i invalid_for_low =
      _mm256_setr_epi8(0x15, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x13, 0x1a, 0x1b,
                       0x1b, 0x1b, 0x1a, 0x15, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x11,
                       0x13, 0x1a, 0x1b, 0x1b, 0x1b, 0x1a);
  const __m256i class_of_high =
      _mm256_setr_epi8(0x10, 0x10, 0x01, 0x02, 0x04, 0x08, 0x04, 0x08, 0x10, 0x10, 0x10, 0x10, 0x10,
                       0x10, 0x10, 0x10, 0x10, 0x10, 0x01, 0x02, 0x04, 0x08, 0x04, 0x08, 0x10, 0x10,
                       0x10, 0x10, 0x10, 0x10, 0x10, 0x10);
  // What to add to a valid character to get its value, by high nibble ('/' uses index 1).
  const __m256i offset_by_high =
      _mm256_setr_epi8(0, 16, 19, 4, -65, -65, -71, -71, 0, 0, 0, 0, 0, 0, 0, 0, 0, 16, 19, 4, -65,
                       -65, -71, -71, 0, 0, 0, 0, 0, 0, 0, 0);
  const __m256i low_nibble = _mm256_set1_epi8(0x0f);
  const __m256i slash = _mm256_set1_epi8('/');
  const __m256i pair_weights = _mm256_set1_epi32(0x01400140);  // (a << 6) | b per byte pair
  const __m256i quad_weights = _mm256_set1_epi32(0x00011000);  // (ab << 12) | cd per pair pair
  const __m256i three_of_four =
      _mm256_setr_epi8(2, 1, 0, 6, 5, 4, 10, 9, 8, 14, 13, 12, -1, -1, -1, -1, 2, 1, 0, 6, 5, 4, 10,
                       9, 8, 14, 13, 12, -1, -1, -1, -1);
  const __m256i lanes_together = _mm256_setr_epi32(0, 1, 2, 4, 5, 6, 3, 7);
  std::size_t i = 0;
  for (; i + 32 <= n; i += 32, out += 24) {
    const __m256i in = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(text + i));
    const __m256i high = _mm256_and_si256(_mm256_srli_epi32(in, 4), low_nibble);
    const __m256i low = _mm256_and_si256(in, low_nibble);
    const __m256i bad = _mm256_and_si256(_mm256_shuffle_epi8(invalid_for_low, low),
                                         _mm256_shuffle_epi8(class_of_high, high));
    if (!_mm256_testz_si256(bad, bad)) break;
    const __m256i index = _mm256_add_epi8(high, _mm256_cmpeq_epi8(in, slash));
    const __m256i values = _mm256_add_epi8(in, _mm256_shuffle_epi8(offset_by_high, index));
    const __m256i pairs = _mm256_maddubs_epi16(values, pair_weights);
    const __m256i words = _mm256_madd_epi16(pairs, quad_weights);
    const __m256i packed =
        _mm256_permutevar8x32_epi32(_mm256_shuffle_epi8(words, three_of_four), lanes_together);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out), packed);  // 24 of 32 bytes are output
  }
  return i;
}

bool cpu_has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}
#endif

}  // namespace

std::ptrdiff_t decoded_size(const char* text, std::size_t n) {
  if (n % 4 != 0) return -1;
  if (n == 0) return 0;
  const std::size_t pad = (text[n - 1] == '=') + (n >= 2 && text[n - 2] == '=');
  return static_cast<std::ptrdiff_t>(n / 4 * 3 - pad);
}

std::string decode(const char* text, std::size_t n, std::uint8_t* out, Path path) {
  if (n % 4 != 0) return "base64 length " + std::to_string(n) + " is not a multiple of 4";
  if (n == 0 || path == Path::exact || !host_is_little_endian())
    return decode_quads_exact(text, n, out, 0);
  const std::size_t body = n - 4;  // the last quad may pad: the exact path decodes it
  std::size_t done = 0;
#ifdef VLN_BASE64_AVX2
  if (path == Path::fastest && cpu_has_avx2()) done = decode_blocks_avx2(text, body, out);
#endif
  // An invalid character: the exact path finds it again and names its offset.
  if (!decode_quads_tables(text + done, body - done, out + done / 4 * 3))
    return decode_quads_exact(text, n, out, 0);
  return decode_quads_exact(text + body, 4, out + body / 4 * 3, body);
}

std::string encode(const void* data, std::size_t bytes) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::string out;
  out.reserve((bytes + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 3 <= bytes; i += 3) {
    std::uint32_t t = (static_cast<std::uint32_t>(p[i]) << 16) |
                      (static_cast<std::uint32_t>(p[i + 1]) << 8) | p[i + 2];
    out += kAlphabet[(t >> 18) & 63];
    out += kAlphabet[(t >> 12) & 63];
    out += kAlphabet[(t >> 6) & 63];
    out += kAlphabet[t & 63];
  }
  std::size_t rest = bytes - i;
  if (rest > 0) {
    std::uint32_t t = static_cast<std::uint32_t>(p[i]) << 16;
    if (rest == 2) t |= static_cast<std::uint32_t>(p[i + 1]) << 8;
    out += kAlphabet[(t >> 18) & 63];
    out += kAlphabet[(t >> 12) & 63];
    out += rest == 2 ? kAlphabet[(t >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

}  // namespace vln::data::base64
