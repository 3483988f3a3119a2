// Per-view image features in the official precomputed TSV layout (reference digest 2.3):
// tab-separated, no header, columns scanId, viewpointId, image_w, image_h, vfov, features, where
// features = base64 (RFC 4648, padded) of little-endian float32[36][D] (row r = view index r).
// D is inferred from the first row and checked on every row; every value must be finite (NaN or
// Inf -> DataError naming the line, scan, viewpoint, view and element). Rows end in "\r\n" like
// Python's csv writer (files with "\n" are read too and written back the way they were read).
//
// Binary cache: "<tsv>.cache" beside the TSV (format: src/data/feature_cache.hpp - a header with
// the TSV's size and XXH3_64 content hash, the raw float block, the keys, an XXH3_64 checksum).
// It is used only while the TSV's size and content hash match (an edit that keeps size and time
// stamp is seen) and its checksum holds; a stale cache is rebuilt from the TSV, a corrupt one
// too, with a warning (a read-only directory or a full disk just skips the cache, with a
// warning). Nothing in it depends on the path or the time stamps, so a copied dataset keeps
// using its cache and identical TSVs give byte-identical caches. Re-hashing a 4 GB TSV on every
// load is skipped while "<tsv>.cache.stamp" (src/data/cache_stamp.hpp) records the TSV's and
// the cache's stat as they are now (device, inode, size, mtime and ctime, which every write
// changes); a copied dataset re-hashes once and stamps again.
//
// A first load streams each decoded row into the cache file and then maps that file; a store
// read from a cache maps it too. Such a store keeps its float block in the memory-mapped file
// (read-only, MAP_PRIVATE; processes reading one dataset share the pages) instead of a heap copy;
// copies of the store share the mapping, and add() first moves the values to the heap. Caches
// are only ever replaced by rename (io::AtomicFileWriter), which leaves a mapped old file intact.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace vln::data {

class FeatureCacheSink;

struct FeatureHeader {
  int image_w = 640, image_h = 480, vfov = 60;  ///< as in the TSV (the R2R settings; vfov deg)
  std::string line_ending = "\r\n";             ///< "\r\n" (Python csv default) or "\n"
};

class FeatureStore {
 public:
  static constexpr int kViews = 36;  ///< rows per viewpoint (view index 0..35)

  FeatureStore() = default;
  /// dim = D (e.g. 2048 for ResNet-152, <= 512 for the synthetic world).
  explicit FeatureStore(int dim) : dim_(dim) {}

  int dim() const { return dim_; }
  std::size_t size() const { return keys_.size(); }
  /// Pointer to 36*dim floats for (scan, viewpoint), or nullptr if absent. O(1).
  const float* find(const std::string& scan, const std::string& viewpoint) const;
  /// Same, but missing -> DataError naming the feature file and the key.
  const float* at(const std::string& scan, const std::string& viewpoint) const;
  /// Room for `rows` rows' values (a hint: add() still grows past it).
  void reserve(std::size_t rows);
  /// Append a row (36*dim floats). Duplicate key -> InternalError.
  void add(const std::string& scan, const std::string& viewpoint, const float* views);
  const std::vector<std::string>& keys() const { return keys_; }  ///< "<scan>_<viewpoint>"
  const std::string& scan(std::size_t row) const { return scans_[row]; }
  const std::string& viewpoint(std::size_t row) const { return viewpoints_[row]; }
  /// 36*dim floats of row `row` (insertion order).
  const float* row(std::size_t row) const { return values() + row * row_floats(); }
  /// True when the values live in a memory-mapped cache file (read_cache, or read_tsv with a
  /// cache it used or wrote), false when they are on the heap (parse_tsv, read_tsv without a
  /// cache or with one it could not write, or add()ed).
  bool memory_mapped() const { return mapping_ != nullptr; }
  const std::string& source() const { return source_; }
  FeatureHeader header;

  /// Read a TSV (uses/refreshes the binary cache when `use_cache`). Errors name file, line, column.
  static FeatureStore read_tsv(const std::string& path, bool use_cache = true);
  /// Parse TSV text already in memory; `source` names it in errors.
  static FeatureStore parse_tsv(const std::string& text, const std::string& source);
  /// The TSV text (rows in insertion order) - byte-identical for identical content.
  std::string to_tsv() const;
  /// Write the TSV atomically.
  void write_tsv(const std::string& path) const;
  /// Write the TSV and its cache (keyed by the text just written, without reading it back).
  void write_tsv_and_cache(const std::string& path) const;
  /// Write the binary cache; tsv_size/tsv_hash (hash::content_hash of the TSV's bytes) identify
  /// the TSV it was built from.
  void write_cache(const std::string& path, std::uint64_t tsv_size = 0,
                   std::uint64_t tsv_hash = 0) const;
  /// Read a cache file (any freshness); malformed or checksum mismatch -> DataError naming it.
  static FeatureStore read_cache(const std::string& path);
  /// "<tsv>.cache"
  static std::string cache_path(const std::string& tsv_path) { return tsv_path + ".cache"; }
  /// True if `cache` exists, has a current header and matches the TSV's size and content hash
  /// (reads the whole TSV to hash it; does not verify the cache's checksum).
  static bool cache_is_fresh(const std::string& tsv_path, const std::string& cache);

 private:
  friend class FeatureCacheSink;
  using RowSink = std::function<bool(const std::string&, const std::string&, const float*)>;
  /// Adds parsed rows to the heap (false for a key already there).
  RowSink heap_sink();
  std::size_t row_floats() const { return static_cast<std::size_t>(kViews) * dim_; }
  const float* values() const { return mapping_ ? mapped_values_ : values_.data(); }
  void add_key(const std::string& scan, const std::string& viewpoint);

  int dim_ = 0;
  std::vector<std::string> scans_, viewpoints_, keys_;
  std::vector<float> values_;             ///< keys_.size() * 36 * dim_ (unless memory-mapped)
  std::shared_ptr<const void> mapping_;   ///< the mapped cache file, if the values are there
  const float* mapped_values_ = nullptr;  ///< keys_.size() * 36 * dim_ inside mapping_
  std::unordered_map<std::string, std::size_t> index_;
  std::string source_;
};

/// base64 (RFC 4648, with padding) helpers used by the TSV.
std::string base64_encode(const void* data, std::size_t bytes);
/// Invalid text (bad character, bad length or padding) -> vln::DataError("base64", ...)
/// whose problem names the offending offset.
std::vector<std::uint8_t> base64_decode(const std::string& text);

}  // namespace vln::data
