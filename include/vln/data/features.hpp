// Per-view image features in the official precomputed TSV layout (reference digest 2.3):
// tab-separated, no header, columns scanId, viewpointId, image_w, image_h, vfov, features, where
// features = base64 of little-endian float32[36][D] (row r = view index r). A binary cache
// (<file>.bin beside the TSV, validated against the TSV's size and mtime) loads in milliseconds.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace vln::data {

struct FeatureHeader {
  int image_w = 640, image_h = 480, vfov = 60;  ///< as in the TSV (the R2R settings)
};

class FeatureStore {
 public:
  FeatureStore() = default;
  /// dim = D (e.g. 2048 for ResNet-152, <= 512 for the synthetic world).
  explicit FeatureStore(int dim) : dim_(dim) {}

  int dim() const { return dim_; }
  std::size_t size() const { return keys_.size(); }
  /// Pointer to 36*dim floats for (scan, viewpoint), or nullptr if absent.
  const float* find(const std::string& scan, const std::string& viewpoint) const;
  /// Same, but missing -> DataError naming the feature file and the key.
  const float* at(const std::string& scan, const std::string& viewpoint) const;
  /// Append a row (36*dim floats). Duplicate key -> InternalError.
  void add(const std::string& scan, const std::string& viewpoint, const float* views);
  const std::vector<std::string>& keys() const { return keys_; }  ///< "<scan>_<viewpoint>"
  const std::string& source() const { return source_; }
  FeatureHeader header;

  /// Read a TSV (uses/refreshes the binary cache when `use_cache`). Errors name file, line, column.
  static FeatureStore read_tsv(const std::string& path, bool use_cache = true);
  /// Write the TSV (rows in insertion order) - byte-identical for identical content.
  void write_tsv(const std::string& path) const;
  void write_cache(const std::string& path) const;
  static FeatureStore read_cache(const std::string& path);

 private:
  int dim_ = 0;
  std::vector<std::string> keys_;
  std::vector<float> values_;  ///< keys_.size() * 36 * dim_
  std::unordered_map<std::string, std::size_t> index_;
  std::string source_;
};

/// base64 (RFC 4648, with padding) helpers used by the TSV.
std::string base64_encode(const void* data, std::size_t bytes);
std::vector<std::uint8_t> base64_decode(const std::string& text);

}  // namespace vln::data
