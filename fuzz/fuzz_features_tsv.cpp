// Feature TSV (scanId, viewpointId, image_w, image_h, vfov, base64 float32[36][D]): parse, and
// write back what was accepted. The same bytes read as a file (the sliding-buffer reader and the
// sink that streams rows into the cache, then a load through that cache) must give the same
// store as the in-memory parse, or fail as it does. Every base64 decoder path must agree.
#include <cstring>

#include "../src/data/base64.hpp"
#include "fuzz_common.hpp"
#include "vln/data/features.hpp"

namespace {

using vln::data::FeatureStore;

bool same_store(const FeatureStore& a, const FeatureStore& b) {
  if (a.size() != b.size() || a.dim() != b.dim() || a.keys() != b.keys()) return false;
  const std::size_t bytes =
      sizeof(float) * FeatureStore::kViews * static_cast<std::size_t>(a.dim());
  for (std::size_t r = 0; r < a.size(); ++r)
    if (std::memcmp(a.row(r), b.row(r), bytes) != 0) return false;
  return true;
}

void decoders_agree(const std::string& text) {
  namespace b64 = vln::data::base64;
  const std::ptrdiff_t n = b64::decoded_size(text.data(), text.size());
  const std::size_t room = static_cast<std::size_t>(n < 0 ? 0 : n) + b64::kOutputSlack;
  std::string out[3];
  std::string problem[3];
  const b64::Path paths[3] = {b64::Path::fastest, b64::Path::tables, b64::Path::exact};
  for (int p = 0; p < 3; ++p) {
    std::string bytes(room, '\0');
    problem[p] =
        b64::decode(text.data(), text.size(), reinterpret_cast<std::uint8_t*>(&bytes[0]), paths[p]);
    out[p] = bytes.substr(0, room - b64::kOutputSlack);
  }
  for (int p = 0; p < 2; ++p)
    if (problem[p] != problem[2] || (problem[2].empty() && out[p] != out[2])) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const vln::fuzz::ScratchFile file("features.tsv");
  const std::string text = vln::fuzz::as_text(data, size);
  bool parsed = false;
  FeatureStore store;
  vln::fuzz::expect_data_error_at_most([&] {
    store = FeatureStore::parse_tsv(text, "fuzz.tsv");
    parsed = true;
    auto again = FeatureStore::parse_tsv(store.to_tsv(), "written back");
    if (again.size() != store.size() || again.dim() != store.dim()) std::abort();
  });
  const std::string& path = file.write(text);
  std::remove(FeatureStore::cache_path(path).c_str());
  std::remove((FeatureStore::cache_path(path) + ".stamp").c_str());
  bool read = false;
  vln::fuzz::expect_data_error_at_most([&] {
    const FeatureStore first = FeatureStore::read_tsv(path);  // writes the cache
    read = true;
    if (!parsed || !same_store(first, store)) std::abort();
    if (!same_store(FeatureStore::read_tsv(path), store)) std::abort();  // through the cache
  });
  if (parsed != read) std::abort();
  decoders_agree(text);
  return 0;
}
