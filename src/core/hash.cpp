#include "vln/core/hash.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <vector>

#include "hash_avx2.hpp"
#include "vln/core/error.hpp"

// Header-only use of xxHash: nothing to link, nothing for users of the installed package to find.
#define XXH_INLINE_ALL
#include <xxhash.h>

namespace vln::hash {

namespace {

bool use_avx2() {
#if VLN_HASH_HAS_AVX2
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
#else
  return false;
#endif
}

}  // namespace

struct Hasher::State {
  XXH3_state_t xxh;
};

std::uint64_t content_hash(std::string_view bytes) {
#if VLN_HASH_HAS_AVX2
  if (use_avx2()) return avx2::hash(bytes.data(), bytes.size());
#endif
  return XXH3_64bits(bytes.data(), bytes.size());
}

Hasher::Hasher() : state_(std::make_unique<State>()) {
  XXH3_64bits_reset(&state_->xxh);
}
Hasher::~Hasher() = default;

void Hasher::update(const void* data, std::size_t bytes) {
  if (bytes == 0) return;
#if VLN_HASH_HAS_AVX2
  if (use_avx2()) return avx2::update(&state_->xxh, data, bytes);
#endif
  XXH3_64bits_update(&state_->xxh, data, bytes);
}

std::uint64_t Hasher::digest() const {
  return XXH3_64bits_digest(&state_->xxh);
}

std::uint64_t file_hash(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw DataError(path, "", "", std::string("cannot open for reading: ") + std::strerror(errno));
  Hasher hasher;
  std::vector<char> block(std::size_t{4} << 20);
  while (in) {
    in.read(block.data(), static_cast<std::streamsize>(block.size()));
    hasher.update(block.data(), static_cast<std::size_t>(in.gcount()));
  }
  if (in.bad()) throw DataError(path, "", "", "read failed");
  return hasher.digest();
}

std::string to_hex(std::uint64_t hash) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(hash));
  return buf;
}

}  // namespace vln::hash
