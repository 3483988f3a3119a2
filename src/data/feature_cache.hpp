// The binary feature cache's file format (version 3), private to FeatureStore:
//   [0, 64)      header: magic, version, dim, count, the TSV's size and XXH3_64 content hash,
//                image_w/h, vfov, line ending; zero-padded
//   [64, 64+F)   the float block, count x 36 x dim little-endian float32 (F bytes), rows in order
//   [64+F, E-8)  the keys: per row u32 length + scan id, u32 length + viewpoint id
//   [E-8, E)     XXH3_64 of bytes [64, E-8) followed by bytes [0, 64)
// The float block comes first, at a fixed offset, so that a first load can stream each row to
// the file as it is decoded, before the count and the keys are known; the header and the
// checksum are written last. Nothing depends on a path or a time stamp, so identical TSVs give
// byte-identical caches.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "vln/core/hash.hpp"
#include "vln/core/io.hpp"
#include "vln/data/features.hpp"

namespace vln::data::feature_cache {

constexpr std::uint64_t kValuesOffset = 64;

/// What a cache says of the TSV it was built from (read from its header alone).
struct Key {
  std::uint64_t tsv_size = 0, tsv_hash = 0;
};
/// The header's key when `path` is a cache of the current version; nullopt otherwise.
std::optional<Key> read_key(const std::string& path);

/// A file mapped read-only (MAP_POPULATE); empty files are not mapped (size 0, data nullptr).
struct Mapping {
  std::shared_ptr<const void> pages;
  const char* data = nullptr;
  std::uint64_t size = 0;
};
/// Map the open file `fd`; `path` names it in errors.
Mapping map(int fd, const std::string& path);

/// Writes a cache row by row, then the keys, header and checksum; the file replaces `path` only
/// at finish() (io::AtomicFileWriter). Write errors -> DataError naming `path`.
class Writer {
 public:
  Writer(const std::string& path, int dim);
  void add_row(const float* values);
  std::uint64_t rows() const { return rows_; }
  /// The rows written so far, read back from the file (to carry on without the cache after a
  /// failed write: the values exist nowhere else).
  std::vector<float> read_back() const;
  void finish(const std::vector<std::string>& scans, const std::vector<std::string>& viewpoints,
              const FeatureHeader& header, Key key);
  /// The finished file (the writer's descriptor, so another process's cache written under the
  /// same name in the meantime cannot be mapped by mistake).
  Mapping map_finished() const;

 private:
  std::string path_;
  io::AtomicFileWriter file_;
  std::size_t row_bytes_;
  std::uint32_t dim_;
  std::uint64_t rows_ = 0;
  hash::Hasher checksum_;  ///< over the float block, then the keys, then the header
};

/// A parsed, checksum-verified cache file: the keys in row order and where the float block lies
/// in the mapping. Malformed or corrupt -> DataError naming `path` and the part (header,
/// version, dim, values, keys, checksum).
struct Contents {
  int dim = 0;
  FeatureHeader header;
  std::vector<std::string> scans, viewpoints;
  Mapping file;
  const float* values = nullptr;
};
Contents read(const std::string& path);

}  // namespace vln::data::feature_cache
