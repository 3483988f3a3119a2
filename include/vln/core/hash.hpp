// Content hashes (XXH3 64-bit, from Debian's libxxhash-dev): fast enough to key caches by the
// bytes of multi-GB files and to checksum what we write. Not cryptographic.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace vln::hash {

/// XXH3_64 of `bytes` (seed 0); the same value the streaming Hasher gives for them.
std::uint64_t content_hash(std::string_view bytes);

/// Streaming XXH3_64: update() with the pieces in order, then digest().
class Hasher {
 public:
  Hasher();
  ~Hasher();
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;
  void update(const void* data, std::size_t bytes);
  void update(std::string_view bytes) { update(bytes.data(), bytes.size()); }
  std::uint64_t digest() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

/// XXH3_64 of a file's bytes, read in blocks; unreadable -> vln::DataError naming the path.
std::uint64_t file_hash(const std::string& path);

/// 16 lower-case hex digits, for messages and manifests.
std::string to_hex(std::uint64_t hash);

}  // namespace vln::hash
