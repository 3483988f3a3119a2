// base64 of the feature TSV: the fast decoders (AVX2 blocks, the quad tables) give the bytes and
// the error messages of the character-by-character one, for every length and every bad byte.
#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "../../src/data/base64.hpp"

namespace b64 = vln::data::base64;

namespace {

constexpr b64::Path kPaths[] = {b64::Path::fastest, b64::Path::tables, b64::Path::exact};

struct Decoded {
  std::vector<std::uint8_t> bytes;
  std::string problem;
};

Decoded decode(const std::string& text, b64::Path path) {
  Decoded d;
  const std::ptrdiff_t n = b64::decoded_size(text.data(), text.size());
  d.bytes.assign(static_cast<std::size_t>(std::max<std::ptrdiff_t>(n, 0)) + b64::kOutputSlack,
                 0xAB);
  d.problem = b64::decode(text.data(), text.size(), d.bytes.data(), path);
  d.bytes.resize(static_cast<std::size_t>(std::max<std::ptrdiff_t>(n, 0)));
  return d;
}

std::vector<std::uint8_t> random_bytes(std::size_t n, std::mt19937& rng) {
  std::vector<std::uint8_t> v(n);
  for (auto& b : v) b = static_cast<std::uint8_t>(rng());
  return v;
}

bool is_alphabet(int c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '+' ||
         c == '/';
}

}  // namespace

TEST(Base64, KnownVectors) {
  EXPECT_EQ(b64::encode("foobar", 6), "Zm9vYmFy");
  for (b64::Path path : kPaths) {
    const Decoded d = decode("Zm9vYmE=", path);
    EXPECT_EQ(d.problem, "");
    EXPECT_EQ(std::string(d.bytes.begin(), d.bytes.end()), "fooba");
    EXPECT_EQ(decode("Zm9", path).problem, "base64 length 3 is not a multiple of 4");
  }
}

TEST(Base64, EveryPathRoundTripsEveryLength) {
  std::mt19937 rng(7);
  // Up to 300 bytes: zero to a dozen AVX2 blocks of 32 characters, every tail and padding.
  for (std::size_t n = 0; n <= 300; ++n) {
    const std::vector<std::uint8_t> bytes = random_bytes(n, rng);
    const std::string text = b64::encode(bytes.data(), bytes.size());
    ASSERT_EQ(b64::decoded_size(text.data(), text.size()), static_cast<std::ptrdiff_t>(n));
    for (b64::Path path : kPaths) {
      const Decoded d = decode(text, path);
      ASSERT_EQ(d.problem, "") << "n=" << n;
      ASSERT_EQ(d.bytes, bytes) << "n=" << n << " path " << static_cast<int>(path);
    }
  }
}

TEST(Base64, EveryBadByteAnywhereGivesTheExactPathsMessage) {
  std::mt19937 rng(11);
  const std::vector<std::uint8_t> bytes = random_bytes(120, rng);  // 160 characters, no padding
  const std::string good = b64::encode(bytes.data(), bytes.size());
  ASSERT_EQ(good.size(), 160u);
  int checked = 0;
  for (std::size_t at = 0; at < good.size(); ++at) {
    for (int c = 0; c < 256; ++c) {
      if (is_alphabet(c)) continue;
      std::string text = good;
      text[at] = static_cast<char>(c);
      const std::string exact = decode(text, b64::Path::exact).problem;
      // A last '=' pads; anywhere else (also before a last character) '=' is invalid.
      if (c == '=' && at == good.size() - 1) {
        for (b64::Path path : kPaths) EXPECT_EQ(decode(text, path).problem, "");
        continue;
      }
      ASSERT_NE(exact, "") << "byte " << c << " at " << at;
      // An '=' before the last character is read as padding: the last is then the bad one.
      const std::size_t named = c == '=' && at == good.size() - 2 ? at + 1 : at;
      ASSERT_NE(exact.find("at offset " + std::to_string(named)), std::string::npos) << exact;
      for (b64::Path path : {b64::Path::fastest, b64::Path::tables})
        ASSERT_EQ(decode(text, path).problem, exact) << "byte " << c << " at " << at;
      ++checked;
    }
  }
  EXPECT_EQ(checked, 160 * (256 - 64) - 1);
}
